"""What every grasp ``.npy`` layout shares: the reference's palm-pose keys, its rotation convention (static-axis
x-y-z Euler angles, "sxyz": R = Rz(z) Ry(y) Rx(x)) and the per-grasp fields written beside the pose. Both
:mod:`dgn_warp.reference_format` (DexGraspNet's list of dicts) and :mod:`dgn_warp.config_dict_format` (Get a Grip's
dict of arrays) build on it.
"""

from __future__ import annotations

import numpy as np

from dgn_warp.energy_terms import ENERGY_TERMS
from dgn_warp.grasps import GraspSet

TRANSLATION_KEYS = ("WRJTx", "WRJTy", "WRJTz")  # palm translation [m]
ROTATION_KEYS = ("WRJRx", "WRJRy", "WRJRz")  # palm rotation, static-axis x-y-z Euler angles [rad]


def euler_sxyz_to_matrix(e: np.ndarray) -> np.ndarray:
    """(N, 3) static-axis x-y-z Euler angles [rad] -> (N, 3, 3) rotations R = Rz Ry Rx."""
    e = np.asarray(e, dtype=np.float64).reshape(-1, 3)
    cx, cy, cz = np.cos(e).T
    sx, sy, sz = np.sin(e).T
    return np.stack([
        np.stack([cz * cy, cz * sy * sx - sz * cx, cz * sy * cx + sz * sx], -1),
        np.stack([sz * cy, sz * sy * sx + cz * cx, sz * sy * cx - cz * sx], -1),
        np.stack([-sy, cy * sx, cy * cx], -1),
    ], -2)


def matrix_to_euler_sxyz(R: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotations -> (N, 3) static-axis x-y-z Euler angles [rad] (y in [-pi/2, pi/2])."""
    R = np.asarray(R, dtype=np.float64).reshape(-1, 3, 3)
    sy = -np.clip(R[:, 2, 0], -1.0, 1.0)
    y = np.arcsin(sy)
    gimbal = np.abs(sy) > 1 - 1e-9
    x = np.where(gimbal, 0.0, np.arctan2(R[:, 2, 1], R[:, 2, 2]))
    z = np.where(gimbal, np.arctan2(-R[:, 0, 1], R[:, 1, 1]), np.arctan2(R[:, 1, 0], R[:, 0, 0]))
    return np.stack([x, y, z], 1)


# Per-grasp scalar fields beyond the pose, as (key in the .npy dict, GraspSet field or "terms.<name>", kind):
# the reference's own keys for its energies, GraspSet field names for the rest.
EXTRA_FIELDS = (
    ("energy", "energy", float),
    *((t, f"terms.{t}", float) for t in ENERGY_TERMS),
    ("passed_filter", "passed_filter", bool),
    ("sim_success", "sim_success", bool),
    ("sim_success_strict", "sim_success_strict", bool),
    ("object_displacement", "object_displacement", float),
    ("object_rotation", "object_rotation", float),
    ("max_penetration", "max_penetration", float),
    ("q1", "q1", float),
    ("contact_distance_max", "contact_distance_max", float),
    ("closure_q1", "closure_q1", float),
)


def field_values(grasps: GraspSet, field: str) -> np.ndarray:
    """The (N,) values of an EXTRA_FIELDS field name (a GraspSet attribute or ``terms.<name>``)."""
    return grasps.terms[field[len("terms."):]] if field.startswith("terms.") else getattr(grasps, field)
