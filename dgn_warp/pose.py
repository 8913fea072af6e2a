"""The hand pose vector, the one layout the optimizer, the kernels and the host code share, and its conversions.

A pose is ``(3 translation [m], 6D rotation, J joint angles [rad])``: the root position in the object frame, the
first two columns of the root rotation matrix (Zhou et al. 2019; Gram-Schmidt turns them back into a rotation) and
the joints in ``HandModel.joint_names`` order. Kernels index it through the same constants
(``dgn_warp.kernels.fk`` reads the root frame, ``kernels.energy`` and ``kernels.annealing`` the joints).
"""

from __future__ import annotations

import numpy as np

from dgn_warp.grasps import GraspSet
from dgn_warp.hands.kinematics import matrix_to_wxyz, wxyz_to_matrix

TRANSLATION = slice(0, 3)  # [m] root position
ROTATION_COLUMN_0 = slice(3, 6)  # first column of the root rotation matrix
ROTATION_COLUMN_1 = slice(6, 9)  # second column
JOINTS_START = 9  # joint angles [rad] from here to the end


def pose_dim(num_joints: int) -> int:
    """Length of the pose vector of a hand with ``num_joints`` joints."""
    return JOINTS_START + int(num_joints)


def pose_vectors(position: np.ndarray, rotation: np.ndarray, joints: np.ndarray) -> np.ndarray:
    """(N, 9 + J) float32 pose vectors from root positions (N, 3) [m], rotation matrices (N, 3, 3) and joints
    (N, J) [rad]."""
    return np.concatenate([position, rotation[:, :, 0], rotation[:, :, 1], joints], axis=1).astype(np.float32)


def split_pose(pose: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Root positions (N, 3) [m], rotation matrices (N, 3, 3) and joints (N, J) [rad], float64, from pose vectors
    (N, 9 + J); the 6D rotation is orthonormalized as the kernels do."""
    pose = np.asarray(pose, dtype=np.float64)
    a, b = pose[:, ROTATION_COLUMN_0], pose[:, ROTATION_COLUMN_1]
    c0 = a / np.linalg.norm(a, axis=1, keepdims=True)
    b = b - np.sum(c0 * b, axis=1, keepdims=True) * c0
    c1 = b / np.linalg.norm(b, axis=1, keepdims=True)
    c2 = np.cross(c0, c1)
    return pose[:, TRANSLATION], np.stack([c0, c1, c2], axis=2), pose[:, JOINTS_START:]


def grasp_poses(grasps: GraspSet) -> np.ndarray:
    """(N, 9 + J) float32 pose vectors of a GraspSet (root position, real-first quaternion and joints)."""
    R = wxyz_to_matrix(grasps.root_orientation).reshape(-1, 3, 3)
    return pose_vectors(grasps.root_position, R, grasps.joint_positions)


def grasps_from_poses(hand, pose: np.ndarray, energy: np.ndarray, terms: dict[str, np.ndarray],
                      passed: np.ndarray, contact_distance_max: np.ndarray,
                      penetration: np.ndarray | None = None) -> GraspSet:
    """A GraspSet of ``hand`` (a HandModel) from pose vectors (N, 9 + J) and the per-grasp energy (N,), terms
    (energy term name -> (N,)), filter flags (N,), contact distances (N,) [m] and penetration (N,) [m]."""
    root, R, joints = split_pose(pose)
    return GraspSet(
        hand=hand.name,
        joint_names=hand.joint_names,
        root_position=root.astype(np.float32),
        root_orientation=matrix_to_wxyz(R).astype(np.float32),
        joint_positions=joints.astype(np.float32),
        energy=energy.astype(np.float32),
        terms={k: v.astype(np.float32) for k, v in terms.items()},
        passed_filter=passed.astype(bool),
        contact_distance_max=contact_distance_max.astype(np.float32),
        max_penetration=None if penetration is None else penetration.astype(np.float32),
    )
