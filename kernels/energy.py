"""The DexGraspNet energy terms, batched over grasps and differentiable with ``wp.Tape``.

Per-grasp sums are accumulated with ``wp.atomic_add`` from one thread per (grasp, item), so no thread carries a
running sum through a dynamic loop (which Warp's adjoint would not replay correctly). Every output array must be
zeroed before a forward pass. Parameters are grouped model (the hand's and the object's constant arrays and
settings), inputs (``_in``) and outputs (``_out``; an accumulated array is an output).

The fused value-and-gradient versions of the penetration kernels, whose adjoints are written by hand, are in
:mod:`dgn_warp.kernels.penetration`.

Terms (one value per grasp, shape (n_grasp,)):
    E_fc      ||sum_i n_i||^2 + ||s sum_i x_i x n_i||^2 (s = 1 / the torque length) over the n sampled contacts
              (unit normal forces, or the magnitudes of ForceClosure.force_ratio) [1]; with ForceClosure.friction
              plus sum_d |sum_i f_i + load d|^2 + |s sum_i (x_i - c) x f_i|^2 over the 6 gravity directions d,
              f_i the friction-cone forces that resist each best [1]
    E_dis     sum_i |d(x_i)|, contact distances to the object surface [m]
    E_pen     sum over object surface points of their depth inside hand primitives (times a point weight), plus
              the depth of hand spheres inside the object (catches a palm buried deeper than any surface point) [m]
    E_spen    sum over sphere pairs of max(r_a + r_b - |c_a - c_b|, 0) [m]
    E_joints  sum of joint-limit violations plus tendon-coupling violations [rad]
"""

import warp as wp

from .fk import POSE_JOINTS
from .geometry import closest_point_on_triangle, sd_geom
from .object_sdf import object_penetration


@wp.kernel
def contact_points(
    # Model:
    mesh_points: wp.array[wp.vec3],  # (V,) [m] the object mesh's vertices (ObjectArrays.points)
    mesh_indices: wp.array[int],  # (3 F,) its triangles' vertex indices (ObjectArrays.indices)
    cand_link: wp.array[int],  # (K,)
    cand_point: wp.array[wp.vec3],  # (K,) [m] link frame
    max_dist: float,  # [m] the distance reported where no face lies within the query radius
    # Inputs:
    link_rot_in: wp.array2d[wp.mat33],  # (n_grasp, L)
    link_pos_in: wp.array2d[wp.vec3],  # (n_grasp, L) [m]
    contact_idx_in: wp.array2d[int],  # (n_grasp, n_contact) indices into the candidates
    contact_face_in: wp.array2d[int],  # (n_grasp, n_contact) each contact's nearest face (closest_faces)
    contact_sign_in: wp.array2d[float],  # (n_grasp, n_contact) [1] -1 inside, +1 outside
    # Outputs:
    contact_pos_out: wp.array2d[wp.vec3],  # (n_grasp, n_contact) [m]
    contact_dist_out: wp.array2d[float],  # (n_grasp, n_contact) [m] signed
    contact_normal_out: wp.array2d[wp.vec3],  # (n_grasp, n_contact) the object's outward unit normal there
    force_sum_out: wp.array[wp.vec3],  # (n_grasp,) sum of unit normals, accumulated
    torque_sum_out: wp.array[wp.vec3],  # (n_grasp,) [m] sum of x_i x n_i, accumulated
):
    """The sampled contacts of every grasp: positions, signed distances and the sums of their unit normals and
    torques, which the contact-distance and force-closure terms read. The distance is to the face the BVH query
    found, its closest point moving with the contact along its Voronoi region (as Warp's own query differentiates
    it), so the adjoint costs one triangle, not a BVH traversal."""
    g, i = wp.tid()
    k = contact_idx_in[g, i]
    li = cand_link[k]
    x = link_rot_in[g, li] @ cand_point[k] + link_pos_in[g, li]
    f = contact_face_in[g, i]
    d = max_dist
    n = wp.vec3(0.0)
    if f >= 0:
        a = mesh_points[mesh_indices[3 * f]]
        b = mesh_points[mesh_indices[3 * f + 1]]
        c = mesh_points[mesh_indices[3 * f + 2]]
        sign = contact_sign_in[g, i]
        diff = x - closest_point_on_triangle(a, b, c, x)
        dist = wp.length(diff)
        d = sign * dist
        if dist > 1.0e-7:
            n = sign * diff / dist
        else:
            n = wp.normalize(wp.cross(b - a, c - a))
    contact_pos_out[g, i] = x
    contact_dist_out[g, i] = d
    contact_normal_out[g, i] = n
    wp.atomic_add(force_sum_out, g, n)
    wp.atomic_add(torque_sum_out, g, wp.cross(x, n))


@wp.kernel
def weighted_wrench_sums(
    # Inputs:
    magnitude_in: wp.array2d[float],  # (n_grasp, n_contact) [1] force magnitudes (held fixed: not differentiated)
    contact_pos_in: wp.array2d[wp.vec3],  # (n_grasp, n_contact) [m]
    contact_normal_in: wp.array2d[wp.vec3],  # (n_grasp, n_contact) unit normals
    # Outputs:
    force_sum_out: wp.array[wp.vec3],  # (n_grasp,) sum of w_i n_i, accumulated
    torque_sum_out: wp.array[wp.vec3],  # (n_grasp,) [m] sum of w_i x_i x n_i, accumulated
):
    g, i = wp.tid()
    w = magnitude_in[g, i]
    n = contact_normal_in[g, i]
    wp.atomic_add(force_sum_out, g, w * n)
    wp.atomic_add(torque_sum_out, g, w * wp.cross(contact_pos_in[g, i], n))


@wp.func
def load_direction(j: int, load: float) -> wp.vec3:
    """The j-th of the 6 gravity loads (+x, -x, +y, -y, +z, -z), of magnitude ``load``."""
    sign = 1.0 - 2.0 * float(j % 2)
    axis = j // 2
    return wp.vec3(sign * load * float(axis == 0), sign * load * float(axis == 1), sign * load * float(axis == 2))


@wp.kernel
def resisting_wrench_sums(
    # Model:
    torque_scale: float,  # [1/m] 1 / the torque's reference length
    center_of_mass: wp.vec3,  # [m] object frame
    # Inputs:
    push_in: wp.array3d[float],  # (n_grasp, 6, n_contact) [1] pushes along -n (held fixed: not differentiated)
    tangent_in: wp.array3d[wp.vec3],  # (n_grasp, 6, n_contact) [1] friction forces (held fixed)
    contact_pos_in: wp.array2d[wp.vec3],  # (n_grasp, n_contact) [m]
    contact_normal_in: wp.array2d[wp.vec3],  # (n_grasp, n_contact) unit normals
    # Outputs:
    force_sum_out: wp.array2d[wp.vec3],  # (n_grasp, 6) [1] sum_i f_i per load direction, accumulated
    torque_sum_out: wp.array2d[wp.vec3],  # (n_grasp, 6) [1] s sum_i (x_i - c) x f_i, accumulated
):
    g, j, i = wp.tid()
    n = contact_normal_in[g, i]
    t = tangent_in[g, j, i]
    # t - (t . n) n equals t here (it is tangent), but its derivative turns the friction force with the normal:
    # the held forces then stay in their cones to first order, which makes the envelope gradient exact
    f = t - wp.dot(t, n) * n - push_in[g, j, i] * n
    wp.atomic_add(force_sum_out, g, j, f)
    wp.atomic_add(torque_sum_out, g, j, wp.cross(torque_scale * (contact_pos_in[g, i] - center_of_mass), f))


@wp.kernel
def gravity_residual(
    # Model:
    load: float,  # [1] magnitude of each load direction's force
    # Inputs:
    force_sum_in: wp.array2d[wp.vec3],  # (n_grasp, 6) [1]
    torque_sum_in: wp.array2d[wp.vec3],  # (n_grasp, 6) [1]
    # Outputs:
    e_fc_out: wp.array[float],  # (n_grasp,) [1], accumulated
):
    g, j = wp.tid()
    w = load_direction(j, load)
    wp.atomic_add(e_fc_out, g, wp.length_sq(force_sum_in[g, j] + w) + wp.length_sq(torque_sum_in[g, j]))


@wp.kernel
def contact_distance(
    # Inputs:
    contact_dist_in: wp.array2d[float],  # (n_grasp, n_contact) [m] signed
    # Outputs:
    e_dis_out: wp.array[float],  # (n_grasp,) [m], accumulated
):
    g, i = wp.tid()
    wp.atomic_add(e_dis_out, g, wp.abs(contact_dist_in[g, i]))


@wp.kernel
def force_closure(
    # Model:
    torque_scale: float,  # [1/m] 1 / the torque's reference length
    # Inputs:
    force_sum_in: wp.array[wp.vec3],  # (n_grasp,)
    torque_sum_in: wp.array[wp.vec3],  # (n_grasp,) [m]
    # Outputs:
    e_fc_out: wp.array[float],  # (n_grasp,)
):
    g = wp.tid()
    e_fc_out[g] = wp.length_sq(force_sum_in[g]) + wp.length_sq(torque_scale * torque_sum_in[g])


@wp.kernel
def reverse_penetration(
    # Model:
    geom_type: wp.array[int],  # (G,)
    geom_size: wp.array[wp.vec3],  # (G,) [m]
    geom_bound: wp.array[float],  # (G,) [m] bounding-sphere radius, for an early out
    object_points: wp.array[wp.vec3],  # (P,) [m] object surface samples
    point_weight: float,  # [1] what each point's depth counts (Penetration.point_area)
    # Inputs:
    geom_rot_in: wp.array2d[wp.mat33],  # (n_grasp, G) world frames of the hand's collision primitives
    geom_pos_in: wp.array2d[wp.vec3],  # (n_grasp, G) [m]
    # Outputs:
    e_pen_out: wp.array[float],  # (n_grasp,) [m], accumulated
):
    g, p = wp.tid()
    x = object_points[p]
    for i in range(geom_type.shape[0]):
        c = geom_pos_in[g, i]
        if wp.length_sq(x - c) < geom_bound[i] * geom_bound[i]:
            local = wp.transpose(geom_rot_in[g, i]) @ (x - c)
            d = sd_geom(geom_type[i], local, geom_size[i])
            if d < 0.0:
                wp.atomic_add(e_pen_out, g, -d * point_weight)


@wp.kernel
def sphere_penetration(
    # Model:
    mesh: wp.uint64,
    sphere_radius: wp.array[float],  # (S,) [m]
    grid: wp.array3d[float],  # (X, Y, Z) [m] the object's sign grid (ObjectArrays.sign_grid)
    grid_origin: wp.vec3,  # [m] corner of the grid
    grid_cell: float,  # [m] cell edge
    max_dist: float,  # [m] query radius for buried spheres
    winding: bool,
    # Inputs:
    sphere_pos_in: wp.array2d[wp.vec3],  # (n_grasp, S) [m] world sphere centres
    # Outputs:
    e_pen_out: wp.array[float],  # (n_grasp,) [m], accumulated
):
    g, s = wp.tid()
    pen = object_penetration(mesh, sphere_pos_in[g, s], sphere_radius[s], grid, grid_origin, grid_cell,
                             max_dist, winding)
    if pen > 0.0:
        wp.atomic_add(e_pen_out, g, pen)


@wp.kernel
def self_penetration(
    # Model:
    sphere_radius: wp.array[float],  # (S,) [m]
    pairs: wp.array2d[int],  # (n_pair, 2)
    # Inputs:
    sphere_pos_in: wp.array2d[wp.vec3],  # (n_grasp, S) [m]
    # Outputs:
    e_spen_out: wp.array[float],  # (n_grasp,) [m], accumulated
):
    g, k = wp.tid()
    a = pairs[k, 0]
    b = pairs[k, 1]
    overlap = sphere_radius[a] + sphere_radius[b] - wp.length(sphere_pos_in[g, a] - sphere_pos_in[g, b])
    if overlap > 0.0:
        wp.atomic_add(e_spen_out, g, overlap)


@wp.kernel
def joint_limits(
    # Model:
    joint_lower: wp.array[float],  # (J,) [rad]
    joint_upper: wp.array[float],  # (J,) [rad]
    # Inputs:
    pose_in: wp.array2d[float],  # (n_grasp, 9 + J)
    # Outputs:
    e_joints_out: wp.array[float],  # (n_grasp,) [rad], accumulated
):
    g, j = wp.tid()
    q = pose_in[g, POSE_JOINTS + j]
    v = wp.max(q - joint_upper[j], 0.0) + wp.max(joint_lower[j] - q, 0.0)
    if v > 0.0:
        wp.atomic_add(e_joints_out, g, v)


@wp.kernel
def joint_couplings(
    # Model:
    follower: wp.array[int],  # (C,)
    leader: wp.array[int],  # (C,)
    ratio: wp.array[float],  # (C,) q_follower ~ ratio * q_leader
    tolerance: wp.array[float],  # (C,) [rad] allowed |q_f - ratio q_l|
    # Inputs:
    pose_in: wp.array2d[float],  # (n_grasp, 9 + J)
    # Outputs:
    e_joints_out: wp.array[float],  # (n_grasp,) [rad], accumulated
):
    g, c = wp.tid()
    err = wp.abs(pose_in[g, POSE_JOINTS + follower[c]] - ratio[c] * pose_in[g, POSE_JOINTS + leader[c]]) - tolerance[c]
    if err > 0.0:
        wp.atomic_add(e_joints_out, g, err)
