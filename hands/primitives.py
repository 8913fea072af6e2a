"""Signed distance to the hand's collision primitives (host-side numpy; the kernels have their own in
``dgn_warp.kernels.geometry``)."""

from __future__ import annotations

import numpy as np

from .kinematics import quat_to_matrix
from .model import GeomType

__all__ = ["primitive_sdf", "primitive_distance", "link_distance", "geometric_parents"]


def geometric_parents(link_parent, links_with_geometry) -> np.ndarray:
    """(L,) the nearest ancestor of each link (parents ``link_parent`` (L,), -1 for the root) that is one of
    ``links_with_geometry``, -1 for none. A link and this ancestor meet at their joint, so their primitives may
    touch: ``hand check`` and the fit splitter (``fit_split.py``) do not count it as an overlap."""
    has = set(int(i) for i in links_with_geometry)
    out = np.full(len(link_parent), -1)
    for i in range(len(link_parent)):
        a = int(link_parent[i])
        while a >= 0 and a not in has:
            a = int(link_parent[a])
        out[i] = a
    return out


def primitive_sdf(geom_type: int, size: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Signed distance (M,) [m] (negative inside) of points ``q`` (M, 3) in a primitive's frame to its surface, the
    nearest surface point (M, 3) [m] (a point inside a box goes to its nearest face), and the outward unit normal
    (M, 3) of the nearest face (a box) or of the surface (a capsule or sphere). The one host-side version: Q1's
    contact search and ``hand check`` both use it."""
    q = np.asarray(q, dtype=np.float64).reshape(-1, 3)
    size = np.asarray(size, dtype=np.float64)
    if int(geom_type) == GeomType.BOX:
        excess = np.abs(q) - size
        d = np.linalg.norm(np.maximum(excess, 0.0), axis=1) + np.minimum(excess.max(axis=1), 0.0)
        rows, axis = np.arange(len(q)), np.argmax(excess, axis=1)
        n = np.zeros_like(q)
        n[rows, axis] = np.where(q[rows, axis] >= 0, 1.0, -1.0)
        closest = np.clip(q, -size, size)
        inside = np.flatnonzero(d < 0)
        closest[inside, axis[inside]] = np.copysign(size[axis[inside]], q[inside, axis[inside]])
        return d, closest, n
    h = size[1] if int(geom_type) == GeomType.CAPSULE else 0.0
    axis_point = np.zeros_like(q)
    axis_point[:, 2] = np.clip(q[:, 2], -h, h)
    v = q - axis_point
    nv = np.linalg.norm(v, axis=1)
    n = np.where(nv[:, None] > 1e-12, v / np.maximum(nv, 1e-12)[:, None], np.array([1.0, 0.0, 0.0]))
    return nv - size[0], axis_point + size[0] * n, n


def primitive_distance(geom_type: int, size: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance (M,) [m] (negative inside) and outward unit normal (M, 3), as :func:`primitive_sdf`."""
    d, _, n = primitive_sdf(geom_type, size, q)
    return d, n


def link_distance(geom_type, geom_pos, geom_quat, geom_size, points: np.ndarray) -> np.ndarray:
    """Signed distance (M,) [m] of link-frame points (M, 3) to the union of a link's primitives, given their
    types (G,), positions (G, 3) [m], quaternions (G, 4) xyzw and sizes (G, 3) [m]; +inf for no primitive."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    d = np.full(len(points), np.inf)
    for t, pos, quat, size in zip(geom_type, geom_pos, geom_quat, geom_size):
        q = (points - np.asarray(pos, dtype=np.float64)) @ quat_to_matrix(quat)
        d = np.minimum(d, primitive_distance(t, size, q)[0])
    return d
