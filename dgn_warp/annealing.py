"""The annealing optimizer: RMSProp-scaled proposals, contact resampling and Metropolis acceptance.

All state lives in device arrays allocated once per batch; :meth:`Annealer.step` launches a fixed sequence of
kernels (proposal, resampling, forward, ``tape.backward``, acceptance, counter), so on CUDA the step is captured
once in a CUDA graph and replayed. On CPU the same launches run directly.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import warp as wp

from dgn_warp.field_ranges import (DECAY, FRACTION, FRACTION_OR_NONE, NON_NEGATIVE_INT, POSITIVE, POSITIVE_INT,
                                   POSITIVE_INT_OR_NONE, Range, check_fields, checked)
from dgn_warp.grasp_energy import GraspEnergy
from dgn_warp.kernels import annealing as annealing_kernels
from dgn_warp.pose import pose_dim
from dgn_warp.random_streams import GraspKeys, Stream


@dataclasses.dataclass(frozen=True, kw_only=True)
class AnnealingConfig:
    """Optimizer parameters. Defaults follow the reference except where noted.

    The reference decays the step size every 50 steps and the temperature every 30 steps over 6000 steps. When
    the intervals are left as None they are scaled to the run's length, so a short run anneals over the same
    range of step sizes and temperatures as the reference's full schedule.
    """

    steps: int = checked(6000, POSITIVE_INT)
    step_size: float = checked(0.005, POSITIVE)  # initial step, in units of the RMS-normalized gradient
    step_decay: float = checked(0.95, DECAY)  # (0, 1] per interval
    # steps between step-size decays; None -> 50 * steps / 6000
    step_interval: int | None = checked(None, POSITIVE_INT_OR_NONE)
    temperature: float = checked(18.0, POSITIVE)  # initial Metropolis temperature [energy units]
    temperature_decay: float = checked(0.95, DECAY)  # (0, 1] per interval
    temperature_interval: int | None = checked(None, POSITIVE_INT_OR_NONE)  # None -> 30 * steps / 6000
    # weight of the newest squared gradient in the running mean (reference's value)
    rmsprop_mu: float = checked(0.98, DECAY)
    # chance per step that each contact index is redrawn, at the start
    resample_probability: float = checked(0.5, FRACTION)
    # ... at the last step, geometric in between; None keeps it constant, as the reference does. Late in a short
    # run a redrawn contact is almost always rejected, so lowering the rate lets accepted steps refine contacts.
    resample_probability_end: float | None = checked(0.2, FRACTION_OR_NONE)
    project_joint_limits: bool = True  # clamp proposed joint angles to their limits (the reference does not)
    n_contact: int = checked(4, POSITIVE_INT)
    # draw a grasp's contacts without replacement, so they stay distinct candidates. Off by default, as the
    # reference: with replacement most grasps on a thin plate end with a repeated contact (a 2-point pinch that
    # E_fc counts twice), but without it far fewer reach the filter (benchmarks/RESULTS.md)
    distinct_contacts: bool = False
    # Final refinement: after the `steps` annealing steps, this many plain gradient steps on the same energy with the
    # contacts held (no resampling) and every step taken (no Metropolis test). 0: off, as the reference. Late in
    # the annealing the step size has decayed ~500x and most proposals redraw a contact and are rejected (the
    # gradient step with them), so contacts left 2+ mm off the surface stay there (benchmarks/RESULTS.md).
    refine_steps: int = checked(0, NON_NEGATIVE_INT)
    # [m] for the translation, [1] for the 6D rotation, [rad] for the joints: the refinement's step, in units of the
    # RMS-normalized gradient as `step_size` (so about the distance each coordinate moves per step), constant
    refine_step_size: float = checked(1.0e-4, POSITIVE)
    # [1] factor on E_dis's weight in the refinement's gradient and in its choice of the best pose (1: the same
    # energy); > 1 pulls the contacts onto the surface harder against the penetration term
    refine_distance_weight: float = checked(1.0, Range(low=1))
    # chance per step that each contact is proposed at the candidate of its own link nearest the object surface
    # (a local move beside the uniform redraw; 1: every contact, every step). 0: off, as the reference. Two
    # contacts on one link can snap to the same candidate, distinct_contacts or not (benchmarks/RESULTS.md)
    snap_probability: float = checked(0.0, FRACTION)

    def __post_init__(self):
        check_fields(self)  # each field's own range, declared with it (dgn_warp.field_ranges)

    def intervals(self) -> tuple[int, int]:
        s = self.step_interval or max(1, round(50 * self.steps / 6000))
        t = self.temperature_interval or max(1, round(30 * self.steps / 6000))
        return int(s), int(t)


class Annealer:
    """Optimizes ``energy.n_grasp`` poses in place.

    The random draws of contact resampling and acceptance come from each grasp's keyed streams (set by
    :meth:`reset`), so one Annealer can be reused for batch after batch and a grasp's trajectory does not depend
    on the batch it is in.
    """

    def __init__(self, energy: GraspEnergy, config: AnnealingConfig):
        self.energy = energy
        self.config = config
        n, dev = energy.n_grasp, energy.device
        D = pose_dim(energy.hand.model.num_joints)
        nc = config.n_contact
        self.pose = wp.zeros((n, D), dtype=float, device=dev)
        self.pose_prop = wp.zeros((n, D), dtype=float, device=dev, requires_grad=True)
        self.grad = wp.zeros((n, D), dtype=float, device=dev)
        self.ema = wp.zeros((n, D), dtype=float, device=dev)
        self.contacts = wp.zeros((n, nc), dtype=int, device=dev)
        self.contacts_prop = wp.zeros((n, nc), dtype=int, device=dev)
        self.current_energy = wp.zeros(n, dtype=float, device=dev)
        self.accepted = wp.zeros(n, dtype=wp.bool, device=dev)
        self.resample_seed = wp.zeros(n, dtype=int, device=dev)
        self.accept_seed = wp.zeros(n, dtype=int, device=dev)
        self.step_counter = wp.zeros(1, dtype=int, device=dev)
        self.tape = wp.Tape()
        self._graph = None
        self._refine_graph = None
        if config.refine_steps > 0:
            self.best_pose = wp.zeros((n, D), dtype=float, device=dev)  # lowest refinement energy seen
            self.best_energy = wp.zeros(n, dtype=float, device=dev)
            self.refine_energy = wp.zeros(n, dtype=float, device=dev)  # E + extra E_dis of the last evaluation
            self._dis_name = "E_dis" if "E_dis" in energy.values else None
            w_dis = next((t.weight for t in energy.terms if t.name == "E_dis"), 0.0)
            # seeding dE/dE_dis with (factor - 1) w_dis adds that much E_dis to the differentiated energy
            self._dis_extra = (config.refine_distance_weight - 1.0) * w_dis
            self._dis_seed = wp.full(n, self._dis_extra, dtype=float, device=dev)

    def reset(self, pose: np.ndarray, contacts: np.ndarray, keys: GraspKeys) -> None:
        """Load initial poses (n, D), contact indices (n, n_contact) and the grasps' keys; evaluate the energy
        and gradient of the initial poses."""
        self.pose.assign(pose.astype(np.float32))
        self.contacts.assign(contacts.astype(np.int32))
        self.resample_seed.assign(keys.kernel_seed(Stream.CONTACT_RESAMPLING))
        self.accept_seed.assign(keys.kernel_seed(Stream.METROPOLIS))
        self.ema.zero_()
        self.step_counter.zero_()
        wp.copy(self.pose_prop, self.pose)
        wp.copy(self.contacts_prop, self.contacts)
        self._evaluate_proposal()
        wp.copy(self.current_energy, self.energy.energy)
        wp.copy(self.grad, self.pose_prop.grad)

    def _evaluate_proposal(self, refining: bool = False) -> None:
        tape = self.tape
        tape.reset()
        with tape:
            e = self.energy.forward(self.pose_prop, self.contacts_prop, tape)
        tape.zero()
        grads = {e: self.energy.ones}
        if refining and self._dis_name is not None and self._dis_extra != 0.0:
            grads[self.energy.values[self._dis_name]] = self._dis_seed
        tape.backward(grads=grads)
        if refining:
            dis = self.energy.values[self._dis_name] if self._dis_name is not None else self.energy.ones
            wp.launch(annealing_kernels.refinement_energy, dim=self.pose.shape[0], device=self.energy.device,
                      inputs=[self._dis_extra if self._dis_name is not None else 0.0, e, dis],
                      outputs=[self.refine_energy])

    def _launch_step(self) -> None:
        c, e, dev = self.config, self.energy, self.energy.device
        n, D = self.pose.shape
        s_int, t_int = c.intervals()
        wp.launch(annealing_kernels.rmsprop_proposal, dim=(n, D), device=dev,
                  inputs=[e.hand.joint_lower, e.hand.joint_upper, c.step_size, c.step_decay, s_int, c.rmsprop_mu,
                          c.project_joint_limits, self.pose, self.grad, self.step_counter],
                  outputs=[self.ema, self.pose_prop])
        p_end = c.resample_probability if c.resample_probability_end is None else c.resample_probability_end
        wp.launch(annealing_kernels.resample_contacts, dim=n, device=dev,
                  inputs=[c.resample_probability, p_end, c.steps, e.hand.cand_link.shape[0], c.distinct_contacts,
                          c.snap_probability, self.contacts,
                          self.step_counter, self.resample_seed], outputs=[self.contacts_prop])
        self._evaluate_proposal()
        wp.launch(annealing_kernels.metropolis_accept, dim=n, device=dev,
                  inputs=[c.temperature, c.temperature_decay, t_int, e.energy, self.pose_prop, self.pose_prop.grad,
                          self.contacts_prop, self.step_counter, self.accept_seed],
                  outputs=[self.current_energy, self.pose, self.grad, self.contacts, self.accepted])
        wp.launch(annealing_kernels.advance, dim=1, device=dev, outputs=[self.step_counter])

    def _run_captured(self, graph_attr: str, launch) -> None:
        """Run ``launch``; on CUDA its first run is captured into the graph held in ``graph_attr`` and replayed."""
        if not self.energy.device.is_cuda:
            launch()
            return
        if getattr(self, graph_attr) is None:
            with wp.ScopedCapture(device=self.energy.device) as cap:
                launch()
            setattr(self, graph_attr, cap.graph)
        wp.capture_launch(getattr(self, graph_attr))

    def step(self, captured: bool = True) -> None:
        """One optimizer step. On CUDA the first call captures a graph that later calls replay; ``captured=False``
        launches the step's kernels one by one instead (for per-kernel timing, benchmarks/step_profile.py)."""
        if captured:
            self._run_captured("_graph", self._launch_step)
        else:
            self._launch_step()

    def _launch_refine_step(self) -> None:
        c, e, dev = self.config, self.energy, self.energy.device
        n, D = self.pose.shape
        # a constant step: decay 1 every step, and the counter (which the schedule reads) is not advanced
        wp.launch(annealing_kernels.rmsprop_proposal, dim=(n, D), device=dev,
                  inputs=[e.hand.joint_lower, e.hand.joint_upper, c.refine_step_size, 1.0, 1, c.rmsprop_mu,
                          c.project_joint_limits, self.pose, self.grad, self.step_counter],
                  outputs=[self.ema, self.pose_prop])
        self._evaluate_proposal(refining=True)
        wp.launch(annealing_kernels.refine_take, dim=n, device=dev,
                  inputs=[e.energy, self.refine_energy, self.pose_prop, self.pose_prop.grad],
                  outputs=[self.current_energy, self.pose, self.grad, self.best_energy, self.best_pose])

    def refine(self) -> None:
        """The final refinement (``config.refine_steps`` steps, see AnnealingConfig): gradient steps from the
        accepted poses with their contacts held, every step taken; the pose of each grasp's lowest refinement
        energy (the accepted pose included) ends in ``pose``. On CUDA one step is captured and replayed."""
        steps = self.config.refine_steps
        if steps == 0:
            return
        wp.copy(self.pose_prop, self.pose)
        wp.copy(self.contacts_prop, self.contacts)
        self._evaluate_proposal(refining=True)  # the refinement's gradient at the accepted pose
        wp.copy(self.grad, self.pose_prop.grad)
        wp.copy(self.best_energy, self.refine_energy)
        wp.copy(self.best_pose, self.pose)
        for _ in range(steps):
            self._run_captured("_refine_graph", self._launch_refine_step)
        wp.copy(self.pose, self.best_pose)

    def final_evaluation(self) -> None:
        """Evaluate the accepted poses so the energy buffers hold their terms."""
        wp.copy(self.pose_prop, self.pose)
        wp.copy(self.contacts_prop, self.contacts)
        self.energy.forward(self.pose_prop, self.contacts_prop)
