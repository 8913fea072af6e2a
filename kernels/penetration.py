"""Penetration depth queries for filtering and validation (not differentiated, so the module compiles no
adjoints)."""

import warp as wp

from .geometry import sd_geom
from .object_sdf import object_penetration

wp.set_module_options({"enable_backward": False})


@wp.kernel
def hand_penetration_depth(
    # Model:
    geom_type: wp.array[int],  # (G,)
    geom_size: wp.array[wp.vec3],  # (G,) [m]
    object_points: wp.array[wp.vec3],  # (P,) [m] object surface samples
    # Inputs:
    geom_rot_in: wp.array2d[wp.mat33],  # (n_grasp, G) world frames of the collision primitives
    geom_pos_in: wp.array2d[wp.vec3],  # (n_grasp, G) [m]
    # Outputs:
    depth_out: wp.array[float],  # (n_grasp,) [m] max depth of any object point inside the hand; init to 0
):
    """Depth of the deepest object surface point inside the union of the hand's primitives."""
    g, p = wp.tid()
    x = object_points[p]
    for i in range(geom_type.shape[0]):
        local = wp.transpose(geom_rot_in[g, i]) @ (x - geom_pos_in[g, i])
        d = sd_geom(geom_type[i], local, geom_size[i])
        if d < 0.0:
            wp.atomic_max(depth_out, g, -d)


@wp.kernel
def sphere_depth(
    # Model:
    mesh: wp.uint64,
    sphere_radius: wp.array[float],  # (S,) [m]
    lower: wp.vec3,  # [m] object bounding box
    upper: wp.vec3,
    max_dist: float,
    winding: bool,
    # Inputs:
    sphere_pos_in: wp.array2d[wp.vec3],  # (n_grasp, S) [m]
    # Outputs:
    depth_out: wp.array[float],  # (n_grasp,) [m], max over spheres of (radius - object distance); init to 0
):
    g, s = wp.tid()
    pen = object_penetration(mesh, sphere_pos_in[g, s], sphere_radius[s], lower, upper, max_dist, winding)
    if pen > 0.0:
        wp.atomic_max(depth_out, g, pen)
