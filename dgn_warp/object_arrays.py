"""An :class:`~dgn_warp.objects.ObjectAsset` uploaded to a Warp device: its ``wp.Mesh`` and surface samples.

Synthesis (the energy), the penetration gate and validation's pre-squeeze and touch queries all read the object
through this one type, so the mesh is built and its sign test chosen in one place.
"""

from __future__ import annotations

import numpy as np
import warp as wp


class ObjectArrays:
    """The object on a device: a ``wp.Mesh`` (vertices [m], object frame) and its surface samples (P, 3) [m].

    ``winding`` selects the sign test of the signed distance: None picks the fast face-normal test for watertight
    meshes and the winding number (robust to holes) otherwise.
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, surface_points: np.ndarray, device=None,
                 winding: bool | None = None):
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
        self.radius = float(np.linalg.norm(vertices, axis=1).max())  # [m]
        self.lower = wp.vec3(*np.asarray(vertices).min(axis=0).tolist())  # [m] bounding box
        self.upper = wp.vec3(*np.asarray(vertices).max(axis=0).tolist())

    @classmethod
    def upload(cls, obj, surface_points: np.ndarray, device=None) -> "ObjectArrays":
        """The device copy of ``obj`` (an ObjectAsset) with these surface samples (P, 3) [m]."""
        return cls(obj.vertices, obj.faces, surface_points, device)
