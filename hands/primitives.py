"""Signed distance to the hand's collision primitives (host-side numpy; the kernels have their own in
``dgn_warp.kernels.geometry``)."""

from __future__ import annotations

import numpy as np

from .kinematics import quat_to_matrix
from .model import GeomType

__all__ = ["primitive_distance", "link_distance"]


def primitive_distance(geom_type: int, size: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance (M,) [m] (negative inside) of points ``q`` (M, 3) in a primitive's frame to its surface,
    and the outward unit normal (M, 3) of the nearest face (a box) or of the surface (a capsule or sphere)."""
    q = np.asarray(q, dtype=np.float64).reshape(-1, 3)
    size = np.asarray(size, dtype=np.float64)
    if int(geom_type) == GeomType.BOX:
        excess = np.abs(q) - size
        d = np.linalg.norm(np.maximum(excess, 0.0), axis=1) + np.minimum(excess.max(axis=1), 0.0)
        rows, axis = np.arange(len(q)), np.argmax(excess, axis=1)
        n = np.zeros_like(q)
        n[rows, axis] = np.where(q[rows, axis] >= 0, 1.0, -1.0)
        return d, n
    h = size[1] if int(geom_type) == GeomType.CAPSULE else 0.0
    v = q.copy()
    v[:, 2] -= np.clip(q[:, 2], -h, h)
    nv = np.linalg.norm(v, axis=1)
    n = np.where(nv[:, None] > 1e-12, v / np.maximum(nv, 1e-12)[:, None], np.array([1.0, 0.0, 0.0]))
    return nv - size[0], n


def link_distance(geom_type, geom_pos, geom_quat, geom_size, points: np.ndarray) -> np.ndarray:
    """Signed distance (M,) [m] of link-frame points (M, 3) to the union of a link's primitives, given their
    types (G,), positions (G, 3) [m], quaternions (G, 4) xyzw and sizes (G, 3) [m]; +inf for no primitive."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    d = np.full(len(points), np.inf)
    for t, pos, quat, size in zip(geom_type, geom_pos, geom_quat, geom_size):
        q = (points - np.asarray(pos, dtype=np.float64)) @ quat_to_matrix(quat)
        d = np.minimum(d, primitive_distance(t, size, q)[0])
    return d
