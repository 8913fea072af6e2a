"""The object's signed distance (negative inside) and outward normal, on a ``wp.Mesh``.

The sign comes from the generalized winding number, so open or non-watertight meshes still get a sensible inside;
the mesh must be built with ``support_winding_number=True``. The distance is differentiable in the query point:
the closest point is held fixed, so d(distance)/dx is the unit direction away from the surface.
"""

import warp as wp


@wp.func
def object_sdf(mesh: wp.uint64, x: wp.vec3, max_dist: float):
    """Signed distance [m] and outward unit normal at the closest surface point; ``(max_dist, 0)`` if none."""
    q = wp.mesh_query_point_sign_winding_number(mesh, x, max_dist, 2.0, 0.5)
    d = max_dist
    n = wp.vec3(0.0)
    if q.result:
        cp = wp.mesh_eval_position(mesh, q.face, q.u, q.v)
        diff = x - cp
        dist = wp.length(diff)
        d = q.sign * dist
        if dist > 1.0e-7:
            n = q.sign * diff / dist
        else:
            n = wp.mesh_eval_face_normal(mesh, q.face)
    return d, n


@wp.kernel
def object_sdf_points(
    mesh: wp.uint64,
    points: wp.array[wp.vec3],  # (P,) [m] object frame
    max_dist: float,
    distance: wp.array[float],  # out (P,) [m], negative inside
    normal: wp.array[wp.vec3],  # out (P,) outward unit normal
):
    i = wp.tid()
    d, n = object_sdf(mesh, points[i], max_dist)
    distance[i] = d
    normal[i] = n


@wp.func
def object_penetration(mesh: wp.uint64, x: wp.vec3, radius: float, lower: wp.vec3, upper: wp.vec3, far: float):
    """How deep [m] a sphere of ``radius`` at ``x`` reaches into the object (0 when clear).

    A bounded closest-point query rejects spheres clear of the surface cheaply; only spheres near the surface,
    or with their centre inside the object's bounding box and no surface within reach (possibly buried deep),
    pay for the winding-number sign.
    """
    near = wp.mesh_query_point_no_sign(mesh, x, radius)
    pen = float(0.0)
    if near.result:
        d, n = object_sdf(mesh, x, radius)
        pen = wp.max(radius - d, 0.0)
    else:
        inside_box = x[0] > lower[0] and x[1] > lower[1] and x[2] > lower[2]
        inside_box = inside_box and x[0] < upper[0] and x[1] < upper[1] and x[2] < upper[2]
        if inside_box:
            d, n = object_sdf(mesh, x, far)
            if d < 0.0:
                pen = radius - d
    return pen
