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
    """(..., 3, 3) -> (..., 4) xyzw, w >= 0. Vectorized Shepperd: each matrix uses its best-conditioned branch."""
    m = np.asarray(m, dtype=np.float64)
    r = m.reshape(-1, 3, 3)
    d0, d1, d2 = r[:, 0, 0], r[:, 1, 1], r[:, 2, 2]
    t = d0 + d1 + d2
    with np.errstate(invalid="ignore", divide="ignore"):
        cand = []
        s = np.sqrt(np.maximum(t + 1.0, 0.0)) * 2  # branch w: trace > 0
        cand.append([(r[:, 2, 1] - r[:, 1, 2]) / s, (r[:, 0, 2] - r[:, 2, 0]) / s, (r[:, 1, 0] - r[:, 0, 1]) / s,
                     0.25 * s])
        s = np.sqrt(np.maximum(1.0 + d0 - d1 - d2, 0.0)) * 2  # branch x
        cand.append([0.25 * s, (r[:, 0, 1] + r[:, 1, 0]) / s, (r[:, 0, 2] + r[:, 2, 0]) / s,
                     (r[:, 2, 1] - r[:, 1, 2]) / s])
        s = np.sqrt(np.maximum(1.0 + d1 - d0 - d2, 0.0)) * 2  # branch y
        cand.append([(r[:, 0, 1] + r[:, 1, 0]) / s, 0.25 * s, (r[:, 1, 2] + r[:, 2, 1]) / s,
                     (r[:, 0, 2] - r[:, 2, 0]) / s])
        s = np.sqrt(np.maximum(1.0 + d2 - d0 - d1, 0.0)) * 2  # branch z
        cand.append([(r[:, 0, 2] + r[:, 2, 0]) / s, (r[:, 1, 2] + r[:, 2, 1]) / s, 0.25 * s,
                     (r[:, 1, 0] - r[:, 0, 1]) / s])
    cand = np.stack([np.stack(c, -1) for c in cand])  # (4, N, 4)
    branch = np.where(t > 0, 0, np.where((d0 > d1) & (d0 > d2), 1, np.where(d1 > d2, 2, 3)))
    q = cand[branch, np.arange(len(r))]
    q = q * np.where(q[:, 3:] >= 0, 1.0, -1.0) / np.linalg.norm(q, axis=1, keepdims=True)
    return q.reshape(m.shape[:-2] + (4,))


def wxyz_to_matrix(q_wxyz: np.ndarray) -> np.ndarray:
    """(..., 4) real-first quaternions (the GraspSet / USD order), normalized here, -> (..., 3, 3)."""
    q = np.asarray(q_wxyz, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return quat_to_matrix(q[..., [1, 2, 3, 0]])


def matrix_to_wxyz(m: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> (..., 4) real-first quaternions, w >= 0."""
    return matrix_to_quat(m)[..., [3, 0, 1, 2]]


def axis_angle_matrix(axis: np.ndarray, angle) -> np.ndarray:
    """Rotation by ``angle`` [rad] (scalar -> (3, 3), or (...) -> (..., 3, 3)) about the unit ``axis`` (3,)."""
    axis = np.asarray(axis, dtype=np.float64)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    a = np.asarray(angle, dtype=np.float64)[..., None, None]
    return np.eye(3) + np.sin(a) * k + (1 - np.cos(a)) * (k @ k)


def link_transforms(hand, joints: np.ndarray, root_rot: np.ndarray | None = None,
                    root_pos: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """World rotation and position [m] of every link.

    ``joints`` (J,) [rad] gives (L, 3, 3) and (L, 3); a batch (N, J) gives (N, L, 3, 3) and (N, L, 3), with
    ``root_rot`` (3, 3) or (N, 3, 3) and ``root_pos`` (3,) or (N, 3). The batch is vectorized: one pass over the
    links whatever N is.
    """
    q = np.asarray(joints, dtype=np.float64)
    single = q.ndim == 1
    q = q.reshape(-1, q.shape[-1])
    N, L = len(q), hand.num_links
    R0 = np.broadcast_to(np.eye(3) if root_rot is None else np.asarray(root_rot, np.float64), (N, 3, 3))
    p0 = np.broadcast_to(np.zeros(3) if root_pos is None else np.asarray(root_pos, np.float64), (N, 3))
    R = np.zeros((N, L, 3, 3))
    p = np.zeros((N, L, 3))
    for i in range(L):
        par = hand.link_parent[i]
        Rp, pp = (R0, p0) if par < 0 else (R[:, par], p[:, par])
        Ri = Rp @ quat_to_matrix(hand.link_offset_quat[i])
        pi = pp + Rp @ np.asarray(hand.link_offset_pos[i], np.float64)
        j = hand.link_joint[i]
        if j >= 0:
            Rj = axis_angle_matrix(hand.joint_axis[j], q[:, j])  # (N, 3, 3)
            a = np.asarray(hand.joint_pos[j], np.float64)
            pi = pi + np.einsum("gij,gj->gi", Ri, a - Rj @ a)
            Ri = Ri @ Rj
        R[:, i], p[:, i] = Ri, pi
    return (R[0], p[0]) if single else (R, p)


def points_in_world(hand, joints, link_idx, local_points, root_rot=None, root_pos=None):
    """Transform link-frame points (K, 3) on links (K,) to the world for one joint vector."""
    R, p = link_transforms(hand, joints, root_rot, root_pos)
    return np.einsum("kij,kj->ki", R[link_idx], local_points) + p[link_idx]
