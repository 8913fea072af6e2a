"""Checks of a hand spec against its own source file and against itself (``dgn-warp hand check``).

Each check returns a :class:`CheckResult` (a name, pass/fail and a one-line detail):

- **FK against an independent reference** (:mod:`dgn_warp.hands.check_fk`). Random joint vectors within the
  limits (followers of couplings set from their leaders); every kept link's frame relative to the root from
  :func:`~dgn_warp.hands.kinematics.link_transforms` must equal the reference's: MuJoCo's compiled model
  (``mj_kinematics``) for an MJCF, and yourdfpy for a URDF. For an MJCF, every named collision primitive that
  came from the file (not a fitted one) must also sit where MuJoCo puts it, with MuJoCo's size. An MJCF that is
  a body fragment without a ``<worldbody>`` (the ShadowHand's ``robot.xml``) is wrapped with the spec's asset
  files and mesh folder.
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

import math

import numpy as np

from dgn_warp.errors import InputError

from . import load_hand, read_spec
from .kinematics import link_transforms, quat_to_matrix
from .model import GeomType, HandModel
from .check_config import CheckConfig, CheckResult
from .primitives import geometric_parents, primitive_distance

__all__ = ["check_hand", "format_checks"]


# --- primitive geometry ---------------------------------------------------------------------------------------


def _in_geom_frame(hand: HandModel, g: int, local: np.ndarray) -> np.ndarray:
    """Link-frame points (M, 3) of geom g's link in g's frame."""
    return (np.asarray(local, dtype=np.float64) - hand.geom_pos[g]) @ quat_to_matrix(hand.geom_quat[g])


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
        local = _in_geom_frame(hand, g, hand.contact_point[rows])
        d, n = primitive_distance(hand.geom_type[g], hand.geom_size[g], local)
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


def primitive_penetration(hand: HandModel, joints: np.ndarray, spacing: float
                          ) -> tuple[float, tuple[int, int] | None]:
    """The deepest [m] any primitive reaches into a primitive of a non-adjacent link in pose ``joints`` (J,),
    and the geom pair (None when no pair is tested)."""
    from dgn_warp.sampling import primitive_grid

    R, p = link_transforms(hand, joints)
    gpar = geometric_parents(hand.link_parent, hand.geom_link)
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
    from .check_fk import check_fk

    return hand, [check_fk(hand, spec, path, config), check_candidates(hand, config),
                  check_primitive_penetration(hand, config), check_sphere_penetration(hand),
                  check_joint_limits(hand), check_couplings(hand)]


def format_checks(results: list[CheckResult]) -> str:
    w = max(len(r.name) for r in results)
    return "\n".join(f"{r.name:<{w}}  {'pass' if r.passed else 'FAIL'}  {r.detail}" for r in results)
