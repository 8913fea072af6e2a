"""An :class:`~dgn_warp.objects.ObjectAsset` uploaded to a Warp device: its ``wp.Mesh`` and surface samples.

Synthesis (the energy), the penetration gate and validation's pre-squeeze and touch queries all read the object
through this one type, so the mesh is built and its sign test chosen in one place.
"""

from __future__ import annotations

import functools

import numpy as np
import warp as wp

from dgn_warp.kernels.object_sdf import object_sdf_grid


class ObjectArrays:
    """The object on a device: a ``wp.Mesh`` (vertices [m], object frame) and its surface samples (P, 3) [m].

    ``winding`` selects the sign test of the signed distance: None picks the fast face-normal test for watertight
    meshes and the winding number (robust to holes) otherwise.

    ``sign_grid`` (X, Y, Z) [m] holds the signed distance (by the same sign test as the penetration queries) at the
    centres of cubic cells of edge ``grid_cell`` [m] from ``grid_origin`` [m]: ``grid_cells`` cells along the
    longest side of the bounding box, and the grid covers that box grown by ``grid_pad`` [m] on every side. The
    penetration kernels use it only to skip the mesh queries of hand spheres it proves clear
    (``kernels.object_sdf.certainly_outside_by``), so it changes no result, only the cost: those queries grow with
    the face count (measured: ``benchmarks/step_vs_faces.py``). The pad, larger than a hand sphere's radius, is
    what proves clear the spheres that hover just beyond the box's faces; without it the nearest boundary cell
    bounds them too loosely.

    ``point_bvh`` is a ``wp.Bvh`` over the surface samples, which E_pen's fused kernel queries for the few samples
    near each hand primitive.
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, surface_points: np.ndarray, device=None,
                 winding: bool | None = None, grid_cells: int = 32, grid_pad: float = 0.02):
        device = wp.get_device(device)
        if winding is None:
            from dgn_warp.mesh_topology import is_watertight

            winding = not is_watertight(vertices, faces)
        self.winding = bool(winding)
        self.device = device
        self.points = wp.array(np.asarray(vertices, np.float32), dtype=wp.vec3, device=device)
        self.indices = wp.array(np.asarray(faces, np.int32).reshape(-1), dtype=int, device=device)
        self.mesh = wp.Mesh(points=self.points, indices=self.indices, support_winding_number=True)
        self.surface_points = wp.array(np.asarray(surface_points, np.float32), dtype=wp.vec3, device=device)
        # the points as empty boxes: E_pen's threads find the few points near their primitive in it (the BVH
        # reads its bounds arrays, so both are kept alive with it)
        self._point_uppers = wp.clone(self.surface_points)
        self.point_bvh = wp.Bvh(self.surface_points, self._point_uppers)
        self._vertices, self._faces = np.asarray(vertices, np.float64), np.asarray(faces)  # no copies of an asset's
        self.radius = float(np.linalg.norm(self._vertices, axis=1).max())  # [m]
        lo, hi = self._vertices.min(axis=0), self._vertices.max(axis=0)
        self.grid_cell = float(max(np.max(hi - lo), 1e-6) / grid_cells)  # [m]
        lo, hi = lo - grid_pad, hi + grid_pad
        dims = tuple(int(d) for d in np.maximum(np.ceil((hi - lo) / self.grid_cell), 1))
        # centre the grid on the grown box: it covers it with at most one cell to spare per axis
        self.grid_origin = wp.vec3(*(0.5 * (lo + hi) - 0.5 * self.grid_cell * np.asarray(dims)).tolist())  # [m]
        self.sign_grid = wp.zeros(dims, dtype=float, device=device)
        wp.launch(object_sdf_grid, dim=dims, device=device,
                  inputs=[self.mesh.id, self.grid_origin, self.grid_cell, 10.0 * self.radius + 1.0, self.winding],
                  outputs=[self.sign_grid])

    @functools.cached_property
    def _signed_tetrahedra(self) -> np.ndarray:
        """(F,) [m^3] six times the signed volume of each face's tetrahedron from the origin."""
        tri = self._vertices[self._faces]
        return np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2]))

    @functools.cached_property
    def _face_areas(self) -> np.ndarray:
        """(F,) [m^2] each face's area."""
        tri = self._vertices[self._faces]
        return 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)

    @functools.cached_property
    def volume(self) -> float | None:
        """[m^3] the volume the mesh encloses (signed tetrahedra from the origin), or None where it encloses none;
        computed on first use (``ForceClosure.push_force`` weighs the object with it)."""
        volume = float(self._signed_tetrahedra.sum() / 6.0)
        return abs(volume) if abs(volume) > 1e-9 * self.radius ** 3 else None

    @functools.cached_property
    def center_of_mass(self) -> np.ndarray:
        """(3,) [m] object frame: the solid's centroid at uniform density (signed tetrahedra from the origin), or
        the surface's area centroid where the mesh encloses no volume; computed on first use
        (``ForceClosure.friction`` applies its loads here, as the validator applies gravity)."""
        tri = self._vertices[self._faces]
        det = self._signed_tetrahedra
        if self.volume is not None:
            return (det[:, None] * tri.sum(axis=1)).sum(axis=0) / (4.0 * det.sum())
        area = self._face_areas
        return (area[:, None] * tri.mean(axis=1)).sum(axis=0) / max(area.sum(), 1e-30)

    @functools.cached_property
    def thickness(self) -> float:
        """[m] the object's smallest extent along the principal axes of its surface (the area-weighted covariance
        of the face centroids): a plate's thickness, a bowl's height, a rod's diameter; computed on first use
        (``ForceClosure.min_thickness`` reads it)."""
        area, centroid = self._face_areas, self._vertices[self._faces].mean(axis=1)
        d = centroid - (area[:, None] * centroid).sum(axis=0) / max(area.sum(), 1e-30)
        axes = np.linalg.eigh(np.einsum("f,fi,fj->ij", area, d, d))[1]
        along = self._vertices @ axes  # (V, 3) [m] each vertex along each principal axis
        return float((along.max(axis=0) - along.min(axis=0)).min())

    @functools.cached_property
    def area(self) -> float:
        """[m^2] the mesh's surface area; computed on first use (only ``Penetration.point_area`` needs it), since
        its (F, 3, 3) triangle array is the size of the mesh."""
        return float(self._face_areas.sum())

    @classmethod
    def upload(cls, obj, surface_points: np.ndarray, device=None) -> "ObjectArrays":
        """The device copy of ``obj`` (an ObjectAsset) with these surface samples (P, 3) [m]."""
        return cls(obj.vertices, obj.faces, surface_points, device)
