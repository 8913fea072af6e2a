"""Evaluate given grasps (e.g. read from a stage) with the synthesis kernels: energy terms and penetration depth."""

from __future__ import annotations

import numpy as np
import warp as wp

from dgn_warp.energy import EnergyWeights, GraspEnergy
from dgn_warp.object_arrays import ObjectArrays
from dgn_warp.grasps import GraspSet
from dgn_warp.hand_arrays import HandArrays
from dgn_warp.hands import HandModel
from dgn_warp.pose import grasp_poses


def penetration_depth(hand: HandModel, grasps: GraspSet, object_vertices: np.ndarray, object_faces: np.ndarray,
                      surface_points: np.ndarray, *, device=None) -> np.ndarray:
    """(N,) [m] deepest penetration per grasp: object surface points inside the hand's collision primitives, and
    hand spheres reaching into the object."""
    n = len(grasps)
    if n == 0:
        return np.zeros(0, dtype=np.float32)
    device = wp.get_device(device)
    energy = GraspEnergy(HandArrays.upload(hand, device), ObjectArrays(object_vertices, object_faces, surface_points,
                                                                         device), n, 1, EnergyWeights())
    pose = wp.array(grasp_poses(grasps), dtype=float, device=device)
    contacts = wp.zeros((n, 1), dtype=int, device=device)
    energy.forward(pose, contacts)
    return energy.penetration_depth()
