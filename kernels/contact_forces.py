"""The contact force magnitudes that make the sampled contacts' wrenches cancel best, for the force-closure term
(``dgn_warp.energy_terms.ForceClosure.force_ratio``). Never on a tape: the term is differentiated with these
magnitudes held fixed (the envelope theorem: at the minimizing magnitudes the derivative of the minimum equals
the partial derivative of the objective), so the module compiles no adjoints."""

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.kernel
def best_force_magnitudes(
    # Model:
    torque_scale: float,  # [1/m] 1 / the torque's reference length
    force_ratio: float,  # [1] largest magnitude, the smallest being 1
    iterations: int,
    # Inputs:
    contact_pos_in: wp.array2d[wp.vec3],  # (n_grasp, n_contact) [m] object frame
    contact_normal_in: wp.array2d[wp.vec3],  # (n_grasp, n_contact) the object's outward unit normals
    # Outputs:
    magnitude_out: wp.array2d[float],  # (n_grasp, n_contact) [1] in [1, force_ratio]
):
    """Projected gradient descent on |sum_i w_i n_i|^2 + |s sum_i w_i x_i x n_i|^2 over w in [1, force_ratio]^n,
    from w = 1 (the reference's unit forces), with step 1 / (2 trace of the Gram matrix) so each step can only
    lower the objective: the result is never above the unit-force value."""
    g = wp.tid()
    n = contact_pos_in.shape[1]
    trace = float(0.0)
    for i in range(n):
        t = torque_scale * wp.cross(contact_pos_in[g, i], contact_normal_in[g, i])
        trace += wp.length_sq(contact_normal_in[g, i]) + wp.length_sq(t)
        magnitude_out[g, i] = 1.0
    rate = 1.0 / (2.0 * wp.max(trace, 1.0e-12))
    for step in range(iterations):
        f = wp.vec3(0.0)
        tq = wp.vec3(0.0)
        for i in range(n):
            nrm = contact_normal_in[g, i]
            f += magnitude_out[g, i] * nrm
            tq += magnitude_out[g, i] * torque_scale * wp.cross(contact_pos_in[g, i], nrm)
        for i in range(n):
            nrm = contact_normal_in[g, i]
            grad = 2.0 * (wp.dot(nrm, f) + wp.dot(torque_scale * wp.cross(contact_pos_in[g, i], nrm), tq))
            magnitude_out[g, i] = wp.clamp(magnitude_out[g, i] - rate * grad, 1.0, force_ratio)
