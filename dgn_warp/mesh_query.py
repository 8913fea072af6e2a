"""Signed distances of many points to an object mesh, in one Warp launch per call.

The host-side contact search of Q1 (:mod:`dgn_warp.contacts`) asks for the signed distance of a few thousand link
surface samples per grasp; trimesh's ``ProximityQuery`` answered at 30-200 ms per grasp (ray tests for the sign),
most of Q1's cost, which would dominate a CUDA run. This type answers with the BVH query the energy uses
(``kernels.object_sdf.object_sdf_points``), on any Warp device, in trimesh's sign convention (positive inside) so
the search reads the same. The few closest-point queries that fix each contact's point and normal stay with
trimesh, so Q1's contacts and normals are the ones they were.
"""

from __future__ import annotations

import numpy as np


class MeshQuery:
    """Signed distances to the mesh (vertices (V, 3) [m], faces (F, 3)) on ``device`` (default ``cpu``). Inside is
    decided by the winding number on every mesh: the faster face-normal test errs near creases (measured on the
    built-in mug: 1 of 3000 points within 5 mm of the surface got the wrong sign), and a sign decides whether a
    link touches."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, device=None):
        import warp as wp

        self._wp = wp
        self.device = wp.get_device(device if device is not None else "cpu")
        verts = np.asarray(vertices, np.float64)
        self._points = wp.array(verts.astype(np.float32), dtype=wp.vec3, device=self.device)
        self._indices = wp.array(np.asarray(faces, np.int32).reshape(-1), dtype=int, device=self.device)
        self.mesh = wp.Mesh(points=self._points, indices=self._indices, support_winding_number=True)
        # [m] farther than any point of interest: the search never misses the surface
        self.max_dist = float(10.0 * np.ptp(verts, axis=0).max() + 1.0)

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """(P,) [m] signed distance of points (P, 3) [m], positive inside (trimesh's sign)."""
        from dgn_warp.kernels.object_sdf import object_sdf_points

        wp = self._wp
        pts = np.asarray(points, np.float64).reshape(-1, 3)
        if not len(pts):
            return np.zeros(0)
        dist = wp.empty(len(pts), dtype=float, device=self.device)
        normal = wp.empty(len(pts), dtype=wp.vec3, device=self.device)
        x = wp.array(pts.astype(np.float32), dtype=wp.vec3, device=self.device)
        wp.launch(object_sdf_points, dim=len(pts), device=self.device,
                  inputs=[self.mesh.id, self.max_dist, True, x], outputs=[dist, normal])
        return -dist.numpy().astype(np.float64)
