"""One step of the annealing optimizer, as kernels that read the step counter from device memory.

The schedule (step size and temperature) is evaluated on the device from ``step[0]``, so a whole optimizer step
can be captured once in a CUDA graph and replayed. Parameters are inputs first, then outputs; an array a kernel
updates in place is an output. Nothing here is differentiated (the gradient comes from the energy's tape), so the
module compiles no adjoints.
"""

import warp as wp

from .fk import POSE_JOINTS

wp.set_module_options({"enable_backward": False})


@wp.kernel
def rmsprop_proposal(
    pose: wp.array2d[float],  # (n_grasp, D) current pose
    grad: wp.array2d[float],  # (n_grasp, D) dE/dpose at the current pose
    step: wp.array[int],  # (1,) step counter
    step_size: float,  # initial step size (per normalized unit)
    step_decay: float,
    step_interval: int,  # steps between decays
    mu: float,  # weight of the newest squared gradient
    lower: wp.array[float],  # (J,) [rad] joint limits; joints are projected onto them when `project` is set
    upper: wp.array[float],
    project: bool,
    ema: wp.array2d[float],  # in/out (n_grasp, D) running mean of squared gradients, updated in place
    proposal: wp.array2d[float],  # out (n_grasp, D)
):
    g, d = wp.tid()
    lr = step_size * wp.pow(step_decay, float(step[0] // step_interval))
    gr = grad[g, d]
    e = mu * gr * gr + (1.0 - mu) * ema[g, d]
    ema[g, d] = e
    x = pose[g, d] - lr * gr / (wp.sqrt(e) + 1.0e-6)
    if project and d >= POSE_JOINTS:
        x = wp.clamp(x, lower[d - POSE_JOINTS], upper[d - POSE_JOINTS])
    proposal[g, d] = x


@wp.kernel
def resample_contacts(
    current: wp.array2d[int],  # (n_grasp, n_contact) current contact indices
    step: wp.array[int],
    grasp_seed: wp.array[int],  # (n_grasp,) each grasp's own seed for this stream (dgn_warp.random_streams)
    probability: float,  # chance that each index is redrawn, at step 0
    probability_end: float,  # ... at the last step; geometric in between
    num_steps: int,
    num_candidates: int,
    proposal: wp.array2d[int],  # out (n_grasp, n_contact)
):
    g, i = wp.tid()
    # keyed by the grasp, not by its place in the batch: results do not depend on how grasps are batched
    state = wp.rand_init(grasp_seed[g], step[0] * current.shape[1] + i)
    k = current[g, i]
    frac = wp.min(float(step[0]) / float(wp.max(num_steps - 1, 1)), 1.0)
    p = probability * wp.pow(probability_end / probability, frac)
    if wp.randf(state) < p:
        k = int(wp.randi(state, 0, num_candidates))
    proposal[g, i] = k


@wp.kernel
def metropolis_accept(
    energy_prop: wp.array[float],  # (n_grasp,) proposal energy
    pose_prop: wp.array2d[float],  # (n_grasp, D)
    grad_prop: wp.array2d[float],  # (n_grasp, D)
    contacts_prop: wp.array2d[int],  # (n_grasp, n_contact)
    step: wp.array[int],
    grasp_seed: wp.array[int],  # (n_grasp,) each grasp's own seed for this stream
    temperature: float,  # initial temperature
    temperature_decay: float,
    temperature_interval: int,
    energy: wp.array[float],  # in/out (n_grasp,) current energy
    pose: wp.array2d[float],  # in/out (n_grasp, D)
    grad: wp.array2d[float],  # in/out (n_grasp, D)
    contacts: wp.array2d[int],  # in/out (n_grasp, n_contact)
    accepted: wp.array[wp.bool],  # out (n_grasp,) where the proposal was taken
):
    g = wp.tid()
    T = temperature * wp.pow(temperature_decay, float(step[0] // temperature_interval))
    state = wp.rand_init(grasp_seed[g], step[0])
    e_new = energy_prop[g]
    # A NaN proposal compares false and is rejected.
    take = e_new <= energy[g] or wp.randf(state) < wp.exp((energy[g] - e_new) / T)
    if e_new != e_new:
        take = False
    if take:
        energy[g] = e_new
        for d in range(pose.shape[1]):
            pose[g, d] = pose_prop[g, d]
            grad[g, d] = grad_prop[g, d]
        for i in range(contacts.shape[1]):
            contacts[g, i] = contacts_prop[g, i]
        accepted[g] = True
    else:
        accepted[g] = False


@wp.kernel
def advance(step: wp.array[int]):  # in/out (1,)
    step[0] = step[0] + 1
