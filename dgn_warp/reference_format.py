"""Read and write DexGraspNet's own grasp files, so users can bring their existing data and take ours back.

The reference stores one ``.npy`` per object: an object array of dicts ``{"scale": float, "qpos": {...}}``. The
``qpos`` keys are ``WRJTx``, ``WRJTy``, ``WRJTz`` (palm translation [m]), ``WRJRx``, ``WRJRy``, ``WRJRz`` (palm
rotation as static-axis x-y-z Euler angles, "sxyz": R = Rz(z) Ry(y) Rx(x)) and the 22 joint names
(``robot0:FFJ3`` ...) in radians. Poses are in the frame of the object mesh normalized and scaled by ``scale``,
the same frame as a dgn-warp stage.
"""

from __future__ import annotations

import numpy as np

from dgn_warp.errors import InputError
from dgn_warp.grasps import ENERGY_TERMS, GraspSet
from dgn_warp.hands.kinematics import matrix_to_wxyz, wxyz_to_matrix
from dgn_warp.io_utils import atomic_path

_T = ("WRJTx", "WRJTy", "WRJTz")
_R = ("WRJRx", "WRJRy", "WRJRz")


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


def to_reference(grasps: GraspSet, scale: float) -> list[dict]:
    """The reference's list of ``{"scale", "qpos"}`` dicts for every grasp."""
    R = wxyz_to_matrix(grasps.root_orientation).reshape(-1, 3, 3)
    eul = matrix_to_euler_sxyz(R)
    out = []
    for i in range(len(grasps)):
        qpos = {k: float(v) for k, v in zip(_T, grasps.root_position[i])}
        qpos.update({k: float(v) for k, v in zip(_R, eul[i])})
        qpos.update({n: float(v) for n, v in zip(grasps.joint_names, grasps.joint_positions[i])})
        out.append({"scale": float(scale), "qpos": qpos})
    return out


def from_reference(entries, hand, *, what: str = "grasps") -> tuple[GraspSet, np.ndarray]:
    """A GraspSet (energies NaN, flags False) and the per-grasp scales (N,) from the reference's dicts."""
    entries = list(entries)
    n = len(entries)
    names = list(hand.joint_names)
    pos = np.zeros((n, 3))
    eul = np.zeros((n, 3))
    joints = np.zeros((n, len(names)))
    scales = np.zeros(n)
    for i, e in enumerate(entries):
        try:
            qpos = e["qpos"]
            scales[i] = float(e.get("scale", np.nan))
            pos[i] = [qpos[k] for k in _T]
            eul[i] = [qpos[k] for k in _R]
            joints[i] = [qpos[k] for k in names]
        except (KeyError, TypeError, ValueError) as err:
            raise InputError(what, f"entry {i} is not a DexGraspNet grasp (missing or bad {err})") from None
    if not (np.isfinite(pos).all() and np.isfinite(eul).all() and np.isfinite(joints).all()):
        raise InputError(what, "grasps hold NaN or infinite values")
    nan = np.full(n, np.nan, np.float32)
    g = GraspSet(hand=hand.name, joint_names=tuple(names), root_position=pos.astype(np.float32),
                 root_orientation=matrix_to_wxyz(euler_sxyz_to_matrix(eul)).astype(np.float32),
                 joint_positions=joints.astype(np.float32), energy=nan.copy(),
                 terms={k: nan.copy() for k in ENERGY_TERMS}, passed_filter=np.zeros(n, bool))
    return g, scales


def save_reference(path: str, grasps: GraspSet, scale: float) -> str:
    """Write the reference's ``.npy`` (an object array of dicts), atomically."""
    if not str(path).endswith(".npy"):
        raise InputError(path, "DexGraspNet files end in .npy")
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            np.save(f, np.array(to_reference(grasps, scale), dtype=object), allow_pickle=True)
    return path


def load_reference(path: str, hand) -> tuple[GraspSet, np.ndarray]:
    """Read a reference ``.npy``; returns the grasps and their scales (N,)."""
    import os

    if not os.path.isfile(path):
        raise InputError(path, "file not found")
    try:
        data = np.load(path, allow_pickle=True)
    except Exception as e:  # numpy raises several types for non-npy input
        raise InputError(path, f"not a .npy file ({type(e).__name__})") from None
    return from_reference(data.tolist() if data.ndim else [data.item()], hand, what=path)
