"""Initial hand poses: palms on the object's convex hull, facing it within a cone, joints jittered.

The palm's facing direction and reach come from the hand description (``palm_normal``, ``palm_center`` and the
canonical pose), so a new hand needs no hand-specific initialization code.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from dgn_warp.field_ranges import FRACTION, NON_NEGATIVE, POSITIVE_INT, Range, check_fields, checked
from dgn_warp.hands import GeomType, HandModel
from dgn_warp.hands.kinematics import link_transforms, quat_to_matrix
from dgn_warp.pose import pose_vectors
from dgn_warp.random_streams import GraspKeys, Stream
from dgn_warp.sampling import farthest_point_order


HALF_TURN = Range(low=0, high=math.pi, rule="in [0, pi] rad")


@dataclasses.dataclass(frozen=True, kw_only=True)
class InitConfig:
    """Initialization parameters.

    The reference inflates the hull by 0.2 m and backs the palm off 0.2–0.3 m, sized for 6000 steps. Here the
    palm anchors are drawn from the hull inflated as the reference's (which sets the spread of approach
    directions), but the back-off is measured from the hull itself to the hand's *nearest geometry* (its reach
    in front of the palm, computed from the canonical pose), so the hand starts just clear of the object whatever
    its size.
    """

    backoff: tuple[float, float] = (0.005, 0.025)  # [m] gap between hull and the hand's front, uniform in range
    # [m] the palm anchors are spread over the hull inflated by this much (the reference's 0.2 m), so approach
    # directions spread over the sphere of directions instead of following the hull's face area: a flat
    # object's two faces hold nearly all of its hull's area. On a 3 mm plate 83 % of 64 bare-hull anchors face a
    # face (within 45 deg), 39 % inflated by 0.2 m (29 % for uniform directions), and the rim gets the rest.
    # 0 spreads them over the hull itself.
    hull_inflation: float = checked(0.2, NON_NEGATIVE)
    # [rad] jitter of the approach direction about the inward hull normal
    cone_half_angle: float = checked(math.pi / 6, HALF_TURN)
    joint_jitter: float = checked(0.1, NON_NEGATIVE)  # truncated-normal sigma as a fraction of each joint's range
    # samples of the inflated hull the palm anchors are drawn from (and their period)
    hull_samples: int = checked(4000, POSITIVE_INT)
    # share of grasps whose roll about the approach lays the hand's finger-width axis (the thumb's side to the
    # little finger's) along the object's thinnest extent across the approach, so that the thumb and the fingers
    # oppose across it (a pinch across a plate, a rod); the rest roll uniformly, as the reference's do. 0 = the
    # reference's rule. Measured in benchmarks/RESULTS.md (issue 13): it passes more plate grasps, but no more hold.
    pinch_roll: float = checked(0.0, FRACTION)
    # [rad] half-width of the uniform jitter about that roll
    pinch_roll_jitter: float = checked(math.pi / 12, HALF_TURN)

    def __post_init__(self):
        check_fields(self)  # each field's own range, declared with it (dgn_warp.field_ranges)
        b = self.backoff
        if isinstance(b, list):  # as read from JSON
            b = tuple(b)
            object.__setattr__(self, "backoff", b)
        if not (isinstance(b, tuple) and len(b) == 2 and all(NON_NEGATIVE.allows(v) for v in b) and b[0] <= b[1]):
            raise ValueError(f"InitConfig.backoff must be a (low, high) pair with 0 <= low <= high [m], got {b!r}")


def hand_reach(hand: HandModel) -> float:
    """[m] how far the canonical hand's geometry extends in front of the palm centre along the palm normal."""
    R, p = link_transforms(hand, hand.canonical_joints)
    reach = 0.0
    for g in range(len(hand.geom_names)):
        li = hand.geom_link[g]
        c = R[li] @ hand.geom_pos[g] + p[li]
        Rg = R[li] @ quat_to_matrix(hand.geom_quat[g])
        s = hand.geom_size[g]
        if hand.geom_type[g] == GeomType.CAPSULE:  # ends of the axis plus radius
            ends = [c + Rg[:, 2] * s[1], c - Rg[:, 2] * s[1]]
            ext = max(float((e - hand.palm_center) @ hand.palm_normal) for e in ends) + s[0]
        elif hand.geom_type[g] == GeomType.BOX:
            ext = float((c - hand.palm_center) @ hand.palm_normal) + float(np.abs(Rg.T @ hand.palm_normal) @ s)
        else:  # sphere
            ext = float((c - hand.palm_center) @ hand.palm_normal) + s[0]
        reach = max(reach, ext)
    return reach


def _rotation_aligning(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N,3,3) rotations taking unit vectors a (3,) to b (N,3)."""
    v = np.cross(a, b)
    c = b @ a
    k = np.zeros((len(b), 3, 3))
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
    k = k - k.transpose(0, 2, 1)
    fac = 1.0 / np.maximum(1.0 + c, 1e-9)
    R = np.eye(3)[None] + k + (k @ k) * fac[:, None, None]
    # a == -b: rotate by pi about any axis perpendicular to a
    flip = c < -1 + 1e-9
    if flip.any():
        perp = np.cross(a, [1.0, 0, 0]) if abs(a[0]) < 0.9 else np.cross(a, [0, 1.0, 0])
        perp /= np.linalg.norm(perp)
        R[flip] = 2 * np.outer(perp, perp) - np.eye(3)
    return R


def _axis_angle(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """(N,3,3) from unit axes (N,3) and angles (N,)."""
    k = np.zeros((len(axis), 3, 3))
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
    k = k - k.transpose(0, 2, 1)
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3)[None] + s * k + (1 - c) * (k @ k)


def _support_points(vertices: np.ndarray, directions: np.ndarray, chunk_bytes: int = 1 << 26) -> np.ndarray:
    """Index (D,) of the vertex of ``vertices`` (V, 3) farthest along each of ``directions`` (D, 3), computed in
    chunks of at most ``chunk_bytes`` of projections."""
    step = max(1, chunk_bytes // (8 * max(len(vertices), 1)))
    return np.concatenate([np.argmax(vertices @ directions[i:i + step].T, axis=0)
                           for i in range(0, len(directions), step)])


def _mean_width(vertices: np.ndarray, n_dir: int = 256) -> float:
    """[m] the mean width of the convex hull of ``vertices`` (V, 3), over ``n_dir`` Fibonacci directions."""
    from dgn_warp.sampling import fibonacci_sphere

    u = fibonacci_sphere(n_dir)
    hi = vertices[_support_points(vertices, u)]
    lo = vertices[_support_points(vertices, -u)]
    return float(np.mean(np.sum((hi - lo) * u, axis=1)))


@dataclasses.dataclass(frozen=True)
class PalmAnchors:
    """Where palms start on one object: points on its convex hull in farthest-point order, with outward normals.

    They are samples of the hull inflated by ``hull_inflation`` r (the Minkowski sum of the hull and a ball of
    radius r), each stored as the hull point it grew from and its outward normal there. Steiner's formula splits
    the inflated surface's area into the hull's faces moved out (area A), edges swept into cylinders and vertices
    into spherical pieces (together 4 pi r w + 4 pi r^2, w the mean width). So a share A / total of the samples
    are hull-surface samples with their face normals, and the rest are support points: a uniform random direction
    u and the hull vertex farthest along it, normal u (the edge cylinders are drawn as the vertex pieces next to
    them, which keeps the directions and moves the point to the edge's end). Farthest-point order runs on the
    inflated points (anchor + r normal), so the first anchors spread over directions as well as positions.

    Grasp i starts at anchor ``i mod hull_samples``. Farthest-point order is greedy, so its first k points do not
    depend on how many more are computed: the first grasps of a job are spread over the object as well as all of
    them, and a grasp's anchor depends only on its index, never on the batch it is optimized in.
    """

    points: np.ndarray  # (K, 3) float64 [m], K = min(needed, hull_samples)
    normals: np.ndarray  # (K, 3) float64, outward unit normals of the hull faces the points lie on
    hull_samples: int  # the period of the anchor sequence
    extent: np.ndarray | None = None  # (3, 3) float64 [m^2] covariance of the hull's surface: its long axes

    @classmethod
    def build(cls, obj, count: int, *, seed: int, config: InitConfig = InitConfig()) -> "PalmAnchors":
        """Anchors for grasps 0..count-1 on ``obj`` (an ObjectAsset; only its ``vertices`` (V, 3) [m] are read, so
        any mesh with them will do); ``seed`` seeds the hull sampling and the farthest-point start."""
        import trimesh

        from dgn_warp.convex_parts import convex_hull_mesh

        rng = np.random.default_rng(seed)
        hull = convex_hull_mesh(obj.vertices)  # trimesh's hull without its clean-up: ~0.5 GB less on 1M faces
        r, m = float(config.hull_inflation), int(config.hull_samples)
        area = float(hull.area)
        hv = np.asarray(hull.vertices, dtype=np.float64)
        side = 4 * math.pi * r * (_mean_width(hv) + r) if r > 0 else 0.0  # edges' and vertices' share of the area
        n_face = min(m, max(1, int(round(m * area / (area + side)))))
        samples, face = trimesh.sample.sample_surface(hull, n_face, seed=int(rng.integers(2**31)))
        points = np.asarray(samples, dtype=np.float64)
        normals = np.asarray(hull.face_normals[face], dtype=np.float64)
        start_rng = np.random.default_rng(int(rng.integers(2**31)))
        if n_face < m:
            u = np.random.default_rng(int(rng.integers(2**31))).normal(size=(m - n_face, 3))
            u /= np.linalg.norm(u, axis=1, keepdims=True)
            points = np.concatenate([points, hv[_support_points(hv, u)]])
            normals = np.concatenate([normals, u])
        start = int(start_rng.integers(len(points)))
        order = farthest_point_order(points + r * normals, min(count, m), start=start)
        extent = np.cov(points[:n_face].T) if n_face > 3 else np.eye(3)  # the hull-surface samples alone
        return cls(points=points[order], normals=normals[order], hull_samples=m, extent=extent)

    def take(self, index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Anchor points (n, 3) and outward normals (n, 3) of the grasps with these indices."""
        k = np.asarray(index, dtype=np.int64) % self.hull_samples
        if k.size and k.max() >= len(self.points):
            raise ValueError(f"anchors were built for {len(self.points)} grasps, grasp {int(k.max())} asked for")
        return self.points[k], self.normals[k]


def finger_width_axis(hand: HandModel) -> np.ndarray:
    """(3,) unit axis in the root frame across the fingers: perpendicular to the palm normal and to the direction
    from the palm centre to the canonical pose's finger contact candidates (the fingers' length)."""
    R, p = link_transforms(hand, hand.canonical_joints)
    on_fingers = hand.contact_link != 0
    links = hand.contact_link[on_fingers]
    pts = np.einsum("kij,kj->ki", R[links], hand.contact_point[on_fingers]) + p[links]
    n = hand.palm_normal / np.linalg.norm(hand.palm_normal)
    length = pts.mean(axis=0) - hand.palm_center
    length -= (length @ n) * n
    width = np.cross(n, length)
    return width / max(float(np.linalg.norm(width)), 1e-12)


def _pinch_roll(hand, anchors, approach, R, keys, config, angle):
    """Roll angles (n,) [rad] about ``approach`` (n, 3): for a ``config.pinch_roll`` share of the grasps, the one
    taking the hand's width axis (after ``R`` (n, 3, 3)) onto the object's thinnest extent across the approach,
    either way round, jittered; ``angle`` (n,) for the rest."""
    if anchors.extent is None:
        raise ValueError("InitConfig.pinch_roll needs PalmAnchors built by PalmAnchors.build (no extent given)")
    v = keys.uniform(Stream.INITIAL_ROLL, 3)
    across = np.eye(3)[None] - approach[:, :, None] * approach[:, None, :]  # projectors onto the plane across
    _, vecs = np.linalg.eigh(across @ anchors.extent[None] @ across)
    target = vecs[:, :, 1]  # ascending: 0 is the approach itself (projected out), 1 the thinnest extent across it
    width = np.einsum("nij,j->ni", R, finger_width_axis(hand))
    phi = np.arctan2(np.einsum("ni,ni->n", approach, np.cross(width, target)), np.einsum("ni,ni->n", width, target))
    aligned = phi + np.pi * (v[:, 1] < 0.5) + config.pinch_roll_jitter * (2 * v[:, 2] - 1)
    return np.where(v[:, 0] < config.pinch_roll, aligned, angle)


def initial_poses(hand: HandModel, anchors: PalmAnchors, keys: GraspKeys,
                  config: InitConfig = InitConfig()) -> np.ndarray:
    """(n, 9 + J) float32 initial pose vectors [m, 6D rotation, rad] of the grasps ``keys`` names.

    Every random choice of grasp i is drawn from its own keyed streams, so its pose does not depend on which
    other grasps are initialized with it.
    """
    anchor, normal = anchors.take(keys.index)
    u = keys.uniform(Stream.INITIAL_POSE_UNIFORM, 3)
    z = keys.normal(Stream.INITIAL_POSE_NORMAL, 3 + hand.num_joints)

    # approach direction: inward normal jittered uniformly within the cone's solid angle
    cos_t = 1 - u[:, 0] * (1 - math.cos(config.cone_half_angle))
    theta = np.arccos(cos_t)
    perp = np.cross(normal, z[:, :3])
    perp /= np.linalg.norm(perp, axis=1, keepdims=True)
    approach = np.einsum("nij,nj->ni", _axis_angle(perp, theta), -normal)

    R = _rotation_aligning(hand.palm_normal, approach)
    angle = u[:, 1] * (2 * np.pi)
    if config.pinch_roll > 0:
        angle = _pinch_roll(hand, anchors, approach, R, keys, config, angle)
    R = _axis_angle(approach, angle) @ R

    gap = config.backoff[0] + u[:, 2] * (config.backoff[1] - config.backoff[0])
    back = hand_reach(hand) + gap
    palm_centre = anchor - approach * back[:, None]
    root = palm_centre - np.einsum("nij,j->ni", R, hand.palm_center)

    lo, hi = hand.joint_lower, hand.joint_upper
    sigma = config.joint_jitter * (hi - lo)
    jitter = np.clip(z[:, 3:], -2, 2)  # truncate the normal at two sigma
    joints = np.clip(hand.canonical_joints + jitter * sigma, lo, hi)

    return pose_vectors(root, R, joints)

