"""One step of the annealing optimizer, as kernels that read the step counter from device memory.

The schedule (step size and temperature) is evaluated on the device from ``step[0]``, so a whole optimizer step can
be captured once in a CUDA graph and replayed. Parameters are grouped model (settings), inputs (``_in``), outputs
(``_out``); an array a kernel updates in place is an output. Nothing here is differentiated (the gradient comes from
the energy's tape), so the module compiles no adjoints.
"""

import warp as wp

from .fk import POSE_JOINTS

wp.set_module_options({"enable_backward": False})


@wp.kernel
def rmsprop_proposal(
    # Model:
    joint_lower: wp.array[float],  # (J,) [rad] joint limits; joints are projected onto them when `project` is set
    joint_upper: wp.array[float],
    step_size: float,  # initial step size (per normalized unit)
    step_decay: float,
    step_interval: int,  # steps between decays
    mu: float,  # weight of the newest squared gradient
    project: bool,
    # Inputs:
    pose_in: wp.array2d[float],  # (n_grasp, D) current pose
    grad_in: wp.array2d[float],  # (n_grasp, D) dE/dpose at the current pose
    step_in: wp.array[int],  # (1,) step counter
    # Outputs:
    ema_out: wp.array2d[float],  # (n_grasp, D) running mean of squared gradients, updated in place
    proposal_out: wp.array2d[float],  # (n_grasp, D)
):
    g, d = wp.tid()
    lr = step_size * wp.pow(step_decay, float(step_in[0] // step_interval))
    gr = grad_in[g, d]
    e = mu * gr * gr + (1.0 - mu) * ema_out[g, d]
    ema_out[g, d] = e
    x = pose_in[g, d] - lr * gr / (wp.sqrt(e) + 1.0e-6)
    if project and d >= POSE_JOINTS:
        x = wp.clamp(x, joint_lower[d - POSE_JOINTS], joint_upper[d - POSE_JOINTS])
    proposal_out[g, d] = x


@wp.func
def seen_by_slot(proposal: wp.array2d[int], current: wp.array2d[int], g: int, i: int, j: int) -> int:
    """Candidate held by slot ``j`` as slot ``i`` sees it: slots before ``i`` as already proposed this step, slots
    after it as they currently are; -1 for ``i`` itself."""
    v = int(-1)
    if j < i:
        v = proposal[g, j]
    elif j > i:
        v = current[g, j]
    return v


@wp.func
def held_up_to(proposal: wp.array2d[int], current: wp.array2d[int], g: int, i: int, k: int) -> int:
    """How many distinct candidates ``<= k`` the grasp's slots other than ``i`` hold."""
    n = current.shape[1]
    count = int(0)
    for j in range(n):
        v = seen_by_slot(proposal, current, g, i, j)
        if v >= 0 and v <= k:
            first = bool(True)
            for j2 in range(j):
                if seen_by_slot(proposal, current, g, i, j2) == v:
                    first = False
            if first:
                count += 1
    return count


@wp.kernel
def resample_contacts(
    # Model:
    probability: float,  # chance that each index is redrawn, at step 0
    probability_end: float,  # ... at the last step; geometric in between
    num_steps: int,
    num_candidates: int,
    distinct: bool,  # redraw among the candidates no other contact of the grasp holds (else among all)
    snap_probability: float,  # chance that each index is marked to move to its link's candidate nearest the object
    # Inputs:
    contacts_in: wp.array2d[int],  # (n_grasp, n_contact) current contact indices
    step_in: wp.array[int],  # (1,)
    grasp_seed_in: wp.array[int],  # (n_grasp,) each grasp's own seed for this stream (dgn_warp.random_streams)
    # Outputs:
    proposal_out: wp.array2d[int],  # (n_grasp, n_contact)
):
    """One thread per grasp, its contacts in slot order, so that a redrawn index can avoid the grasp's others.

    With ``distinct`` set, a grasp whose contacts start distinct keeps them distinct: the same candidate twice
    makes the force-closure term see a doubled antipodal pair, which cancels trivially
    (``AnnealingConfig.distinct_contacts``). Without it the draws equal those of one thread per contact.
    """
    g = wp.tid()
    n = contacts_in.shape[1]
    frac = wp.min(float(step_in[0]) / float(wp.max(num_steps - 1, 1)), 1.0)
    p = probability * wp.pow(probability_end / probability, frac)
    for i in range(n):
        # keyed by the grasp, not by its place in the batch: results do not depend on how grasps are batched
        state = wp.rand_init(grasp_seed_in[g], step_in[0] * n + i)
        k = contacts_in[g, i]
        if wp.randf(state) < p:
            if distinct:
                # the r-th free candidate in index order, found without scanning the candidates: it is the least
                # k with k = r + (held candidates <= k), which iterating from k = r reaches in at most n rounds
                free = num_candidates - held_up_to(proposal_out, contacts_in, g, i, num_candidates - 1)
                if free > 0:
                    r = int(wp.randi(state, 0, free))
                    k = r
                    for _round in range(n):
                        k = r + held_up_to(proposal_out, contacts_in, g, i, k)
            else:
                k = int(wp.randi(state, 0, num_candidates))
        if snap_probability > 0.0:
            if wp.randf(state) < snap_probability:
                k = -(k + 1)  # marked: the energy's snap_contacts kernel resolves it before the contacts are read
        proposal_out[g, i] = k


@wp.kernel
def metropolis_accept(
    # Model:
    temperature: float,  # initial temperature
    temperature_decay: float,
    temperature_interval: int,
    # Inputs:
    energy_prop_in: wp.array[float],  # (n_grasp,) proposal energy
    pose_prop_in: wp.array2d[float],  # (n_grasp, D)
    grad_prop_in: wp.array2d[float],  # (n_grasp, D)
    contacts_prop_in: wp.array2d[int],  # (n_grasp, n_contact)
    step_in: wp.array[int],  # (1,)
    grasp_seed_in: wp.array[int],  # (n_grasp,) each grasp's own seed for this stream
    # Outputs:
    energy_out: wp.array[float],  # (n_grasp,) current energy, updated in place
    pose_out: wp.array2d[float],  # (n_grasp, D) updated in place
    grad_out: wp.array2d[float],  # (n_grasp, D) updated in place
    contacts_out: wp.array2d[int],  # (n_grasp, n_contact) updated in place
    accepted_out: wp.array[wp.bool],  # (n_grasp,) where the proposal was taken
):
    g = wp.tid()
    T = temperature * wp.pow(temperature_decay, float(step_in[0] // temperature_interval))
    state = wp.rand_init(grasp_seed_in[g], step_in[0])
    e_new = energy_prop_in[g]
    # A NaN proposal compares false and is rejected.
    take = e_new <= energy_out[g] or wp.randf(state) < wp.exp((energy_out[g] - e_new) / T)
    if e_new != e_new:
        take = False
    if take:
        energy_out[g] = e_new
        for d in range(pose_out.shape[1]):
            pose_out[g, d] = pose_prop_in[g, d]
            grad_out[g, d] = grad_prop_in[g, d]
        for i in range(contacts_out.shape[1]):
            contacts_out[g, i] = contacts_prop_in[g, i]
        accepted_out[g] = True
    else:
        accepted_out[g] = False


@wp.kernel
def refinement_energy(
    # Model:
    extra: float,  # (factor - 1) * E_dis's weight (AnnealingConfig.refine_distance_weight)
    # Inputs:
    energy_in: wp.array[float],  # (n_grasp,) E
    distance_in: wp.array[float],  # (n_grasp,) E_dis [m]
    # Outputs:
    refine_out: wp.array[float],  # (n_grasp,) E + extra * E_dis, the energy the refinement descends
):
    g = wp.tid()
    refine_out[g] = energy_in[g] + extra * distance_in[g]


@wp.kernel
def refine_take(
    # Inputs:
    energy_prop_in: wp.array[float],  # (n_grasp,) E of the proposal
    refine_prop_in: wp.array[float],  # (n_grasp,) the refinement energy of the proposal
    pose_prop_in: wp.array2d[float],  # (n_grasp, D)
    grad_prop_in: wp.array2d[float],  # (n_grasp, D) the refinement energy's gradient there
    # Outputs:
    energy_out: wp.array[float],  # (n_grasp,) current E, replaced
    pose_out: wp.array2d[float],  # (n_grasp, D) replaced
    grad_out: wp.array2d[float],  # (n_grasp, D) replaced
    best_out: wp.array[float],  # (n_grasp,) lowest refinement energy so far, updated in place
    best_pose_out: wp.array2d[float],  # (n_grasp, D) its pose, updated in place
):
    """One refinement step taken without a test (a NaN proposal excepted); the best pose is kept aside."""
    g = wp.tid()
    r = refine_prop_in[g]
    if r != r:
        return
    energy_out[g] = energy_prop_in[g]
    better = r < best_out[g]
    if better:
        best_out[g] = r
    for d in range(pose_out.shape[1]):
        pose_out[g, d] = pose_prop_in[g, d]
        grad_out[g, d] = grad_prop_in[g, d]
        if better:
            best_pose_out[g, d] = pose_prop_in[g, d]


@wp.kernel
def advance(
    # Outputs:
    step_out: wp.array[int],  # (1,) the step counter, incremented in place
):
    step_out[0] = step_out[0] + 1
