"""The hand description: kinematics, collision primitives, contact candidates and penetration spheres, as arrays.

A :class:`HandModel` is plain numpy data, independent of any device. Conventions:

- Link 0 is the root (the palm for the ShadowHand). Links are in topological order: ``link_parent[i] < i``.
- Quaternions are stored ``(x, y, z, w)``, Warp's order. The USD layer converts to real-first.
- A link's world transform is ``X_parent * X_offset * T(joint_pos) * R(joint_axis, q) * T(-joint_pos)``; links without
  a joint have ``link_joint == -1`` and are rigidly attached.
- Lengths are metres, angles radians.
- A model is immutable, its arrays included (they are read-only): ``load_hand`` caches models, so a change made
  through one caller's model would reach every later caller.
"""

from __future__ import annotations

import dataclasses
import enum

import numpy as np

# [m] the object radius a hand spec without ``object_scale`` is sized for: DexGraspNet's middle scale, chosen for the
# ShadowHand (its scales are 0.06-0.15 m)
DEFAULT_OBJECT_SCALE = 0.1


class GeomType(enum.IntEnum):
    """Collision primitive types, of host code and kernels alike (Warp compiles a member in a kernel to its value)."""

    CAPSULE = 0  # size = (radius, half_length, 0): axis along the geom's local z
    BOX = 1  # size = half extents (x, y, z)
    SPHERE = 2  # size = (radius, 0, 0)


@dataclasses.dataclass(frozen=True, kw_only=True)
class VisualMesh:
    """A render mesh rigidly attached to a link (used by the USD stage and previews)."""

    link: int
    name: str
    vertices: np.ndarray  # (V, 3) [m], in the link frame
    faces: np.ndarray  # (F, 3) int

    def __post_init__(self):
        _freeze_arrays(self)


def _freeze_arrays(instance) -> None:
    """Make every numpy array field of a dataclass instance read-only."""
    for field in dataclasses.fields(instance):
        value = getattr(instance, field.name)
        if isinstance(value, np.ndarray):
            value.flags.writeable = False


@dataclasses.dataclass(frozen=True, kw_only=True)
class HandModel:
    """A hand as data. See the module docstring for conventions.

    Shapes: L links, J joints, G collision geoms, K contact candidates, S penetration spheres.
    """

    name: str
    link_names: tuple[str, ...]  # (L,)
    link_parent: np.ndarray  # (L,) int32, -1 for the root
    link_offset_pos: np.ndarray  # (L, 3) [m], link frame in the parent link frame
    link_offset_quat: np.ndarray  # (L, 4) xyzw
    link_joint: np.ndarray  # (L,) int32, index into joints or -1
    joint_names: tuple[str, ...]  # (J,) the hand's own names (MJCF names for the ShadowHand)
    joint_axis: np.ndarray  # (J, 3) unit axis in the child link frame
    joint_pos: np.ndarray  # (J, 3) [m] joint anchor in the child link frame
    joint_lower: np.ndarray  # (J,) [rad]
    joint_upper: np.ndarray  # (J,) [rad]
    geom_names: tuple[str, ...]  # (G,)
    geom_link: np.ndarray  # (G,) int32
    geom_type: np.ndarray  # (G,) int32, GeomType
    geom_pos: np.ndarray  # (G, 3) [m] in the link frame
    geom_quat: np.ndarray  # (G, 4) xyzw
    geom_size: np.ndarray  # (G, 3) [m], see GeomType
    contact_link: np.ndarray  # (K,) int32
    contact_point: np.ndarray  # (K, 3) [m] in the link frame, on the collision surface
    contact_normal: np.ndarray  # (K, 3) outward unit normal in the link frame
    sphere_link: np.ndarray  # (S,) int32
    sphere_center: np.ndarray  # (S, 3) [m] in the link frame
    sphere_radius: np.ndarray  # (S,) [m]
    sphere_pairs: np.ndarray  # (P, 2) int32, sphere index pairs tested by E_spen
    canonical_joints: np.ndarray  # (J,) [rad] an open pose
    palm_normal: np.ndarray  # (3,) unit vector in the root frame: the direction the palm faces
    palm_center: np.ndarray  # (3,) [m] a point on the palm surface in the root frame
    visuals: tuple[VisualMesh, ...] = ()
    source: str = ""  # where the kinematics came from (file path or package resource)
    # (follower joint, leader joint, ratio, tolerance [rad]): |q_f - ratio * q_l| <= tolerance (tendon couplings)
    couplings: tuple[tuple[int, int, float, float], ...] = ()
    # [m] the object radius this hand's defaults are sized for: ``dgn-warp synth --scale``, the middle of
    # ``dgn-warp dataset --scales`` and ``benchmarks/hands.py``. DexGraspNet's 0.1 m suits the ShadowHand; smaller
    # hands oppose their thumb across less (the spec's ``object_scale``)
    object_scale: float = DEFAULT_OBJECT_SCALE

    def __post_init__(self):
        _freeze_arrays(self)

    @property
    def num_links(self) -> int:
        return len(self.link_names)

    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    def link_depth(self) -> np.ndarray:
        depth = np.zeros(self.num_links, dtype=np.int32)
        for i in range(1, self.num_links):
            depth[i] = depth[self.link_parent[i]] + 1
        return depth


def tree_arrays(*, link_names, parent, off_pos, off_quat, link_joint, j_names, j_axis, j_pos, j_lo, j_hi, g_names,
                g_link, g_type, g_pos, g_quat, g_size, visuals, couplings) -> dict:
    """The kinematics dict a hand reader returns (see ``read_mjcf``), from per-item lists."""
    return dict(
        link_names=tuple(link_names),
        link_parent=np.array(parent, dtype=np.int32),
        link_offset_pos=np.array(off_pos, dtype=np.float64),
        link_offset_quat=np.array(off_quat, dtype=np.float64),
        link_joint=np.array(link_joint, dtype=np.int32),
        joint_names=tuple(j_names),
        joint_axis=np.array(j_axis, dtype=np.float64).reshape(-1, 3),
        joint_pos=np.array(j_pos, dtype=np.float64).reshape(-1, 3),
        joint_lower=np.array(j_lo, dtype=np.float64),
        joint_upper=np.array(j_hi, dtype=np.float64),
        geom_names=tuple(g_names),
        geom_link=np.array(g_link, dtype=np.int32),
        geom_type=np.array(g_type, dtype=np.int32),
        geom_pos=np.array(g_pos, dtype=np.float64).reshape(-1, 3),
        geom_quat=np.array(g_quat, dtype=np.float64).reshape(-1, 4),
        geom_size=np.array(g_size, dtype=np.float64).reshape(-1, 3),
        visual_refs=visuals,
        couplings=tuple(couplings),
    )
