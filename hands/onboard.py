"""Onboard a hand from its URDF or MJCF in one step (``dgn-warp hand add FILE --name NAME``).

Over 300 lines on purpose: the steps below run in one sequence on one kinematic dict, and each records what it
derived from for the spec's ``onboarding`` block; the readers (``urdf.py``, ``mjcf.py``) and the generator
(``generate.py``) are already modules of their own.

:func:`onboard` reads the file and writes a complete hand spec (see ``hands/__init__.py``), deriving what synthesis
needs from the file alone:

- **Fixed joints collapsed.** Links attached by fixed joints (URDF ``fixed``; MJCF bodies without a hinge) are
  merged into their parent: their collision primitives and visual meshes move into the parent's frame
  (:func:`~dgn_warp.hands.spec_kinematics.collapse_fixed`; the spec's ``collapse_fixed`` flag makes the loader do
  the same).
- **Collision primitives fitted from meshes**: one box or capsule around each collision mesh of the file, and
  one around all the visual meshes of each link that has no collision geometry at all, in the vertices'
  principal frame; ``fit_shape = "auto"`` takes whichever of the two has the smaller volume. One that reaches
  into a non-adjacent link's primitive in the canonical pose is cut into parts (``fit_split.py``). They are
  stored in the spec's ``fitted_collision`` list, each naming the meshes it was fitted to.
- **Palm frame and normal.** The palm is the root link. Each joint's *closing* side is the side of 0 with the
  larger range (a joint whose range is symmetric about 0 within ``symmetric_tolerance`` is an abduction joint and
  has none). The palm normal is the mean motion of the finger geometry when every closing joint moves
  ``normal_probe`` rad toward its closing side from the open pose, over the finger chains that agree with the
  chains' consensus (each chain one vote: a thumb closing across the palm is left out), snapped to the nearest
  face normal of the palm's primitive (of the root's primitives, the one nearest the finger bases) when that is
  a box and the two are within 30 degrees. The palm centre is the centre of that face.
- **Canonical open pose.** Abduction joints at the middle of their range; every other joint at
  ``open_fraction`` of its closing range from the open end (0 clipped into the range).
- **Contact candidates** on the side of every finger link and the palm that faces the grasp centre, and
  **self-penetration spheres** over every primitive, by :func:`dgn_warp.hands.generate.generate`.
- **Couplings** from URDF mimic joints and MJCF fixed tendons and joint equalities, read by the file readers.

Every value the file does not determine is a field of :class:`OnboardConfig` with a default; the spec records the
config it was made with (``onboarding``) and, for each derived value, what it was derived from.
"""

from __future__ import annotations

import dataclasses
import enum
import json
import math
import os

import numpy as np

from dgn_warp.errors import InputError
from dgn_warp.field_ranges import FRACTION, NON_NEGATIVE_INT, POSITIVE_INT, Range, check_fields, checked

from .kinematics import link_transforms, matrix_to_quat, quat_to_matrix
from .model import DEFAULT_OBJECT_SCALE, GeomType
from .spec_kinematics import add_fitted_collision, read_spec_kinematics


class FitShape(str, enum.Enum):
    """Which primitive :func:`fit_primitive` fits to a link's mesh vertices."""

    AUTO = "auto"  # the smaller-volume of the box and the capsule
    BOX = "box"
    CAPSULE = "capsule"


class HandFormat(str, enum.Enum):
    URDF = "urdf"
    MJCF = "mjcf"


@dataclasses.dataclass(frozen=True, kw_only=True)
class OnboardConfig:
    """The choices ``hand add`` makes that the hand's file cannot (each one is recorded in the spec)."""

    fit_shape: FitShape = FitShape.AUTO  # primitive fitted to links without collision primitives
    # [fraction of the closing range] canonical flexion of closing joints
    open_fraction: float = checked(0.25, FRACTION)
    # |lo + hi| <= this * (hi - lo): an abduction joint (no closing side)
    symmetric_tolerance: float = checked(0.25, FRACTION)
    # [rad] closing motion used to find the palm normal
    normal_probe: float = checked(0.1, Range(low=0, high=math.pi, low_open=True))
    num_contacts: int = checked(100, POSITIVE_INT)  # contact candidates, split equally over the contact links
    palm_contacts: bool = True  # also put candidates on the palm (the root link)
    # [m] the candidates face a point this far in front of the palm centre
    grasp_center_offset: float = checked(0.05, Range(low=0, high=1))
    # a surface point is a candidate if its normal is within acos(this) of the centre
    facing_cos: float = checked(0.3, Range(low=-1, high=1))
    # [m] sphere pairs closer than this in the canonical pose are not tested
    sphere_pair_margin: float = checked(0.002, Range(low=0, high=0.1))
    # [m] penetration spheres on boxes thinner than this are this large
    min_sphere_radius: float = checked(0.004, Range(low=0, high=0.1, low_open=True))
    # [rad] |q_follower - ratio * q_leader| allowed for mimic couplings
    mimic_tolerance: float = checked(0.01, Range(low=0, high=1))
    # a fitted primitive reaching more than fit_overlap_tolerance [m] into a non-adjacent link's primitive in the
    # canonical pose is cut into up to this many parts (1: never cut)
    max_fit_parts: int = checked(6, POSITIVE_INT)
    fit_overlap_tolerance: float = checked(5e-4, Range(low=0, high=0.01))
    seed: int = checked(0, NON_NEGATIVE_INT)
    # [rad] (joint, angle) pairs that replace the rule's canonical angle (e.g. to oppose a thumb)
    pose_overrides: tuple[tuple[str, float], ...] = ()
    # [m] the object radius the hand's defaults are sized for (the spec's object_scale; see HandModel.object_scale)
    object_scale: float = checked(DEFAULT_OBJECT_SCALE, Range(low=0, high=1, low_open=True))

    def __post_init__(self):
        # checked here, not only in the CLI, so that a library caller gets the same one-line error
        check_fields(self)
        if not isinstance(self.fit_shape, FitShape):
            raise ValueError(f"OnboardConfig.fit_shape must be a FitShape, got {self.fit_shape!r}")


# --- fitting primitives to meshes ----------------------------------------------------------------------------


def fit_primitive(points: np.ndarray, shape: FitShape = FitShape.AUTO):
    """A box or capsule around points (N, 3) in their principal frame: (GeomType, pos, quat xyzw, size).

    Box: the points' extents along their principal axes (half extents as ``size``). Capsule: along the principal
    axis of largest variance, radius = the largest distance from the axis, caps ending at the extreme points along
    it. ``AUTO`` takes the one with the smaller volume.
    """
    points = np.asarray(points, dtype=np.float64)
    mean = points.mean(axis=0)
    cov = np.cov((points - mean).T) if len(points) > 2 else np.eye(3)
    _, vecs = np.linalg.eigh(cov)  # ascending variance: z is the principal axis
    R = vecs.copy()
    if np.linalg.det(R) < 0:
        R[:, 0] = -R[:, 0]
    u = (points - mean) @ R
    mid = (u.min(axis=0) + u.max(axis=0)) / 2
    half = np.maximum((u.max(axis=0) - u.min(axis=0)) / 2, 5e-4)
    box = (GeomType.BOX, mean + R @ mid, matrix_to_quat(R), half)
    v = u - mid
    radius = max(float(np.sqrt(v[:, 0] ** 2 + v[:, 1] ** 2).max()), 5e-4)
    hl = max(float(np.abs(v[:, 2]).max()) - radius, 0.0)
    cap = (GeomType.CAPSULE, mean + R @ mid, matrix_to_quat(R), np.array([radius, hl, 0.0]))
    if shape == FitShape.BOX:
        return box
    if shape == FitShape.CAPSULE:
        return cap
    v_box = 8 * float(np.prod(half))
    v_cap = math.pi * radius**2 * 2 * hl + 4 / 3 * math.pi * radius**3
    return box if v_box <= v_cap else cap


def _mesh_points(refs) -> tuple[np.ndarray, list[str]]:
    from dgn_warp.mesh_files import load_trimesh

    pts, files = [], []
    for v in refs:
        mesh = load_trimesh(v["file"], force="mesh")
        verts = np.asarray(mesh.vertices, dtype=np.float64) * np.asarray(v.get("scale", [1, 1, 1]), dtype=np.float64)
        if len(verts) == 0:
            continue
        R = quat_to_matrix(np.roll(np.asarray(v["quat"], dtype=np.float64), -1))
        pts.append(verts @ R.T + np.asarray(v["pos"], dtype=np.float64))
        files.append(v.get("mesh") or os.path.basename(v["file"]))
    return (np.concatenate(pts) if pts else np.zeros((0, 3))), files


def fit_missing_collision(kin: dict, shape: FitShape, canonical: np.ndarray | None = None, *,
                          max_parts: int = 1, overlap_tolerance: float = 5e-4) -> list[dict]:
    """``fitted_collision`` entries: one primitive for each collision mesh of the file, and one for each link that
    has no collision geometry at all but has visual meshes (fitted to all of them). With ``max_parts`` > 1 and
    the ``canonical`` joint angles (J,) [rad], a fit that reaches more than ``overlap_tolerance`` [m] into a
    non-adjacent link's primitive in that pose is cut into up to ``max_parts`` parts (``fit_split.py``)."""
    has = set(int(i) for i in kin["geom_link"])
    groups_all = []
    for li, name in enumerate(kin["link_names"]):
        coll = [v for v in kin.get("mesh_collision_refs", []) if int(v["link"]) == li]
        if coll:
            groups = [([v], f"{name}_fitted{k}" if len(coll) > 1 else f"{name}_fitted", "collision mesh ")
                      for k, v in enumerate(coll)]
        elif li not in has:
            vis = [v for v in kin.get("visual_refs", []) if int(v["link"]) == li]
            groups = [(vis, f"{name}_fitted", "visual meshes ")] if vis else []
        else:
            groups = []
        for refs, gname, what in groups:
            pts, files = _mesh_points(refs)
            if len(pts) >= 4:
                groups_all.append((li, name, gname, what + ", ".join(sorted(set(files))), pts))
    fits = [[fit_primitive(g[4], shape)] for g in groups_all]
    if max_parts > 1 and canonical is not None and groups_all:
        from .fit_split import split_overlapping_fits

        R, p = link_transforms(_KinView(kin), np.asarray(canonical, dtype=np.float64))
        file_prims = [(int(kin["geom_link"][g]), (int(kin["geom_type"][g]), np.asarray(kin["geom_pos"][g]),
                                                  np.asarray(kin["geom_quat"][g]), np.asarray(kin["geom_size"][g])))
                      for g in range(len(kin["geom_names"]))]
        fits, _ = split_overlapping_fits([f[0] for f in fits], [g[4] for g in groups_all],
                                         [g[0] for g in groups_all], file_prims, kin["link_parent"], R, p,
                                         tolerance=overlap_tolerance, max_parts=max_parts,
                                         fit_primitive=fit_primitive, shape=shape)
    out = []
    for (_, name, gname, fitted_to, _), parts in zip(groups_all, fits):
        for k, (t, pos, quat, size) in enumerate(parts):
            note = "" if len(parts) == 1 else (f" (part {k + 1} of {len(parts)}: one fit reached into a "
                                               "non-adjacent link in the canonical pose)")
            out.append(dict(link=name, name=gname if len(parts) == 1 else f"{gname}_part{k}",
                            type=GeomType(t).name.lower(), pos=_rnd(pos), quat=_rnd(quat), size=_rnd(size),
                            fitted_to=fitted_to + note))
    return out


def _rnd(a):
    return np.round(np.asarray(a, dtype=np.float64), 6).tolist()


# --- palm frame, open pose ------------------------------------------------------------------------------------


class _KinView:
    """The attributes :func:`~dgn_warp.hands.kinematics.link_transforms` reads, over a kinematics dict."""

    def __init__(self, kin):
        for key in ("link_parent", "link_offset_pos", "link_offset_quat", "link_joint", "joint_axis", "joint_pos"):
            setattr(self, key, kin[key])
        self.num_links = len(kin["link_names"])


def closing_sides(lo: np.ndarray, hi: np.ndarray, symmetric_tolerance: float):
    """(open pose, closing sign per joint): +1 closes toward ``hi``, -1 toward ``lo``, 0 for abduction joints."""
    q_open = np.clip(0.0, lo, hi)
    sign = np.zeros(len(lo))
    for j in range(len(lo)):
        if lo[j] <= 0 <= hi[j] and abs(lo[j] + hi[j]) <= symmetric_tolerance * (hi[j] - lo[j]):
            q_open[j] = (lo[j] + hi[j]) / 2
        else:
            sign[j] = 1.0 if hi[j] - q_open[j] >= q_open[j] - lo[j] else -1.0
    return q_open, sign


def _geom_centres(kin, q):
    R, p = link_transforms(_KinView(kin), q)
    gl = np.asarray(kin["geom_link"], dtype=np.int64)
    return np.einsum("gij,gj->gi", R[gl], kin["geom_pos"]) + p[gl]


_CHAIN_AGREEMENT_DEG = 30.0  # [deg] a finger chain whose closing motion is farther than this from the chains'
# consensus direction (each chain one vote) does not count toward the palm normal


def _consensus_chains(kin: dict, moved: np.ndarray, fingers: np.ndarray) -> tuple[np.ndarray, list[str]]:
    """Which finger geometries count toward the palm normal (mask (G,)), and the chains left out (their root links'
    names).

    A chain is a child link of the root and everything below it. Each chain's closing motion (the mean motion of
    its geometry) is one vote; the consensus is the mean of the votes' unit directions, and a chain more than
    ``_CHAIN_AGREEMENT_DEG`` from it is left out, as long as at least half of the chains remain. A thumb moves
    across the palm when it closes (its rotation joint turns it toward the fingers), so it has most of a hand's
    joints and geometry moving sideways: in a plain mean over the geometry it tilts the normal toward itself
    (the Inspire's by 34 deg), while the fingers agree with one another.
    """
    parent = kin["link_parent"]

    def chain(li: int) -> int:
        while parent[li] > 0:
            li = int(parent[li])
        return li

    gl = np.asarray(kin["geom_link"], dtype=np.int64)
    roots = np.array([chain(int(l)) if f else -1 for l, f in zip(gl, fingers)])
    votes = {}
    for c in sorted(set(roots[fingers].tolist())):
        m = moved[roots == c].mean(axis=0)
        if np.linalg.norm(m) > 1e-9:
            votes[c] = m / np.linalg.norm(m)
    if len(votes) < 3:  # no majority to speak of
        return fingers, []
    mean = np.mean(list(votes.values()), axis=0)
    if not np.linalg.norm(mean) > 1e-9:
        return fingers, []
    mean /= np.linalg.norm(mean)
    cos_min = math.cos(math.radians(_CHAIN_AGREEMENT_DEG))
    out = [c for c, v in votes.items() if v @ mean < cos_min]
    if not out or len(votes) - len(out) < len(votes) / 2:
        return fingers, []
    return fingers & ~np.isin(roots, out), [kin["link_names"][c] for c in out]


def palm_frame(kin: dict, q_open: np.ndarray, sign: np.ndarray, probe: float):
    """(palm normal, palm centre, how they were found), in the root frame; see the module docstring."""
    lo, hi = kin["joint_lower"], kin["joint_upper"]
    q_probe = np.clip(q_open + sign * probe, lo, hi)
    gl = np.asarray(kin["geom_link"], dtype=np.int64)
    fingers = gl != 0
    if not fingers.any() or not sign.any():
        raise InputError("hand", "cannot find the palm normal: no finger geometry moves when the joints close "
                                 "(set palm_normal and palm_center in the spec)")
    moved = _geom_centres(kin, q_probe) - _geom_centres(kin, q_open)
    keep, dropped = _consensus_chains(kin, moved, fingers)
    motion = moved[keep].mean(axis=0)
    if not np.linalg.norm(motion) > 1e-9:
        raise InputError("hand", "cannot find the palm normal: closing the joints does not move the fingers")
    n = motion / np.linalg.norm(motion)
    how = "mean motion of the finger geometry when the joints close"
    if dropped:
        how += (f" (of the chains that agree within {_CHAIN_AGREEMENT_DEG:g} deg; left out: "
                + ", ".join(dropped) + ")")
    palm = [g for g in range(len(gl)) if gl[g] == 0]
    if not palm:
        return n, np.zeros(3), how + "; palm centre at the root origin (the root has no geometry)"

    def volume(g):
        s, t = kin["geom_size"][g], kin["geom_type"][g]
        return 8 * np.prod(s) if t == GeomType.BOX else 4 / 3 * math.pi * s[0] ** 3 + math.pi * s[0] ** 2 * 2 * s[1]

    # the palm's own primitive: of the root's, the one nearest the finger bases (a wrist flange or mount merged
    # into the root sits farther away), ties to the larger
    bases = [kin["link_offset_pos"][i] for i in range(len(kin["link_names"]))
             if kin["link_parent"][i] == 0 and kin["link_joint"][i] >= 0]
    base_c = np.mean(bases, axis=0) if bases else np.zeros(3)
    g = min(palm, key=lambda k: (round(float(np.linalg.norm(kin["geom_pos"][k] - base_c)), 4), -volume(k)))
    Rg = quat_to_matrix(kin["geom_quat"][g])
    c, s = kin["geom_pos"][g], kin["geom_size"][g]
    if kin["geom_type"][g] == GeomType.BOX:
        axes = np.concatenate([Rg.T, -Rg.T])  # the 6 face normals
        k = int(np.argmax(axes @ n))
        if axes[k] @ n > math.cos(math.radians(30)):
            n = axes[k]
            how += f", snapped to the face normal of palm box '{kin['geom_names'][g]}'"
        centre = c + n * float(np.abs(Rg.T @ n) @ s)
    else:
        centre = c + n * s[0]
    return n, centre, how + f"; palm centre on the surface of '{kin['geom_names'][g]}'"


# --- the spec -------------------------------------------------------------------------------------------------


def detect_format(path: str) -> HandFormat:
    """URDF or MJCF, from the file's root element."""
    import xml.etree.ElementTree as ET

    if not os.path.isfile(path):
        raise InputError(path, "hand file not found")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as e:
        raise InputError(path, f"malformed XML ({' '.join(str(e).split())})") from None
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(path, f"cannot read it ({' '.join(str(e).split())})") from None
    if root.tag == "robot":
        return HandFormat.URDF
    if root.tag == "mujoco":
        return HandFormat.MJCF
    raise InputError(path, f"not a URDF (<robot>) or MJCF (<mujoco>): the root element is <{root.tag}>")


def _mjcf_block(path: str, rel: str) -> dict:
    """The spec's ``mjcf`` block for an MJCF: its first worldbody body as the root, its compiler's angle unit and
    mesh folder; collision geoms are those with contacts enabled, visuals the mesh geoms without."""
    import xml.etree.ElementTree as ET

    root = ET.parse(path).getroot()
    wb = root.find("worldbody")
    body = wb.find("body") if wb is not None else None
    if body is None or not body.get("name"):
        raise InputError(path, "the MJCF's worldbody has no named body to use as the hand's root")
    comp = root.find("compiler")
    block = {"file": rel, "root_body": body.get("name"), "collision_class": None, "visual_class": None,
             "angle": comp.get("angle", "degree") if comp is not None else "degree"}  # MJCF's default is degree
    if comp is not None and comp.get("meshdir"):
        block["mesh_dir"] = os.path.join(os.path.dirname(rel), comp.get("meshdir"))
    return block


def onboard(path: str, *, name: str, spec_path: str, config: OnboardConfig = OnboardConfig(),
            file_block: dict | None = None, header: dict | None = None) -> dict:
    """A complete hand spec for the URDF or MJCF at ``path`` (see the module docstring).

    Args:
        path: the hand's URDF or MJCF.
        name: the hand's name.
        spec_path: where the spec will be written (its file paths are stored relative to its folder).
        config: the choices the file does not determine.
        file_block: the spec's ``urdf``/``mjcf`` block to use instead of the one derived from ``path`` (built-in
            hands name their file relative to a package); keys ``urdf`` or ``mjcf``.
        header: fields put first in the spec (name, description, source, distribution, extra ...).
    """
    from .generate import generate

    fmt = detect_format(path)
    spec = dict(header or {})
    spec["name"] = name
    if file_block is None:
        rel = os.path.relpath(os.path.abspath(path), os.path.dirname(os.path.abspath(spec_path)))
        if fmt == HandFormat.URDF:
            file_block = {"urdf": {"file": rel, "mimic_tolerance": config.mimic_tolerance,
                                   "fit_collision_per_link": True}}
        else:
            file_block = {"mjcf": _mjcf_block(path, rel)}
        spec.setdefault("source", {"file": os.path.abspath(path)})
    spec.update(file_block)
    spec["collapse_fixed"] = True
    kin = read_spec_kinematics(spec, spec_path)
    n_links_file = len(kin["link_names"]) + len(kin.get("merged_into", {}))
    if len(kin["joint_names"]) == 0:
        raise InputError(path, "the hand has no revolute or hinge joints below its root")

    lo, hi = kin["joint_lower"], kin["joint_upper"]
    q_open, sign = closing_sides(lo, hi, config.symmetric_tolerance)
    span = np.where(sign > 0, hi - q_open, q_open - lo)
    canon = q_open + sign * config.open_fraction * span
    for j, v in config.pose_overrides:
        if j not in kin["joint_names"]:
            raise InputError(f"pose override '{j}'", f"the hand has no such joint; its joints are "
                                                      f"{', '.join(kin['joint_names'])}")
        k = kin["joint_names"].index(j)
        if not lo[k] <= v <= hi[k]:
            raise InputError(f"pose override '{j}={v:g}'", f"outside the joint's range [{lo[k]:g}, {hi[k]:g}]")
        canon[k] = v
    for f, l, ratio, _ in kin["couplings"]:  # followers follow their leaders
        canon[f] = np.clip(ratio * canon[l], lo[f], hi[f])
    fitted = fit_missing_collision(kin, FitShape(config.fit_shape), canon, max_parts=config.max_fit_parts,
                                   overlap_tolerance=config.fit_overlap_tolerance)
    kin = add_fitted_collision(kin, fitted, spec_path)
    if len(kin["geom_names"]) == 0:
        raise InputError(path, "the hand has no collision geometry and no meshes to fit it to")
    normal, centre, how = palm_frame(kin, q_open, sign, config.normal_probe)

    names = kin["link_names"]
    with_geom = sorted(set(int(i) for i in kin["geom_link"]))
    # knuckles carry no candidates: links turned by an abduction joint with a closing joint further out (they sit
    # behind the finger); an abduction link at a chain's end (e.g. a thumb tip) keeps its candidates
    parent = kin["link_parent"]

    def closes_beyond(i):
        kids = [c for c in range(len(names)) if parent[c] == i]
        return any((kin["link_joint"][c] >= 0 and sign[kin["link_joint"][c]] != 0) or closes_beyond(c) for c in kids)

    knuckle = {i for i in with_geom if kin["link_joint"][i] >= 0 and sign[kin["link_joint"][i]] == 0
               and closes_beyond(i)}
    contact_links = [names[i] for i in with_geom if (i != 0 or config.palm_contacts) and i not in knuckle]
    spec["fitted_collision"] = fitted
    spec["canonical_pose"] = {j: round(float(v), 6) for j, v in zip(kin["joint_names"], canon)}
    spec["palm_normal"] = _rnd(normal)
    spec["palm_center"] = _rnd(centre)
    spec["object_scale"] = config.object_scale
    spec["generator"] = {
        "num_contacts": config.num_contacts, "seed": config.seed, "grasp_center_offset": config.grasp_center_offset,
        "facing_cos": config.facing_cos, "sphere_pair_margin": config.sphere_pair_margin,
        "min_sphere_radius": config.min_sphere_radius,
        "contact_shapes": ["capsule", "box", "sphere"], "split": "equal", "contact_links": contact_links,
    }
    cfg = {f.name: (getattr(config, f.name).value if isinstance(getattr(config, f.name), enum.Enum)
                    else getattr(config, f.name)) for f in dataclasses.fields(config)}
    cfg["pose_overrides"] = {j: v for j, v in config.pose_overrides}
    spec["onboarding"] = {
        "tool": "dgn-warp hand add",
        "config": cfg,
        "derived": {
            "collapse_fixed": f"{n_links_file} links in the file, {len(names)} after merging fixed joints",
            "fitted_collision": f"{len(fitted)} {cfg['fit_shape']} primitives fitted: one to each collision "
                                "mesh, and one to the visual meshes of each link without collision geometry, "
                                "cut into parts where it reached into a non-adjacent link in the canonical pose",
            "closing_side": {j: ("abduction" if s == 0 else ("upper" if s > 0 else "lower"))
                             for j, s in zip(kin["joint_names"], sign)},
            "canonical_pose": "abduction joints mid-range; others open_fraction of the closing range from 0"
                              + ("; pose_overrides set " + ", ".join(j for j, _ in config.pose_overrides)
                                 if config.pose_overrides else ""),
            "palm_normal": how,
            "object_scale": "the object radius [m] synth, dataset and benchmarks/hands.py default to for this hand"
                            + (": DexGraspNet's middle scale, sized for the ShadowHand; set it to suit the hand"
                               if config.object_scale == DEFAULT_OBJECT_SCALE else ": set by the onboarding config"),
            "couplings": [f"{kin['joint_names'][f]} = {r:g} * {kin['joint_names'][l]} (+-{t:g} rad)"
                          for f, l, r, t in kin["couplings"]],
            "contact_links": "every link with collision geometry except knuckles (links turned by an abduction "
                             "joint with a closing joint further out)" + ("" if config.palm_contacts else
                                                                          " and the palm"),
        },
    }
    spec["generated"] = generate(kin, spec)
    return spec


def write_spec(spec: dict, out: str) -> str:
    from dgn_warp.io_utils import atomic_write_text

    folder = os.path.dirname(os.path.abspath(out))
    if not os.path.isdir(folder):
        raise InputError(out, f"output folder {folder} does not exist")
    if not out.endswith(".json"):
        raise InputError(out, "a hand spec must be a .json file")
    atomic_write_text(out, json.dumps(spec, indent=1, ensure_ascii=False) + "\n")
    return out
