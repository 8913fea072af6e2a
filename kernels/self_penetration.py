"""E_spen's fused value-and-gradient kernel, with a broad phase over each sphere's partners on one link.

Warp does not differentiate this module (it compiles no adjoints): dgn_warp.energy_terms.SelfPenetration records
the gradient this kernel writes on the tape, through ``penetration.sphere_penetration_adjoint``.
"""

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.kernel
def self_penetration_fused(
    # Model:
    sphere_radius: wp.array[float],  # (S,) [m]
    partner_start: wp.array[int],  # (S + 1,) each sphere's partners in ``partner``: [start[a], start[a + 1])
    partner: wp.array[int],  # (2 n_pair,) the other sphere of each pair, listed under both of its spheres
    group_start: wp.array[int],  # (S + 1,) each sphere's runs of partners on one link: [start[a], start[a + 1])
    group_end: wp.array[int],  # (G,) one past each run's last entry in ``partner``
    group_rep: wp.array[int],  # (G,) the member sphere each run's bound is centred on
    group_radius: wp.array[float],  # (G,) [m] each run's bound radius about its rep's centre
    # Inputs:
    sphere_pos_in: wp.array2d[wp.vec3],  # (n_grasp, S) [m]
    # Outputs:
    e_spen_out: wp.array[float],  # (n_grasp,) [m], accumulated
    d_pos_out: wp.array2d[wp.vec3],  # (n_grasp, S) [1] dE_spen / d sphere centre
):
    """``energy.self_penetration`` and its gradient in one pass: one thread per (grasp, sphere) walks the sphere's
    partners, adds the overlaps of the pairs whose other sphere has the higher index (so each pair counts once) and
    writes its own centre's gradient over all its pairs. No atomics but one per sphere, and the backward pass is
    one multiply per sphere instead of an autodiff replay per pair.

    Most of a sphere's partners sit on links far from it, so the partners come in runs on one link
    (``hand_arrays.sphere_partner_groups``), each with a bounding sphere about one member's centre: a run whose
    bound the sphere does not reach holds no overlapping pair (the triangle inequality) and is skipped whole. The
    pairs that are visited are visited in the same order, so the sums are those of visiting every pair."""
    g, a = wp.tid()
    pa = sphere_pos_in[g, a]
    ra = sphere_radius[a]
    e = float(0.0)
    grad = wp.vec3(0.0)
    begin = partner_start[a]
    for j in range(group_start[a], group_start[a + 1]):
        end = group_end[j]
        bound = ra + group_radius[j]
        if wp.length_sq(pa - sphere_pos_in[g, group_rep[j]]) < bound * bound:
            for k in range(begin, end):
                b = partner[k]
                rel = pa - sphere_pos_in[g, b]
                reach = ra + sphere_radius[b]
                dist_sq = wp.length_sq(rel)
                if dist_sq < reach * reach:  # most pairs are apart: the square root only for the overlapping ones
                    dist = wp.sqrt(dist_sq)
                    if b > a:
                        e = e + (reach - dist)
                    if dist > 1.0e-9:
                        grad = grad - rel / dist  # d overlap / d pa
        begin = end
    if e > 0.0:
        wp.atomic_add(e_spen_out, g, e)
    d_pos_out[g, a] = grad
