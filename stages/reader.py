"""Read a grasp stage back into a :class:`GraspSet` and the object mesh (the contract is ``stages/FORMAT.md``).

:func:`inspect_stage` collects every contract violation of the data part (``/World/Grasps`` and ``/World/Object``)
instead of stopping at the first: :func:`read_grasp_stage` raises on any, :func:`dgn_warp.stages.check_grasp_stage`
reports them together with the viewer and metadata checks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dgn_warp.errors import InputError
from dgn_warp.grasps import GraspSet
from dgn_warp.objects import ObjectAsset, object_from_arrays

from .schema import FLAT_TYPES, GRASP_ARRAYS, OPTIONAL_ARRAYS, open_stage


def _array(prim, name: str, type_name: str, problems: list[str]):
    """The attribute's value as a numpy array, or None (with a problem noted) if absent or of the wrong type."""
    from pxr import Sdf

    attr = prim.GetAttribute(name)
    if not attr:
        problems.append(f"{prim.GetPath()} lacks {name}")
        return None
    if attr.GetTypeName() != Sdf.ValueTypeNames.Find(type_name):
        problems.append(f"{prim.GetPath()}.{name} has type {attr.GetTypeName()}, expected {type_name}")
        return None
    v = attr.Get()
    if v is None:
        problems.append(f"{prim.GetPath()}.{name} has no value")
        return None
    return np.array(v)


def _grasps(prim, problems: list[str]) -> GraspSet | None:
    from pxr import Sdf

    def scalar(name, type_name):
        attr = prim.GetAttribute(name)
        if not attr or attr.GetTypeName() != Sdf.ValueTypeNames.Find(type_name) or attr.Get() is None:
            problems.append(f"/World/Grasps lacks {name} ({type_name})")
            return None
        return attr.Get()

    hand = scalar("dgn:hand", "string")
    names = scalar("dgn:jointNames", "token[]")
    rp = _array(prim, "dgn:rootPosition", "point3f[]", problems)
    n = None if rp is None else len(rp)
    j = None if names is None else len(names)
    values = {}
    for name, field, type_name, dtype, width in GRASP_ARRAYS:
        if name in OPTIONAL_ARRAYS and not prim.GetAttribute(name):
            continue  # written before this array existed: the GraspSet default (not recorded) stands in
        a = rp if name == "dgn:rootPosition" else _array(prim, name, type_name, problems)
        if a is None or n is None:
            continue
        if width == -1:
            if j is None:
                continue
            if a.size != n * j:
                problems.append(f"/World/Grasps.{name} has {a.size} values, expected {n} grasps x {j} joints")
                continue
            a = a.reshape(n, j)
        elif width > 0 and type_name in FLAT_TYPES:
            if a.size != n * width:
                problems.append(f"/World/Grasps.{name} has {a.size} values, expected {n} grasps x {width}")
                continue
            a = a.reshape(n, width)
        else:
            if len(a) != n:
                problems.append(f"/World/Grasps.{name} has {len(a)} entries, expected {n} (one per grasp)")
                continue
            if width:
                a = a.reshape(n, width)
        if field == "root_orientation":
            a = a[:, [3, 0, 1, 2]]  # Gf.Quatf memory order (x, y, z, w) -> real first
        values[field] = np.ascontiguousarray(a, dtype=dtype)
    if "direction_outcome" in values and not np.all((values["direction_outcome"] >= -1)
                                                    & (values["direction_outcome"] <= 3)):
        problems.append("/World/Grasps dgn:directionOutcome holds values other than -1 (not run) and 0-3 (bits)")
    for field in ("root_position", "root_orientation", "joint_positions"):
        if field in values and not np.all(np.isfinite(values[field])):
            problems.append(f"/World/Grasps {field} holds NaN or inf")
    if problems or hand is None or names is None:
        return None
    terms = {f[len("terms."):]: values.pop(f) for f in list(values) if f.startswith("terms.")}
    return GraspSet(hand=str(hand), joint_names=tuple(str(x) for x in names), terms=terms, **values)


def _object(stage, path: str, problems: list[str]) -> ObjectAsset | None:
    from pxr import Sdf, UsdGeom

    prim = stage.GetPrimAtPath("/World/Object")
    if not prim or not prim.IsA(UsdGeom.Mesh):
        problems.append("no /World/Object mesh")
        return None
    mesh = UsdGeom.Mesh(prim)
    n0 = len(problems)
    pts = mesh.GetPointsAttr().Get()
    counts = mesh.GetFaceVertexCountsAttr().Get()
    idx = mesh.GetFaceVertexIndicesAttr().Get()
    if pts is None or counts is None or idx is None:
        problems.append("/World/Object lacks points, faceVertexCounts or faceVertexIndices")
        return None
    verts = np.array(pts, dtype=np.float32).reshape(-1, 3)
    counts, idx = np.array(counts, dtype=np.int64), np.array(idx, dtype=np.int64)
    if np.any(counts != 3):
        problems.append("/World/Object is not a triangle mesh (faceVertexCounts other than 3)")
    elif len(idx) != 3 * len(counts):
        problems.append(f"/World/Object has {len(idx)} face indices for {len(counts)} triangles")
    elif len(idx) and (idx.min() < 0 or idx.max() >= len(verts)):
        problems.append("/World/Object face indices out of range")
    meta = {}
    for name, type_name in (("dgn:scale", "float"), ("dgn:source", "string")):
        attr = prim.GetAttribute(name)
        if not attr or attr.GetTypeName() != Sdf.ValueTypeNames.Find(type_name) or attr.Get() is None:
            problems.append(f"/World/Object lacks {name} ({type_name})")
        else:
            meta[name] = attr.Get()
    if len(problems) > n0:
        return None
    try:
        return object_from_arrays(verts, idx.reshape(-1, 3), scale=float(meta["dgn:scale"]),
                                  source=str(meta["dgn:source"]), what=path)
    except InputError as e:
        problems.append(f"/World/Object: {e.reason}")
        return None


def inspect_stage(path: str):
    """(problems, GraspSet, ObjectAsset, stage) for the data part of the contract; grasps/object are None where
    their part is broken, stage is None if the file cannot be opened at all."""
    stage, why = open_stage(path)
    if stage is None:
        return [why], None, None, None
    problems: list[str] = []
    gp = stage.GetPrimAtPath("/World/Grasps")
    grasps = None
    if not gp:
        problems.append("no /World/Grasps prim")
    else:
        grasps = _grasps(gp, problems)
    obj = _object(stage, path, problems)
    return problems, grasps, obj, stage


@dataclass(frozen=True, kw_only=True)
class GraspStage:
    """What a grasp stage holds, in the pipeline's own types."""

    grasps: GraspSet  # every stored grasp, in stored order
    obj: ObjectAsset  # the object mesh the grasps are on (object frame = stage world frame), as stored
    validation_protocol: str | None  # the protocol the stored validation results come from, None if unvalidated


def read_grasp_stage(path: str) -> GraspStage:
    """The grasps and the object stored at ``path``. InputError naming the file for anything off-contract."""
    problems, grasps, obj, stage = inspect_stage(path)
    if problems:
        more = f" (and {len(problems) - 3} more)" if len(problems) > 3 else ""
        raise InputError(path, "; ".join(problems[:3]) + more)
    attr = stage.GetPrimAtPath("/World/Grasps").GetAttribute("dgn:validationProtocol")
    value = attr.Get() if attr else None
    return GraspStage(grasps=grasps, obj=obj, validation_protocol=None if value is None else str(value))
