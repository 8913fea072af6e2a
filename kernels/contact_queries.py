"""The sampled contacts' queries of the object mesh that are never differentiated (the module compiles no
adjoints): each contact's nearest face and side, which ``energy.contact_points`` then differentiates the distance to
on the tape, and the snap of marked contacts to their link's candidate nearest the surface. Both run off the tape
(``record_tape=False``), before the energy terms read the contacts."""

import warp as wp

from .object_sdf import closest_point, object_sdf

wp.set_module_options({"enable_backward": False})


@wp.kernel
def closest_faces(
    # Model:
    mesh: wp.uint64,
    cand_link: wp.array[int],  # (K,)
    cand_point: wp.array[wp.vec3],  # (K,) [m] link frame
    max_dist: float,  # [m] query radius
    winding: bool,
    # Inputs:
    link_rot_in: wp.array2d[wp.mat33],  # (n_grasp, L)
    link_pos_in: wp.array2d[wp.vec3],  # (n_grasp, L) [m]
    contact_idx_in: wp.array2d[int],  # (n_grasp, n_contact) indices into the candidates
    # Outputs:
    face_out: wp.array2d[int],  # (n_grasp, n_contact) the face nearest each contact, -1 beyond max_dist
    sign_out: wp.array2d[float],  # (n_grasp, n_contact) [1] -1 inside the object, +1 outside
):
    """The BVH query of every sampled contact, off the tape: the face and the side. ``energy.contact_points``
    then differentiates the distance to that one face, so the backward pass repeats no BVH traversal."""
    g, i = wp.tid()
    k = contact_idx_in[g, i]
    li = cand_link[k]
    x = link_rot_in[g, li] @ cand_point[k] + link_pos_in[g, li]
    q = closest_point(mesh, x, max_dist, winding)
    face = int(-1)
    sign = float(1.0)
    if q.result:
        face = q.face
        sign = q.sign
    face_out[g, i] = face
    sign_out[g, i] = sign


@wp.kernel
def snap_contacts(
    # Model:
    mesh: wp.uint64,
    cand_point: wp.array[wp.vec3],  # (K,) [m] link frame
    cand_link: wp.array[int],  # (K,)
    cand_group_start: wp.array[int],  # (K,) range in cand_by_link of the candidates on each candidate's link
    cand_group_end: wp.array[int],  # (K,)
    cand_by_link: wp.array[int],  # (K,) candidate indices ordered by link
    max_dist: float,  # [m]
    winding: bool,
    # Inputs:
    link_rot_in: wp.array2d[wp.mat33],  # (n_grasp, L)
    link_pos_in: wp.array2d[wp.vec3],  # (n_grasp, L) [m]
    # Outputs:
    contact_idx_out: wp.array2d[int],  # (n_grasp, n_contact) a marked index -(k + 1) replaced in place by the
                                       # candidate of k's link nearest the object surface; others left
):
    """Marked contacts move to the candidate of their own link that lies nearest the object surface (|signed
    distance|): a proposal that keeps the link and lets it touch wherever it is closest."""
    g, i = wp.tid()
    k0 = contact_idx_out[g, i]
    if k0 >= 0:
        return
    k0 = -k0 - 1
    li = cand_link[k0]
    best = k0
    best_d = float(1.0e30)
    for j in range(cand_group_start[k0], cand_group_end[k0]):
        k = cand_by_link[j]
        x = link_rot_in[g, li] @ cand_point[k] + link_pos_in[g, li]
        d, n = object_sdf(mesh, x, max_dist, winding)
        if wp.abs(d) < best_d:
            best_d = wp.abs(d)
            best = k
    contact_idx_out[g, i] = best
