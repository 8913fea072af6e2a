"""The contact forces that make the sampled contacts' wrenches cancel best, for the force-closure term: unit-normal
magnitudes (``dgn_warp.energy_terms.ForceClosure.force_ratio``) and friction-cone forces against the validator's
six gravity loads (``ForceClosure.friction``). Never on a tape: the term is differentiated with these
forces held fixed (the envelope theorem: at the minimizing forces the derivative of the minimum equals
the partial derivative of the objective), so the module compiles no adjoints."""

import warp as wp

from .energy import load_direction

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


@wp.func
def project_friction_cone(f: wp.vec3, n: wp.vec3, mu: float, cap: float) -> wp.vec3:
    """The nearest force to ``f`` that a contact with outward object normal ``n`` can exert on the object: a push
    ``a = -f . n`` in [0, cap] and a tangential part no longer than ``mu * a`` (the Coulomb cone, capped at push
    ``cap``). Exact Euclidean projection: onto the cone first; where that lands above the cap, the nearest point
    of the cap."""
    a = -wp.dot(f, n)
    t = f + a * n
    tau = wp.length(t)
    pa = a
    pt = t
    if tau > mu * a:
        if mu * tau <= -a:  # in the polar cone: the apex is nearest
            pa = 0.0
            pt = wp.vec3(0.0)
        else:
            pa = (mu * tau + a) / (mu * mu + 1.0)
            pt = t * (mu * pa / tau)
    if pa > cap:  # the cone's projection overshoots the cap: project onto the disc a = cap, |t| <= mu cap
        pa = cap
        pt = t
        if tau > mu * cap:
            pt = t * (mu * cap / tau)
    return pt - pa * n


@wp.kernel
def gravity_resisting_forces(
    # Model:
    torque_scale: float,  # [1/m] 1 / the torque's reference length
    friction: float,  # [1] Coulomb coefficient of the contacts' cones
    push_cap: float,  # [1] one contact's largest push
    load: float,  # [1] magnitude of the force to resist
    center_of_mass: wp.vec3,  # [m] object frame: where the load acts
    iterations: int,
    # Inputs:
    contact_pos_in: wp.array2d[wp.vec3],  # (n_grasp, n_contact) [m] object frame
    contact_normal_in: wp.array2d[wp.vec3],  # (n_grasp, n_contact) the object's outward unit normals
    # Outputs:
    push_out: wp.array3d[float],  # (n_grasp, 6, n_contact) [1] per load direction: each contact's push, along -n
    tangent_out: wp.array3d[wp.vec3],  # (n_grasp, 6, n_contact) [1] and its friction force, tangent to the surface
    lookahead_out: wp.array3d[wp.vec3],  # (n_grasp, 6, n_contact) [1] scratch: the accelerated iterate
):
    """For each of the 6 load directions d (+x, -x, +y, -y, +z, -z of the object frame, the validator's gravity
    directions), the contact forces f_i in their cones that best cancel the load: minimize
    |sum_i f_i + load d|^2 + |s sum_i (x_i - c) x f_i|^2 by accelerated projected gradient descent (FISTA) from
    f = 0, with step 1 / (2 sum_i (1 + s^2 |x_i - c|^2)), a bound on the Hessian's largest eigenvalue."""
    g, j = wp.tid()
    n = contact_pos_in.shape[1]
    w = load_direction(j, load)
    bound = float(0.0)
    for i in range(n):
        r = torque_scale * (contact_pos_in[g, i] - center_of_mass)
        bound += 1.0 + wp.length_sq(r)
        push_out[g, j, i] = 0.0
        tangent_out[g, j, i] = wp.vec3(0.0)
        lookahead_out[g, j, i] = wp.vec3(0.0)
    rate = 1.0 / (2.0 * bound)
    momentum = float(1.0)
    for step in range(iterations):
        f = w
        tq = wp.vec3(0.0)
        for i in range(n):
            yi = lookahead_out[g, j, i]
            f += yi
            tq += wp.cross(torque_scale * (contact_pos_in[g, i] - center_of_mass), yi)
        next_momentum = 0.5 * (1.0 + wp.sqrt(1.0 + 4.0 * momentum * momentum))
        beta = (momentum - 1.0) / next_momentum
        momentum = next_momentum
        for i in range(n):
            r = torque_scale * (contact_pos_in[g, i] - center_of_mass)
            nrm = contact_normal_in[g, i]
            grad = 2.0 * (f + wp.cross(tq, r))
            fi = project_friction_cone(lookahead_out[g, j, i] - rate * grad, nrm, friction, push_cap)
            previous = tangent_out[g, j, i] - push_out[g, j, i] * nrm
            push = -wp.dot(fi, nrm)
            push_out[g, j, i] = push
            tangent_out[g, j, i] = fi + push * nrm
            lookahead_out[g, j, i] = fi + beta * (fi - previous)
