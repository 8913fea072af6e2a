"""Deterministic point sampling shared by the pipeline and the hand tools: farthest-point order, the Fibonacci
sphere, the surfaces of the hand's collision primitives, and an object's surface (spread out for E_pen and the
penetration gate).

Two primitive-surface samplers live here, on purpose. :func:`primitive_points` spreads a fixed *count* over a
primitive (the contact search behind Q1, ``dgn_warp.contacts``, gives every link the same budget);
:func:`primitive_grid` places points no farther than a *spacing* apart, edges and seams included, with normals
(validation's touch test, ``dgn_warp.validation_scene``, needs a bound on the gap between samples). Both share the
Fibonacci sphere. Merging them into one would move Q1 and validation outcomes, which refactors must not change.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from dgn_warp.errors import InputError
from dgn_warp.hands import GeomType

if TYPE_CHECKING:
    from dgn_warp.hands import HandModel
    from dgn_warp.objects import ObjectAsset

__all__ = ["farthest_point_order", "fibonacci_sphere", "primitive_area", "primitive_points", "primitive_grid",
           "hand_surface_samples", "sample_surface_points"]


def farthest_point_order(points: np.ndarray, k: int, *, start: int = 0) -> np.ndarray:
    """Indices (min(k, M),) int64 of ``points`` (M, 3) in greedy farthest-point order, starting at ``start``.

    Greedy, so the first j indices do not depend on k. Distances are Euclidean, not squared: the hand-spec
    generator samples grids whose points tie often, and the order among near-ties is stored in every hand spec.
    """
    k = min(int(k), len(points))
    idx = np.empty(k, dtype=np.int64)
    if k == 0:
        return idx
    idx[0] = start
    d = np.linalg.norm(points - points[start], axis=1)  # distance to the chosen set
    for i in range(1, k):
        idx[i] = int(np.argmax(d))
        np.minimum(d, np.linalg.norm(points - points[idx[i]], axis=1), out=d)
    return idx


def fibonacci_sphere(n: int) -> np.ndarray:
    """n near-uniform unit vectors (n, 3); a lattice rather than random, so samples are even and deterministic."""
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    r = np.sqrt(np.maximum(1.0 - z * z, 0.0))
    phi = np.pi * (3.0 - np.sqrt(5.0)) * i
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


# ------------------------------------------------------------------------------------------------ by count


def primitive_area(geom_type: GeomType, size: np.ndarray) -> float:
    """[m^2] surface area of a primitive (see ``GeomType`` for ``size``)."""
    if geom_type == GeomType.BOX:
        return float(8 * (size[0] * size[1] + size[1] * size[2] + size[0] * size[2]))
    half = size[1] if geom_type == GeomType.CAPSULE else 0.0
    return float(4 * np.pi * size[0] ** 2 + 4 * np.pi * size[0] * half)


def primitive_points(geom_type: GeomType, size: np.ndarray, n: int) -> np.ndarray:
    """About n points (M, 3) [m] spread evenly over a primitive's surface, in its frame. Spheres are capsules of
    zero length."""
    if geom_type == GeomType.BOX:
        return _box_points(size, n)
    return _capsule_points(size[0], size[1] if geom_type == GeomType.CAPSULE else 0.0, n)


def _capsule_points(radius: float, half_length: float, n: int) -> np.ndarray:
    """n points (n, 3) [m] on a capsule along local z, split between cylinder and caps by area."""
    a_cyl = 2 * np.pi * radius * 2 * half_length
    a_cap = 4 * np.pi * radius ** 2
    n_cyl = int(round(n * a_cyl / (a_cyl + a_cap)))
    n_cap = max(n - n_cyl, 2)
    s = fibonacci_sphere(n_cap) * radius
    s[:, 2] += np.where(s[:, 2] >= 0, half_length, -half_length)  # split the sphere into the two end caps
    if n_cyl <= 0:
        return s
    # golden-angle spiral on the cylinder wall: even in both height and angle
    i = np.arange(n_cyl) + 0.5
    z = (2 * i / n_cyl - 1) * half_length
    phi = np.pi * (3 - np.sqrt(5)) * i
    c = np.stack([radius * np.cos(phi), radius * np.sin(phi), z], axis=1)
    return np.concatenate([c, s])


def _box_points(half: np.ndarray, n: int) -> np.ndarray:
    """About n points [m] on the surface of a box with half extents ``half`` (3,), grids per face by face area."""
    half = np.asarray(half, dtype=np.float64)
    faces = []  # (axis of the face normal, sign)
    areas = []
    for ax in range(3):
        u, v = [a for a in range(3) if a != ax]
        for sign in (-1.0, 1.0):
            faces.append((ax, sign, u, v))
            areas.append(4 * half[u] * half[v])
    areas = np.asarray(areas)
    out = []
    for (ax, sign, u, v), area in zip(faces, areas):
        m = max(1, int(round(n * area / max(areas.sum(), 1e-30))))
        # a grid with square-ish cells, centred cells so the sample never sits on an edge twice
        ratio = half[u] / max(half[v], 1e-12)
        nu = max(1, int(round(np.sqrt(m * ratio))))
        nv = max(1, int(round(m / nu)))
        gu = (np.arange(nu) + 0.5) / nu * 2 - 1
        gv = (np.arange(nv) + 0.5) / nv * 2 - 1
        uu, vv = np.meshgrid(gu, gv, indexing="ij")
        p = np.zeros((uu.size, 3))
        p[:, ax] = sign * half[ax]
        p[:, u] = uu.ravel() * half[u]
        p[:, v] = vv.ravel() * half[v]
        out.append(p)
    return np.concatenate(out)


# ------------------------------------------------------------------------------------------------ by spacing


def primitive_grid(geom_type: GeomType, size: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Points (M, 3) [m] on a primitive's surface, about ``spacing`` [m] apart, in its frame, and their outward
    unit normals (M, 3)."""
    size = np.asarray(size, dtype=np.float64)
    if geom_type == GeomType.CAPSULE:
        return _capsule_grid(size[0], size[1], spacing)
    if geom_type == GeomType.BOX:
        return _box_grid(size, spacing)
    return _sphere_grid(size[0], spacing)



def hand_surface_samples(hand: HandModel, spacing: float = 0.002, *,
                         outer_only: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points on the hand's collision primitives, roughly ``spacing`` [m] apart, in their link frames.

    Returns ``(link (P,) int32, point (P, 3) [m], normal (P, 3) outward unit)``. Deterministic (a grid per
    surface patch, no randomness). By default points of one geom that lie inside another geom of the same hand are
    kept: validation's touch test only asks "is this link near the object", where that is harmless.
    ``outer_only`` drops the points buried inside another primitive of the same link, which lie under the link's
    surface rather than on it (the penetration gate measures depths from them, ``dgn_warp.hand_arrays``).
    """
    from dgn_warp.hands.kinematics import quat_to_matrix
    from dgn_warp.hands.primitives import primitive_sdf

    rot = [quat_to_matrix(q) for q in hand.geom_quat]
    links, pts, nrms = [], [], []
    for g in range(len(hand.geom_names)):
        p, n = primitive_grid(GeomType(int(hand.geom_type[g])), hand.geom_size[g], spacing)
        p, n = p @ rot[g].T + hand.geom_pos[g], n @ rot[g].T
        if outer_only:
            buried = np.zeros(len(p), dtype=bool)
            for o in np.flatnonzero(hand.geom_link == hand.geom_link[g]):
                if o != g:  # the other geom's frame: q = R^T (x - c)
                    d, _, _ = primitive_sdf(int(hand.geom_type[o]), hand.geom_size[o], (p - hand.geom_pos[o]) @ rot[o])
                    buried |= d < -1e-6
            p, n = p[~buried], n[~buried]
        pts.append(p)
        nrms.append(n)
        links.append(np.full(len(p), hand.geom_link[g], dtype=np.int32))
    if not pts:
        return np.zeros(0, np.int32), np.zeros((0, 3)), np.zeros((0, 3))
    return np.concatenate(links), np.concatenate(pts), np.concatenate(nrms)


def _sphere_grid(radius: float, spacing: float):
    n = max(int(np.ceil(4.0 * np.pi * radius * radius / spacing ** 2)), 8)
    d = fibonacci_sphere(n)
    return d * radius, d


def _capsule_grid(radius: float, half_length: float, spacing: float):
    # two hemispheres (a sphere split at the equator) and a cylinder, axis along z
    p_s, n_s = _sphere_grid(radius, spacing)
    p_s = p_s + np.where(p_s[:, 2:3] >= 0.0, 1.0, -1.0) * np.array([0.0, 0.0, half_length])
    n_around = max(int(np.ceil(2.0 * np.pi * radius / spacing)), 8)
    n_along = max(int(np.ceil(2.0 * half_length / spacing)), 1) + 1
    a = np.linspace(0.0, 2.0 * np.pi, n_around, endpoint=False)
    z = np.linspace(-half_length, half_length, n_along)
    A, Z = np.meshgrid(a, z, indexing="ij")
    n_c = np.stack([np.cos(A), np.sin(A), np.zeros_like(A)], axis=-1).reshape(-1, 3)
    p_c = n_c * radius + np.stack([np.zeros_like(Z), np.zeros_like(Z), Z], axis=-1).reshape(-1, 3)
    return np.concatenate([p_s, p_c]), np.concatenate([n_s, n_c])


def _box_grid(half: np.ndarray, spacing: float):
    pts, nrms = [], []
    for axis in range(3):
        u, v = [k for k in range(3) if k != axis]
        nu = max(int(np.ceil(2.0 * half[u] / spacing)), 1) + 1
        nv = max(int(np.ceil(2.0 * half[v] / spacing)), 1) + 1
        U, V = np.meshgrid(np.linspace(-half[u], half[u], nu), np.linspace(-half[v], half[v], nv), indexing="ij")
        for sign in (-1.0, 1.0):
            p = np.zeros((U.size, 3))
            p[:, u], p[:, v], p[:, axis] = U.ravel(), V.ravel(), sign * half[axis]
            n = np.zeros_like(p)
            n[:, axis] = sign
            pts.append(p)
            nrms.append(n)
    return np.concatenate(pts), np.concatenate(nrms)



def sample_surface_points(obj: ObjectAsset, n: int, *, seed: int = 0, oversample: int = 10) -> np.ndarray:
    """(n, 3) float32 [m] surface points, spread out: farthest-point sampling of an area-uniform sample of n*oversample.

    Deterministic for a given seed. The first kept point is the first of the random sample.
    """
    import trimesh

    if isinstance(n, bool) or int(n) != n or int(n) < 1:
        raise InputError("n", f"the number of surface points must be a positive integer, got {n!r}")
    if isinstance(oversample, bool) or int(oversample) != oversample or int(oversample) < 1:
        raise InputError("oversample", f"must be a positive integer, got {oversample!r}")
    n, oversample = int(n), int(oversample)
    dense, _ = trimesh.sample.sample_surface(obj.trimesh, n * oversample, seed=seed)
    dense = np.asarray(dense, dtype=np.float64)
    return dense[farthest_point_order(dense, n)].astype(np.float32)
