"""Forward kinematics in numpy, for tools and small host-side jobs (the batched, differentiable version is the Warp
kernel in ``dgn_warp.kernels.fk``)."""

from __future__ import annotations

import numpy as np


def quat_to_matrix(q_xyzw: np.ndarray) -> np.ndarray:
    """(..., 4) xyzw -> (..., 3, 3)."""
    x, y, z, w = np.moveaxis(np.asarray(q_xyzw, dtype=np.float64), -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def matrix_to_quat(m: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> (..., 4) xyzw, w >= 0."""
    m = np.asarray(m, dtype=np.float64)
    flat = m.reshape(-1, 3, 3)
    out = np.empty((flat.shape[0], 4))
    for i, r in enumerate(flat):
        t = np.trace(r)
        if t > 0:
            s = np.sqrt(t + 1.0) * 2
            q = [(r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, 0.25 * s]
        elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
            s = np.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2]) * 2
            q = [0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s, (r[2, 1] - r[1, 2]) / s]
        elif r[1, 1] > r[2, 2]:
            s = np.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2]) * 2
            q = [(r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s, (r[0, 2] - r[2, 0]) / s]
        else:
            s = np.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1]) * 2
            q = [(r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s, (r[1, 0] - r[0, 1]) / s]
        q = np.array(q)
        out[i] = q * (1 if q[3] >= 0 else -1) / np.linalg.norm(q)
    return out.reshape(m.shape[:-2] + (4,))


def wxyz_to_matrix(q_wxyz: np.ndarray) -> np.ndarray:
    """(..., 4) real-first quaternions (the GraspSet / USD order), normalized here, -> (..., 3, 3)."""
    q = np.asarray(q_wxyz, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return quat_to_matrix(q[..., [1, 2, 3, 0]])


def matrix_to_wxyz(m: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> (..., 4) real-first quaternions, w >= 0."""
    return matrix_to_quat(m)[..., [3, 0, 1, 2]]


def axis_angle_matrix(axis: np.ndarray, angle: float) -> np.ndarray:
    axis = np.asarray(axis, dtype=np.float64)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)


def link_transforms(hand, joints: np.ndarray, root_rot: np.ndarray | None = None,
                    root_pos: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """World rotation (L, 3, 3) and position (L, 3) [m] of every link for one joint vector (J,) [rad]."""
    L = hand.num_links
    R = np.zeros((L, 3, 3))
    p = np.zeros((L, 3))
    R0 = np.eye(3) if root_rot is None else np.asarray(root_rot, dtype=np.float64)
    p0 = np.zeros(3) if root_pos is None else np.asarray(root_pos, dtype=np.float64)
    for i in range(L):
        par = hand.link_parent[i]
        Rp, pp = (R0, p0) if par < 0 else (R[par], p[par])
        Ro = quat_to_matrix(hand.link_offset_quat[i])
        Ri = Rp @ Ro
        pi = pp + Rp @ hand.link_offset_pos[i]
        j = hand.link_joint[i]
        if j >= 0:
            Rj = axis_angle_matrix(hand.joint_axis[j], joints[j])
            a = hand.joint_pos[j]
            pi = pi + Ri @ (a - Rj @ a)
            Ri = Ri @ Rj
        R[i], p[i] = Ri, pi
    return R, p


def points_in_world(hand, joints, link_idx, local_points, root_rot=None, root_pos=None):
    """Transform link-frame points (K, 3) on links (K,) to the world for one joint vector."""
    R, p = link_transforms(hand, joints, root_rot, root_pos)
    return np.einsum("kij,kj->ki", R[link_idx], local_points) + p[link_idx]
