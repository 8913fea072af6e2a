"""Write a grasp set as a USD stage (the contract is ``stages/FORMAT.md``).

The stage is built in an anonymous in-memory layer and exported once to a temporary file beside the target, which is
then renamed over it, so readers never see a half-written stage and a failure leaves no file. ``pxr`` is imported
inside the functions: importing ``dgn_warp.stages`` must stay cheap for tools that never touch USD.
"""

from __future__ import annotations

import os

import numpy as np

from dgn_warp.errors import InputError
from dgn_warp.energy_terms import ENERGY_TERMS
from dgn_warp.grasps import GraspSet
from dgn_warp.io_utils import atomic_path
from dgn_warp.objects import ObjectAsset

from .schema import (FLAT_TYPES, FORMAT_VERSION, GRASP_ARRAYS, VALIDATION_FIELDS, get_field, open_stage, stage_format,
                     tf_reason)

OBJECT_COLOR = (0.62, 0.70, 0.80)  # light steel blue
HAND_COLOR = (0.93, 0.76, 0.62)  # skin tone, so hand and object separate at a glance
TIME_CODES_PER_SECOND = 2.0  # usdview playback: two grasps a second


def _check_grasps(grasps: GraspSet, hand) -> None:
    """Refuse to write what the reader would refuse: shapes must agree and poses must be finite."""
    n, j = len(grasps), len(grasps.joint_names)
    if tuple(grasps.joint_names) != tuple(hand.joint_names):
        raise ValueError(f"grasps joint_names do not match hand '{hand.name}' joint names")
    missing = [t for t in ENERGY_TERMS if t not in grasps.terms]
    if missing:
        raise ValueError(f"grasps.terms lacks {', '.join(missing)}")
    for _, field, _, _, width in GRASP_ARRAYS:
        shape = (n,) if width == 0 else (n, j if width < 0 else width)
        a = np.asarray(get_field(grasps, field))
        if a.shape != shape:
            raise ValueError(f"grasps.{field} has shape {a.shape}, expected {shape}")
    for field in ("root_position", "root_orientation", "joint_positions"):
        if not np.all(np.isfinite(getattr(grasps, field))):
            raise ValueError(f"grasps.{field} holds NaN or inf")
    if np.any(np.linalg.norm(np.asarray(grasps.root_orientation, np.float64), axis=1) < 1e-6):
        raise ValueError("grasps.root_orientation holds a zero quaternion")


def author_grasp_arrays(prim, grasps: GraspSet, fields=None) -> None:
    """Set the /World/Grasps arrays named by GraspSet field (all by default) on a Usd prim."""
    from pxr import Sdf, Vt

    vt = {"point3f[]": Vt.Vec3fArray, "quatf[]": Vt.QuatfArray, "float[]": Vt.FloatArray, "bool[]": Vt.BoolArray,
          "int[]": Vt.IntArray}
    for name, field, type_name, dtype, width in GRASP_ARRAYS:
        if fields is not None and field not in fields:
            continue
        a = np.ascontiguousarray(get_field(grasps, field), dtype=dtype)
        if field == "root_orientation":
            a = np.ascontiguousarray(a[:, [1, 2, 3, 0]])  # Gf.Quatf memory order is (x, y, z, w)
        elif width != 0 and type_name in FLAT_TYPES:
            a = a.reshape(-1)  # row-major: grasp i's values are [i*k, (i+1)*k)
        if type_name == "int[]":
            a = np.ascontiguousarray(a, dtype=np.int32)
        attr = prim.CreateAttribute(name, Sdf.ValueTypeNames.Find(type_name), custom=True)
        attr.Set(vt[type_name].FromNumpy(a) if len(a) else vt[type_name]())


def _mesh(stage, path: str, vertices: np.ndarray, faces: np.ndarray, color):
    from pxr import UsdGeom, Vt

    v = np.ascontiguousarray(vertices, dtype=np.float32).reshape(-1, 3)
    f = np.ascontiguousarray(faces, dtype=np.int32).reshape(-1, 3)
    mesh = UsdGeom.Mesh.Define(stage, path)
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(v) if len(v) else Vt.Vec3fArray())
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(f), 3, np.int32)) if len(f) else Vt.IntArray())
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(f.reshape(-1)) if len(f) else Vt.IntArray())
    if len(v):
        mesh.CreateExtentAttr(Vt.Vec3fArray.FromNumpy(np.stack([v.min(0), v.max(0)])))
    # The default scheme (catmullClark) would render these triangle soups as smoothed blobs.
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateDisplayColorAttr(Vt.Vec3fArray([color]))
    return mesh


def link_matrices(hand, grasps: GraspSet) -> np.ndarray:
    """(N, L, 4, 4) float64 world transform of every link for every grasp, in USD's row-vector convention
    (``p_world = p_link @ M``: rotation transposed in the upper 3x3, translation in the last row)."""
    from dgn_warp.hands.kinematics import link_transforms, wxyz_to_matrix

    root_rot = wxyz_to_matrix(grasps.root_orientation)
    out = np.zeros((len(grasps), hand.num_links, 4, 4))
    out[:, :, 3, 3] = 1.0
    for i in range(len(grasps)):
        R, p = link_transforms(hand, np.asarray(grasps.joint_positions[i], np.float64), root_rot[i],
                               grasps.root_position[i])
        out[i, :, :3, :3] = np.transpose(R, (0, 2, 1))
        out[i, :, 3, :3] = p
    return out


def usd_names(names) -> list[str]:
    """USD-safe, unique prim names for the given names (``robot0:palm`` -> ``robot0_palm``)."""
    from pxr import Tf

    out, seen = [], set()
    for n in names:
        base = Tf.MakeValidIdentifier(str(n)) or "_"
        name, k = base, 1
        while name in seen:
            name, k = f"{base}_{k}", k + 1
        seen.add(name)
        out.append(name)
    return out


def _author_hand(stage, layer, hand, grasps: GraspSet) -> None:
    """/World/Hand: one Xform per link, flat, each with a time-sampled world transform (time i = grasp i) and its
    visual meshes as children, authored once in the link frame."""
    from pxr import Gf, Sdf, UsdGeom, Vt

    root = UsdGeom.Xform.Define(stage, "/World/Hand")
    root.GetPrim().CreateAttribute("dgn:hand", Sdf.ValueTypeNames.String, custom=True).Set(hand.name)
    n = len(grasps)
    if n:
        mats = link_matrices(hand, grasps)
    else:
        # Nothing to show: keep the prims (the layout is fixed) at the open pose, hidden.
        from dgn_warp.hands.kinematics import link_transforms

        R, p = link_transforms(hand, hand.canonical_joints)
        mats = np.zeros((1, hand.num_links, 4, 4))
        mats[0, :, :3, :3], mats[0, :, 3, :3], mats[0, :, 3, 3] = np.transpose(R, (0, 2, 1)), p, 1.0
        root.CreateVisibilityAttr(UsdGeom.Tokens.invisible)

    link_prims = usd_names(hand.link_names)
    op_paths = []
    for li, (link, pname) in enumerate(zip(hand.link_names, link_prims)):
        xf = UsdGeom.Xform.Define(stage, f"/World/Hand/{pname}")
        xf.GetPrim().CreateAttribute("dgn:linkName", Sdf.ValueTypeNames.String, custom=True).Set(link)
        op = xf.AddTransformOp()  # xformOp:transform, matrix4d
        op.Set(Gf.Matrix4d(mats[0, li].tolist()))  # default (non-time-sampled) value: grasp 0
        op_paths.append(op.GetAttr().GetPath())
    by_link = {}
    for v in hand.visuals:
        by_link.setdefault(v.link, []).append(v)
    for li, vs in by_link.items():
        for v, mname in zip(vs, usd_names(x.name for x in vs)):
            _mesh(stage, f"/World/Hand/{link_prims[li]}/{mname}", v.vertices, v.faces, HAND_COLOR)

    if n:
        # L*N samples: straight into the layer, in one change block (Usd-level Set per sample is ~3x slower:
        # ~0.1 s for 1000 grasps).
        with Sdf.ChangeBlock():
            for li, attr_path in enumerate(op_paths):
                samples = Vt.Matrix4dArray.FromNumpy(np.ascontiguousarray(mats[:, li]))
                for i in range(n):
                    layer.SetTimeSample(attr_path, float(i), samples[i])


def _author_protocol(prim, protocol: str | None) -> None:
    """``dgn:validationProtocol`` on /World/Grasps: the protocol the stage's validation results come from."""
    from pxr import Sdf

    if protocol is not None:
        prim.CreateAttribute("dgn:validationProtocol", Sdf.ValueTypeNames.String, custom=True).Set(str(protocol))


def build_stage(grasps: GraspSet, *, hand, obj: ObjectAsset, validation_protocol: str | None = None):
    """The stage as an anonymous Sdf layer (nothing touches the disk)."""
    from pxr import Sdf, Usd, UsdGeom, Vt

    layer = Sdf.Layer.CreateAnonymous(".usda")
    stage = Usd.Stage.Open(layer)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    world = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(world.GetPrim())
    n = len(grasps)
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(max(n - 1, 0))
    stage.SetTimeCodesPerSecond(TIME_CODES_PER_SECOND)
    stage.SetFramesPerSecond(TIME_CODES_PER_SECOND)

    prim = _mesh(stage, "/World/Object", obj.vertices, obj.faces, OBJECT_COLOR).GetPrim()
    prim.CreateAttribute("dgn:scale", Sdf.ValueTypeNames.Float, custom=True).Set(float(obj.scale))
    prim.CreateAttribute("dgn:source", Sdf.ValueTypeNames.String, custom=True).Set(str(obj.source))

    gp = stage.DefinePrim("/World/Grasps", "Scope")
    gp.CreateAttribute("dgn:formatVersion", Sdf.ValueTypeNames.Int, custom=True).Set(FORMAT_VERSION)
    gp.CreateAttribute("dgn:hand", Sdf.ValueTypeNames.String, custom=True).Set(str(grasps.hand))
    gp.CreateAttribute("dgn:jointNames", Sdf.ValueTypeNames.TokenArray, custom=True).Set(
        Vt.TokenArray([str(j) for j in grasps.joint_names]))
    author_grasp_arrays(gp, grasps)
    _author_protocol(gp, validation_protocol)

    _author_hand(stage, layer, hand, grasps)
    return layer


def export_layer(layer, path: str, fmt: str, mode: int | None = None) -> None:
    """Export ``layer`` to ``path`` in format ``fmt`` via a temporary file renamed over it (atomic). ``mode``: the
    file's permission bits (default: those of the file replaced, else what a plain ``open`` gives under the umask)."""
    from pxr import Tf

    # The .usd format takes its encoding from the "format" argument; .usda/.usdc are fixed by the extension.
    args = {"format": fmt} if os.path.splitext(path)[1].lower() == ".usd" else {}
    try:
        with atomic_path(path, mode=mode) as tmp:
            try:
                ok = layer.Export(tmp, args=args)
            except Tf.ErrorException as e:
                raise InputError(path, f"cannot write the USD stage ({tf_reason(e)})") from None
            if not ok:
                raise InputError(path, "cannot write the USD stage (export failed)")
    except OSError as e:
        raise InputError(path, f"cannot write ({e.strerror or e})") from None


def write_grasp_stage(path: str, grasps: GraspSet, *, hand, obj: ObjectAsset, keep: str = "all",
                      validation_protocol: str | None = None) -> str:
    """Write ``grasps`` of ``hand`` on ``obj`` as a stage at ``path``; returns the absolute path written.

    The object's mesh (object frame = stage world frame), ``scale`` and ``source`` are stored with the grasps.
    keep: "all" writes every grasp, "passed" only those with ``passed_filter``. The file format follows the
    extension (.usda text, .usdc/.usd crate). Atomic: on any failure no file is left at ``path``.
    validation_protocol: the protocol the grasps' validation results come from (``dgn:validationProtocol``), if any.
    """
    fmt = stage_format(path)
    if keep not in ("all", "passed"):
        raise InputError(f"keep={keep!r}", "must be 'all' or 'passed'")
    if keep == "passed":
        grasps = grasps.subset(np.asarray(grasps.passed_filter, dtype=bool))
    _check_grasps(grasps, hand)
    layer = build_stage(grasps, hand=hand, obj=obj, validation_protocol=validation_protocol)
    path = os.path.abspath(path)
    export_layer(layer, path, fmt)
    return path


def _file_format_on_disk(path: str) -> str:
    with open(path, "rb") as f:
        return "usdc" if f.read(8) == b"PXR-USDC" else "usda"


def write_validation(path: str, grasps: GraspSet, protocol: str | None = None) -> None:
    """Rewrite the validation arrays (``VALIDATION_FIELDS``: sim_*, max_penetration, q1, direction_outcome) of the
    stage at ``path`` from ``grasps`` (same grasps, same order), atomically, and ``dgn:validationProtocol`` when
    ``protocol`` is given; everything else in the stage is kept as it was."""
    fmt = stage_format(path)
    stage, why = open_stage(path)  # a private copy of the layer, never the registry's shared one
    if stage is None:
        raise InputError(path, why)
    if os.path.splitext(path)[1].lower() == ".usd":
        fmt = _file_format_on_disk(path)  # keep whatever encoding the .usd already has
    gp = stage.GetPrimAtPath("/World/Grasps")
    if not gp:
        raise InputError(path, "no /World/Grasps prim")
    hand = gp.GetAttribute("dgn:hand").Get() if gp.HasAttribute("dgn:hand") else None
    if hand != grasps.hand:
        raise InputError(path, f"stage holds grasps of hand {hand!r}, the validation results are for {grasps.hand!r}")
    rp = gp.GetAttribute("dgn:rootPosition").Get() if gp.HasAttribute("dgn:rootPosition") else None
    n = len(rp) if rp is not None else 0
    if n != len(grasps):
        raise InputError(path, f"stage holds {n} grasps but the validation results are for {len(grasps)}")
    widths = {field: width for _, field, _, _, width in GRASP_ARRAYS}
    for field in VALIDATION_FIELDS:
        shape = (n,) if widths[field] == 0 else (n, widths[field])
        if np.asarray(getattr(grasps, field)).shape != shape:
            raise ValueError(f"grasps.{field} has shape {np.shape(getattr(grasps, field))}, expected {shape}")
    author_grasp_arrays(gp, grasps, VALIDATION_FIELDS)
    _author_protocol(gp, protocol)
    export_layer(stage.GetRootLayer(), os.path.abspath(path), fmt, mode=os.stat(path).st_mode & 0o7777)
