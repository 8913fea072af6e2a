"""Checks of a hand spec against its own source file and against itself (``dgn-warp hand check``).

Each check returns a :class:`CheckResult` (a name, pass/fail and a one-line detail):

- **FK against an independent reference.** Random joint vectors within the limits (followers of couplings set
  from their leaders); every kept link's frame relative to the root from :func:`~dgn_warp.hands.kinematics.
  link_transforms` must equal the reference's: MuJoCo's compiled model (``mj_kinematics``) for an MJCF, and
  yourdfpy for a URDF. For an MJCF, every named collision primitive that came from the file (not a fitted one)
  must also sit where MuJoCo puts it, with MuJoCo's size. An MJCF that is a body fragment without a
  ``<worldbody>`` (the ShadowHand's ``robot.xml``) is wrapped with the spec's asset files and mesh folder.
- **Contact candidates on the surface.** Each candidate lies on (within ``surface_tolerance`` of) a collision
  primitive of its link, outside every other primitive of that link, and its normal is that surface's outward
  normal (within ``acos(normal_min_cos)``).
- **Canonical pose free of self-penetration.** In the canonical pose, no collision primitive reaches more than
  ``penetration_tolerance`` into a primitive of another link, except a link and its geometric parent (its
  nearest ancestor with geometry), which meet at their joint by design; surface samples ``penetration_spacing``
  apart measure the depth (hand shapes do not collide with each other in validation, but a deep overlap means a
  fitted primitive is coarser than the hand). And, a second check, no sphere pair that E_spen tests overlaps
  (E_spen is 0 there).
- **Joint limits.** Finite, lower below upper, a range of at most one turn, unit axes, the canonical pose within.
- **Couplings.** Valid distinct joints, a finite nonzero ratio, a non-negative tolerance, one leader per follower
  and no follower leading another; the coupled range is not empty (some leader angle within its limits puts the
  follower within its own), and the canonical pose honours every coupling.
"""

from __future__ import annotations

import dataclasses
import math
import os
import xml.etree.ElementTree as ET

import numpy as np

from dgn_warp.errors import InputError

from . import _resolve, load_hand, read_spec
from .kinematics import link_transforms, quat_to_matrix
from .model import GeomType, HandModel
from .primitives import primitive_distance

__all__ = ["CheckConfig", "CheckResult", "check_hand", "format_checks"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class CheckConfig:
    fk_poses: int = 16  # random joint vectors compared with the reference
    fk_tolerance: float = 1e-6  # [m] for positions; the same number bounds rotation-matrix entries
    surface_tolerance: float = 1e-5  # [m] candidate distance from its primitive's surface (specs round to 1 um)
    normal_min_cos: float = 0.95  # stored normal vs the surface normal
    penetration_tolerance: float = 1e-3  # [m] allowed depth between primitives of non-adjacent links
    penetration_spacing: float = 1e-3  # [m] surface sample spacing of the penetration measurement
    seed: int = 0


@dataclasses.dataclass(frozen=True, kw_only=True)
class CheckResult:
    name: str
    passed: bool
    detail: str


# --- primitive geometry ---------------------------------------------------------------------------------------


def _in_geom_frame(hand: HandModel, g: int, local: np.ndarray) -> np.ndarray:
    """Link-frame points (M, 3) of geom g's link in g's frame."""
    return (np.asarray(local, dtype=np.float64) - hand.geom_pos[g]) @ quat_to_matrix(hand.geom_quat[g])


# --- FK against the reference -------------------------------------------------------------------------------


def _random_joints(hand: HandModel, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    q = rng.uniform(hand.joint_lower, hand.joint_upper, size=(n, hand.num_joints))
    for f, l, ratio, _ in hand.couplings:  # a follower as its leader moves it (mimic joints need this)
        q[:, f] = ratio * q[:, l]
    return q


def _mujoco_model(spec: dict, spec_path: str):
    import mujoco

    m = spec["mjcf"]
    file = _resolve(spec, m["file"], spec_path)
    try:
        if ET.parse(file).getroot().find("worldbody") is not None:
            return mujoco.MjModel.from_xml_path(file)
        # a body fragment: MuJoCo compiles it inside a wrapper naming the spec's asset files and mesh folder
        mesh_dir = _resolve(spec, m["mesh_dir"], spec_path) if m.get("mesh_dir") else os.path.dirname(file)
        includes = []
        for a in m.get("asset_files", []):
            path = _resolve(spec, a, spec_path)
            tags = {c.tag for c in ET.parse(path).getroot()}
            asset_only = tags <= {"mesh", "texture", "material", "hfield", "skin"}
            includes.append(f'<asset><include file="{path}"/></asset>' if asset_only else f'<include file="{path}"/>')
        xml = (f'<mujoco><compiler angle="{m.get("angle", "radian")}" meshdir="{mesh_dir}"/>{"".join(includes)}'
               f'<worldbody><include file="{file}"/></worldbody></mujoco>')
        return mujoco.MjModel.from_xml_string(xml)
    except (ValueError, ET.ParseError, OSError) as e:  # mujoco raises ValueError for XML and compile errors
        raise _ReferenceFailed(f"MuJoCo cannot compile {os.path.basename(file)}: {' '.join(str(e).split())}")


class _ReferenceFailed(Exception):
    """The reference could not load the hand's file: the FK check fails with this message."""


def _worst(err: dict) -> str:
    name, value = max(err.items(), key=lambda kv: kv[1])
    return f"{value:.2e} at {name}"


def _fk_mujoco(hand: HandModel, spec: dict, spec_path: str, q: np.ndarray, tol: float) -> CheckResult:
    import mujoco

    model = _mujoco_model(spec, spec_path)
    data = mujoco.MjData(model)

    def ident(kind, name):
        return mujoco.mj_name2id(model, kind, name)

    bodies = [ident(mujoco.mjtObj.mjOBJ_BODY, n) for n in hand.link_names]
    joints = [ident(mujoco.mjtObj.mjOBJ_JOINT, n) for n in hand.joint_names]
    missing = [n for n, b in zip(hand.link_names, bodies) if b < 0] + [n for n, j in zip(hand.joint_names, joints)
                                                                       if j < 0]
    if missing:
        return CheckResult(name="FK vs MuJoCo", passed=False, detail=f"MuJoCo's model lacks {', '.join(missing[:4])}")
    fitted = {str(e.get("name")) for e in spec.get("fitted_collision", []) if isinstance(e, dict)}
    geoms = [(g, ident(mujoco.mjtObj.mjOBJ_GEOM, n)) for g, n in enumerate(hand.geom_names) if n not in fitted]
    geoms = [(g, m) for g, m in geoms if m >= 0]
    err_link, err_geom = {}, {}
    for qi in q:
        data.qpos[:] = model.qpos0
        data.qpos[[model.jnt_qposadr[j] for j in joints]] = qi
        mujoco.mj_kinematics(model, data)
        R0, p0 = data.xmat[bodies[0]].reshape(3, 3), data.xpos[bodies[0]]
        R, p = link_transforms(hand, qi)
        for i, b in enumerate(bodies):
            e = max(np.abs(R0.T @ data.xmat[b].reshape(3, 3) - R[i]).max(), np.abs(R0.T @ (data.xpos[b] - p0) - p[i]).max())
            err_link[hand.link_names[i]] = max(err_link.get(hand.link_names[i], 0.0), e)
        for g, m in geoms:
            li = hand.geom_link[g]
            Rg = R[li] @ quat_to_matrix(hand.geom_quat[g])
            Rm = R0.T @ data.geom_xmat[m].reshape(3, 3)
            e = np.abs(R0.T @ (data.geom_xpos[m] - p0) - (R[li] @ hand.geom_pos[g] + p[li])).max()
            t = int(hand.geom_type[g])
            if t == GeomType.BOX:
                e = max(e, np.abs(Rm - Rg).max())
            elif t == GeomType.CAPSULE:  # only the axis matters
                e = max(e, 1.0 - abs(float(Rm[:, 2] @ Rg[:, 2])))
            n_size = {GeomType.BOX: 3, GeomType.CAPSULE: 2, GeomType.SPHERE: 1}[GeomType(t)]
            e = max(e, np.abs(model.geom_size[m][:n_size] - hand.geom_size[g][:n_size]).max())
            err_geom[hand.geom_names[g]] = max(err_geom.get(hand.geom_names[g], 0.0), e)
    worst = max([*err_link.values(), *err_geom.values()])
    detail = (f"{len(q)} poses, {len(bodies)} links, {len(geoms)} file primitives: worst link {_worst(err_link)}"
              + (f", worst primitive {_worst(err_geom)}" if err_geom else ""))
    return CheckResult(name="FK vs MuJoCo", passed=bool(worst <= tol), detail=detail)


def _fk_yourdfpy(hand: HandModel, spec: dict, spec_path: str, q: np.ndarray, tol: float) -> CheckResult:
    import yourdfpy

    file = _resolve(spec, spec["urdf"]["file"], spec_path)
    try:
        robot = yourdfpy.URDF.load(file, load_meshes=False, build_collision_scene_graph=False,
                                   load_collision_meshes=False)
    except (ValueError, KeyError, OSError, ET.ParseError) as e:
        raise _ReferenceFailed(f"yourdfpy cannot load {os.path.basename(file)}: {' '.join(str(e).split())}")
    actuated = set(robot.actuated_joint_names)
    missing = [n for n in hand.link_names if n not in robot.link_map]
    if missing:
        return CheckResult(name="FK vs yourdfpy", passed=False, detail=f"yourdfpy lacks links {', '.join(missing[:4])}")
    err = {}
    for qi in q:
        robot.update_cfg({n: v for n, v in zip(hand.joint_names, qi) if n in actuated})
        R, p = link_transforms(hand, qi)
        for i, link in enumerate(hand.link_names):
            T = robot.get_transform(frame_to=link, frame_from=hand.link_names[0])
            err[link] = max(err.get(link, 0.0), np.abs(T[:3, :3] - R[i]).max(), np.abs(T[:3, 3] - p[i]).max())
    return CheckResult(name="FK vs yourdfpy", passed=bool(max(err.values()) <= tol),
                       detail=f"{len(q)} poses, {len(err)} links: worst {_worst(err)}")


def check_fk(hand: HandModel, spec: dict, spec_path: str, config: CheckConfig = CheckConfig()) -> CheckResult:
    q = _random_joints(hand, config.fk_poses, config.seed)
    urdf = "urdf" in spec
    try:
        return (_fk_yourdfpy if urdf else _fk_mujoco)(hand, spec, spec_path, q, config.fk_tolerance)
    except _ReferenceFailed as e:
        return CheckResult(name="FK vs yourdfpy" if urdf else "FK vs MuJoCo", passed=False, detail=str(e))


# --- contact candidates ---------------------------------------------------------------------------------------


def check_candidates(hand: HandModel, config: CheckConfig = CheckConfig()) -> CheckResult:
    K = len(hand.contact_link)
    off = np.full(K, np.inf)  # distance from the nearest primitive surface of the candidate's link
    buried = np.zeros(K, bool)  # inside another primitive of the same link
    cos = np.full(K, -1.0)
    for g in range(len(hand.geom_names)):
        rows = np.flatnonzero(hand.contact_link == hand.geom_link[g])
        if not len(rows):
            continue
        d, n = primitive_distance(hand.geom_type[g], hand.geom_size[g], _in_geom_frame(hand, g, hand.contact_point[rows]))
        n = n @ quat_to_matrix(hand.geom_quat[g]).T
        off[rows] = np.minimum(off[rows], np.abs(d))
        on = np.abs(d) <= config.surface_tolerance  # on this primitive's surface: its normal must match
        c = np.einsum("ij,ij->i", n, hand.contact_normal[rows])
        cos[rows[on]] = np.maximum(cos[rows[on]], c[on])
        buried[rows] |= d < -config.surface_tolerance
    far = off > config.surface_tolerance
    bad_normal = cos < config.normal_min_cos
    bad = far | buried | bad_normal
    if not K:
        return CheckResult(name="candidates on surface", passed=False, detail="the spec has no contact candidates")
    detail = (f"{K} candidates: max distance {np.max(off) * 1e3:.4f} mm, min normal cos {np.min(cos):.3f}, "
              f"{int(buried.sum())} inside another primitive")
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        why = "off the surface" if far[k] else ("inside another primitive" if buried[k] else "normal not outward")
        detail += f"; {int(bad.sum())} bad, first #{k} on {hand.link_names[hand.contact_link[k]]} ({why})"
    return CheckResult(name="candidates on surface", passed=not bad.any(), detail=detail)


# --- self-penetration -----------------------------------------------------------------------------------------


def geometric_parents(hand: HandModel) -> np.ndarray:
    """(L,) the nearest ancestor of each link that carries collision geometry (-1 for none)."""
    has = set(int(i) for i in hand.geom_link)
    out = np.full(hand.num_links, -1)
    for i in range(hand.num_links):
        a = hand.link_parent[i]
        while a >= 0 and a not in has:
            a = hand.link_parent[a]
        out[i] = a
    return out


def primitive_penetration(hand: HandModel, joints: np.ndarray, spacing: float
                          ) -> tuple[float, tuple[int, int] | None]:
    """The deepest [m] any primitive reaches into a primitive of a non-adjacent link in pose ``joints`` (J,),
    and the geom pair (None when no pair is tested)."""
    from dgn_warp.sampling import primitive_grid

    R, p = link_transforms(hand, joints)
    gpar = geometric_parents(hand)
    world = []
    for g in range(len(hand.geom_names)):
        local, _ = primitive_grid(GeomType(int(hand.geom_type[g])), hand.geom_size[g], spacing)
        li = hand.geom_link[g]
        world.append((local @ quat_to_matrix(hand.geom_quat[g]).T + hand.geom_pos[g]) @ R[li].T + p[li])
    worst, pair = 0.0, None
    for a in range(len(hand.geom_names)):
        for b in range(len(hand.geom_names)):
            la, lb = int(hand.geom_link[a]), int(hand.geom_link[b])
            if la == lb or gpar[la] == lb or gpar[lb] == la:
                continue
            local = (world[a] - p[lb]) @ R[lb]  # into b's link frame
            d, _ = primitive_distance(hand.geom_type[b], hand.geom_size[b], _in_geom_frame(hand, b, local))
            depth = max(0.0, -float(d.min()))
            if pair is None or depth > worst:
                worst, pair = depth, (a, b)
    return worst, pair


def check_primitive_penetration(hand: HandModel, config: CheckConfig = CheckConfig()) -> CheckResult:
    depth, pair = primitive_penetration(hand, hand.canonical_joints, config.penetration_spacing)
    detail = f"deepest {depth * 1e3:.2f} mm between non-adjacent links"
    if depth > 0:
        detail += f" ({hand.geom_names[pair[0]]} into {hand.geom_names[pair[1]]})"
    return CheckResult(name="canonical pose: primitives", passed=bool(depth <= config.penetration_tolerance),
                       detail=detail + f"; tolerance {config.penetration_tolerance * 1e3:g} mm")


def check_sphere_penetration(hand: HandModel) -> CheckResult:
    R, p = link_transforms(hand, hand.canonical_joints)
    c = np.einsum("kij,kj->ki", R[hand.sphere_link], hand.sphere_center) + p[hand.sphere_link]
    a, b = hand.sphere_pairs.T if len(hand.sphere_pairs) else (np.zeros(0, int), np.zeros(0, int))
    overlap = hand.sphere_radius[a] + hand.sphere_radius[b] - np.linalg.norm(c[a] - c[b], axis=1)
    bad = overlap > 0
    detail = f"{len(hand.sphere_radius)} spheres, {len(overlap)} pairs tested by E_spen, {int(bad.sum())} overlapping"
    if bad.any():
        k = int(np.argmax(overlap))
        detail += (f" (worst {overlap[k] * 1e3:.2f} mm: {hand.link_names[hand.sphere_link[a[k]]]} and "
                   f"{hand.link_names[hand.sphere_link[b[k]]]})")
    return CheckResult(name="canonical pose: E_spen", passed=not bad.any(), detail=detail)


# --- joints and couplings -------------------------------------------------------------------------------------


def check_joint_limits(hand: HandModel) -> CheckResult:
    lo, hi, q = hand.joint_lower, hand.joint_upper, hand.canonical_joints
    problems = []
    for j, name in enumerate(hand.joint_names):
        if not (np.isfinite(lo[j]) and np.isfinite(hi[j]) and lo[j] < hi[j]):
            problems.append(f"{name} limits [{lo[j]:g}, {hi[j]:g}] are not a range")
        elif hi[j] - lo[j] > 2 * math.pi + 1e-9:
            problems.append(f"{name} range {hi[j] - lo[j]:.2f} rad exceeds a turn")
        if not lo[j] - 1e-9 <= q[j] <= hi[j] + 1e-9:
            problems.append(f"{name} canonical {q[j]:g} outside [{lo[j]:g}, {hi[j]:g}]")
        if abs(np.linalg.norm(hand.joint_axis[j]) - 1) > 1e-6:
            problems.append(f"{name} axis is not unit")
    detail = f"{hand.num_joints} joints, ranges {np.min(hi - lo):.2f}..{np.max(hi - lo):.2f} rad"
    return CheckResult(name="joint limits", passed=not problems,
                       detail=detail + (f"; {len(problems)} problems, first: {problems[0]}" if problems else ""))


def check_couplings(hand: HandModel) -> CheckResult:
    lo, hi, q, names = hand.joint_lower, hand.joint_upper, hand.canonical_joints, hand.joint_names
    problems = []
    followers = [int(f) for f, *_ in hand.couplings]
    leaders = {int(l) for _, l, *_ in hand.couplings}
    for f, l, ratio, tol in hand.couplings:
        f, l = int(f), int(l)
        if not (0 <= f < hand.num_joints and 0 <= l < hand.num_joints) or f == l:
            problems.append(f"coupling ({f}, {l}) does not name two joints")
            continue
        what = f"{names[f]} = {ratio:g} * {names[l]}"
        if not (math.isfinite(ratio) and ratio != 0 and math.isfinite(tol) and tol >= 0):
            problems.append(f"{what}: ratio or tolerance {tol:g} is not sane")
            continue
        if followers.count(f) > 1:
            problems.append(f"{names[f]} follows several joints")
        if f in leaders:
            problems.append(f"{names[f]} both follows and leads")
        a, b = sorted((ratio * lo[l], ratio * hi[l]))
        if b < lo[f] - tol or a > hi[f] + tol:
            problems.append(f"{what}: no leader angle puts the follower within its limits")
        if abs(q[f] - ratio * q[l]) > tol + 1e-6:
            problems.append(f"{what}: the canonical pose is {abs(q[f] - ratio * q[l]):.3g} rad off")
    detail = f"{len(hand.couplings)} couplings"
    return CheckResult(name="couplings", passed=not problems,
                       detail=detail + (f"; {len(problems)} problems, first: {problems[0]}" if problems else ""))


# --- all of them ----------------------------------------------------------------------------------------------


def check_hand(name_or_path: str, config: CheckConfig = CheckConfig()) -> tuple[HandModel, list[CheckResult]]:
    """Load a hand (InputError for a bad name or spec) and run every check on it."""
    spec, path = read_spec(name_or_path)
    hand = load_hand(name_or_path, visuals=False)
    if "urdf" not in spec and "mjcf" not in spec:
        raise InputError(path, "hand spec has no 'urdf' or 'mjcf' block")
    return hand, [check_fk(hand, spec, path, config), check_candidates(hand, config),
                  check_primitive_penetration(hand, config), check_sphere_penetration(hand),
                  check_joint_limits(hand), check_couplings(hand)]


def format_checks(results: list[CheckResult]) -> str:
    w = max(len(r.name) for r in results)
    return "\n".join(f"{r.name:<{w}}  {'pass' if r.passed else 'FAIL'}  {r.detail}" for r in results)
