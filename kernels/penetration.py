"""The penetration kernels Warp does not differentiate, so the module compiles no adjoints: the depth queries of
the filter and validation (object points in the hand; hand spheres and hand surface samples in the object), and
the fused value-and-gradient form of E_pen (its kernels and their hand-written adjoints, which
dgn_warp.energy_terms.Penetration records on the tape)."""

import warp as wp

from dgn_warp.hands import GeomType

from .geometry import geom_world_half_extent, sd_geom
from .object_sdf import object_penetration, object_penetration_grad, point_depth_grad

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
    grid: wp.array3d[float],  # (X, Y, Z) [m] the object's sign grid (ObjectArrays.sign_grid)
    grid_origin: wp.vec3,  # [m] corner of the grid
    grid_cell: float,  # [m] cell edge
    max_dist: float,
    winding: bool,
    # Inputs:
    sphere_pos_in: wp.array2d[wp.vec3],  # (n_grasp, S) [m]
    # Outputs:
    depth_out: wp.array[float],  # (n_grasp,) [m], max over spheres of (radius - object distance); init to 0
):
    g, s = wp.tid()
    pen = object_penetration(mesh, sphere_pos_in[g, s], sphere_radius[s], grid, grid_origin, grid_cell,
                             max_dist, winding)
    if pen > 0.0:
        wp.atomic_max(depth_out, g, pen)


@wp.kernel
def surface_sample_depth(
    # Model:
    mesh: wp.uint64,
    sample_link: wp.array[int],  # (P,) link of each hand surface sample
    sample_point: wp.array[wp.vec3],  # (P,) [m] link frame
    grid: wp.array3d[float],  # (X, Y, Z) [m] the object's sign grid (ObjectArrays.sign_grid)
    grid_origin: wp.vec3,  # [m] corner of the grid
    grid_cell: float,  # [m] cell edge
    reach: float,  # [m] deepest a sample is looked for (deeper burials are the spheres' to find)
    winding: bool,
    # Inputs:
    link_rot_in: wp.array2d[wp.mat33],  # (n_grasp, L)
    link_pos_in: wp.array2d[wp.vec3],  # (n_grasp, L) [m]
    # Outputs:
    depth_out: wp.array[float],  # (n_grasp,) [m] max depth of any hand surface sample inside the object; init to 0
):
    """Depth of the deepest point of the hand's collision surface inside the object. It sees what the object's
    surface samples miss where they lie farther apart than the feature pressing into the hand (a mug's rim into a
    flat finger link). Samples the sign grid places outside are skipped, so most cost no mesh query."""
    g, p = wp.tid()
    li = sample_link[p]
    depth, grad = point_depth_grad(mesh, link_rot_in[g, li] @ sample_point[p] + link_pos_in[g, li], grid,
                                   grid_origin, grid_cell, reach, winding)
    if depth > 0.0:
        wp.atomic_max(depth_out, g, depth)


@wp.func
def sd_geom_grad(kind: int, p: wp.vec3, size: wp.vec3) -> wp.vec3:
    """Gradient of ``sd_geom`` with respect to the point, in the geom frame (valid where the point is inside)."""
    if kind == GeomType.CAPSULE:
        z = wp.clamp(p[2], -size[1], size[1])
        r = p - wp.vec3(0.0, 0.0, z)
        length = wp.length(r)
        if length > 1.0e-9:
            return r / length
        return wp.vec3(1.0, 0.0, 0.0)
    if kind == GeomType.BOX:
        # inside a box the distance is to the nearest face: the gradient is that face's normal
        q = wp.vec3(wp.abs(p[0]) - size[0], wp.abs(p[1]) - size[1], wp.abs(p[2]) - size[2])
        if q[0] >= q[1] and q[0] >= q[2]:
            return wp.vec3(wp.sign(p[0]), 0.0, 0.0)
        if q[1] >= q[2]:
            return wp.vec3(0.0, wp.sign(p[1]), 0.0)
        return wp.vec3(0.0, 0.0, wp.sign(p[2]))
    length = wp.length(p)
    if length > 1.0e-9:
        return p / length
    return wp.vec3(1.0, 0.0, 0.0)


@wp.kernel
def reverse_penetration_fused(
    # Model:
    geom_type: wp.array[int],  # (G,)
    geom_size: wp.array[wp.vec3],  # (G,) [m]
    geom_bound: wp.array[float],  # (G,) [m]
    object_points: wp.array[wp.vec3],  # (P,) [m]
    point_bvh: wp.uint64,  # ObjectArrays.point_bvh: a BVH over object_points
    point_weight: float,  # [1] what each point's depth counts (Penetration.point_area)
    # Inputs:
    geom_rot_in: wp.array2d[wp.mat33],  # (n_grasp, G) world frames of the hand's collision primitives
    geom_pos_in: wp.array2d[wp.vec3],  # (n_grasp, G) [m]
    # Outputs:
    e_pen_out: wp.array[float],  # (n_grasp,) [m], accumulated
    d_rot_out: wp.array2d[wp.mat33],  # (n_grasp, G) dE_pen/d geom_rot
    d_pos_out: wp.array2d[wp.vec3],  # (n_grasp, G) [1] dE_pen/d geom_pos
):
    """``reverse_penetration`` and its gradient in one pass: one thread per (grasp, primitive) visits the object
    points in the world box around the primitive, found in the points' BVH, with the primitive's frame in
    registers, so the backward pass needs no replay and the energy needs one atomic per primitive instead of one
    per penetrating point. About 1 % of the points lie near a primitive once the hands reach the object (20 of
    2000 on the mug), so the BVH spares the thread ~99 % of a loop over all of them."""
    g, i = wp.tid()
    R = geom_rot_in[g, i]
    c = geom_pos_in[g, i]
    kind = geom_type[i]
    size = geom_size[i]
    bound_sq = geom_bound[i] * geom_bound[i]
    half = geom_world_half_extent(kind, size, R)
    e = float(0.0)
    dc = wp.vec3(0.0)
    dR = wp.mat33(0.0)
    query = wp.bvh_query_aabb(point_bvh, c - half, c + half)
    p = int(0)
    while wp.bvh_query_next(query, p):
        rel = object_points[p] - c
        if wp.length_sq(rel) < bound_sq:
            local = wp.transpose(R) @ rel
            d = sd_geom(kind, local, size)
            if d < 0.0:
                grad = sd_geom_grad(kind, local, size)
                e = e - d
                # E = -sd(R^T (x - c)):  dE/dc = R grad,  dE/dR = -(x - c) grad^T
                dc = dc + R @ grad
                dR = dR - wp.outer(rel, grad)
    if e > 0.0:
        wp.atomic_add(e_pen_out, g, e * point_weight)
    d_rot_out[g, i] = point_weight * dR
    d_pos_out[g, i] = point_weight * dc


@wp.kernel
def frame_adjoint(
    # Inputs:
    adj_e_pen_in: wp.array[float],  # (n_grasp,) incoming gradient
    d_rot_in: wp.array2d[wp.mat33],  # (n_grasp, F) dE_pen / d frame rotation, F = primitives or links
    d_pos_in: wp.array2d[wp.vec3],  # (n_grasp, F) dE_pen / d frame position
    # Outputs:
    adj_rot_out: wp.array2d[wp.mat33],  # (n_grasp, F) accumulated
    adj_pos_out: wp.array2d[wp.vec3],  # (n_grasp, F) accumulated
):
    """The backward step of a fused penetration kernel whose gradient is per frame: the primitives' frames
    (``reverse_penetration_fused``) or the links' (``surface_penetration_fused``)."""
    g, i = wp.tid()
    a = adj_e_pen_in[g]
    adj_rot_out[g, i] = adj_rot_out[g, i] + a * d_rot_in[g, i]
    adj_pos_out[g, i] = adj_pos_out[g, i] + a * d_pos_in[g, i]


@wp.kernel
def sphere_penetration_fused(
    # Model:
    mesh: wp.uint64,
    sphere_radius: wp.array[float],  # (S,) [m]
    grid: wp.array3d[float],  # (X, Y, Z) [m] the object's sign grid (ObjectArrays.sign_grid)
    grid_origin: wp.vec3,  # [m] corner of the grid
    grid_cell: float,  # [m] cell edge
    max_dist: float,
    winding: bool,
    skin: float,  # [m] how far beyond its radius each sphere's query looks; 0 keeps no clearances
    # Inputs:
    sphere_pos_in: wp.array2d[wp.vec3],  # (n_grasp, S) [m]
    # Outputs:
    e_pen_out: wp.array[float],  # (n_grasp,) [m], accumulated
    d_pos_out: wp.array2d[wp.vec3],  # (n_grasp, S) dE/d sphere_pos
    clear_pos_out: wp.array2d[wp.vec3],  # (n_grasp, S) [m] where each sphere's clearance was proved
    clear_dist_out: wp.array2d[float],  # (n_grasp, S) [m] that clearance (a signed-distance lower bound), < 0: none
):
    """``sphere_penetration`` and its gradient in one pass, so the backward pass repeats no mesh query.

    A sphere remembers the clearance its last query proved (the signed distance at that centre is at least
    ``clear_dist``) and makes no query while that still proves it clear where it is now: the signed distance is
    1-Lipschitz, so it exceeds ``clear_dist - |x - clear_pos|``. The results are unchanged; what the queries of the
    spheres hovering near a dense surface cost is paid once every few steps (benchmarks/RESULTS.md). A clearance
    is a fact about the object alone, so it stays true across steps, batches and resets."""
    g, s = wp.tid()
    x = sphere_pos_in[g, s]
    radius = sphere_radius[s]
    if skin > 0.0:
        if clear_dist_out[g, s] - wp.length(x - clear_pos_out[g, s]) > radius + 1.0e-6:  # 1 um for rounding
            d_pos_out[g, s] = wp.vec3(0.0)
            return
    pen, grad, clear = object_penetration_grad(mesh, x, radius, grid, grid_origin, grid_cell, max_dist, winding,
                                               skin)
    if skin > 0.0 and clear > 0.0:  # with no skin the clearances are never read
        clear_pos_out[g, s] = x
        clear_dist_out[g, s] = clear
    if pen > 0.0:
        wp.atomic_add(e_pen_out, g, pen)
    d_pos_out[g, s] = grad


@wp.kernel
def sphere_penetration_adjoint(
    # Inputs:
    adj_e_pen_in: wp.array[float],  # (n_grasp,)
    d_pos_in: wp.array2d[wp.vec3],  # (n_grasp, S)
    # Outputs:
    adj_sphere_pos_out: wp.array2d[wp.vec3],  # (n_grasp, S) accumulated
):
    g, s = wp.tid()
    adj_sphere_pos_out[g, s] = adj_sphere_pos_out[g, s] + adj_e_pen_in[g] * d_pos_in[g, s]


@wp.kernel
def surface_penetration_fused(
    # Model:
    mesh: wp.uint64,
    sample_link: wp.array[int],  # (P,) link of each hand surface sample
    sample_point: wp.array[wp.vec3],  # (P,) [m] link frame
    grid: wp.array3d[float],  # (X, Y, Z) [m] the object's sign grid (ObjectArrays.sign_grid)
    grid_origin: wp.vec3,  # [m] corner of the grid
    grid_cell: float,  # [m] cell edge
    reach: float,  # [m] deepest a sample is looked for
    winding: bool,
    sample_weight: float,  # [1] what one sample's depth counts
    # Inputs:
    link_rot_in: wp.array2d[wp.mat33],  # (n_grasp, L)
    link_pos_in: wp.array2d[wp.vec3],  # (n_grasp, L) [m]
    # Outputs:
    e_pen_out: wp.array[float],  # (n_grasp,) [m], accumulated
    d_rot_out: wp.array2d[wp.mat33],  # (n_grasp, L) dE/d link rotation, accumulated (zeroed before)
    d_pos_out: wp.array2d[wp.vec3],  # (n_grasp, L) dE/d link position [1], accumulated (zeroed before)
):
    """The summed depth of the hand's surface samples inside the object and its gradient with respect to each
    link's frame, in one pass (the closest point held fixed, as everywhere: d depth / dx is the unit vector from the
    surface point into the object)."""
    g, p = wp.tid()
    li = sample_link[p]
    local = sample_point[p]
    depth, grad = point_depth_grad(mesh, link_rot_in[g, li] @ local + link_pos_in[g, li], grid, grid_origin,
                                   grid_cell, reach, winding)
    if depth > 0.0:
        wp.atomic_add(e_pen_out, g, sample_weight * depth)
        wp.atomic_add(d_rot_out, g, li, wp.outer(sample_weight * grad, local))
        wp.atomic_add(d_pos_out, g, li, sample_weight * grad)
