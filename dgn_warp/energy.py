"""The grasp energy, evaluated for a batch of hand poses with all buffers allocated once.

``GraspEnergy.forward`` launches the kernels of :mod:`dgn_warp.kernels.energy` in order; record it inside a
``wp.Tape`` and call ``tape.backward(grads={energy.energy: ones})`` for dE/dpose. It allocates nothing, so it can
be captured in a CUDA graph.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import warp as wp

from dgn_warp.grasps import ENERGY_TERMS
from dgn_warp.hand_arrays import HandArrays
from dgn_warp.kernels import energy as energy_kernels
from dgn_warp.kernels import fk, penetration
from dgn_warp.object_arrays import ObjectArrays


@dataclasses.dataclass(frozen=True, kw_only=True)
class EnergyWeights:
    """E = fc*E_fc + dis*E_dis + pen*E_pen + spen*E_spen + joints*E_joints. Defaults are the paper's."""

    fc: float = 1.0
    dis: float = 100.0
    pen: float = 100.0
    spen: float = 10.0
    joints: float = 1.0


class GraspEnergy:
    """Buffers and launches for the energy of ``n_grasp`` poses with ``n_contact`` sampled contacts each."""

    def __init__(self, hand: HandArrays, obj: ObjectArrays, n_grasp: int, n_contact: int = 4,
                 weights: EnergyWeights = EnergyWeights(), fused_penetration: bool = True):
        self.hand = hand
        self.obj = obj
        self.n_grasp = n_grasp
        self.n_contact = n_contact
        self.weights = weights
        self.device = dev = hand.device
        m = hand.hand
        L, G, S = m.num_links, len(m.geom_names), len(m.sphere_radius)
        z = lambda shape, dtype=float: wp.zeros(shape, dtype=dtype, device=dev, requires_grad=True)  # noqa: E731
        self.link_rot = z((n_grasp, L), wp.mat33)
        self.link_pos = z((n_grasp, L), wp.vec3)
        self.geom_rot = z((n_grasp, G), wp.mat33)
        self.geom_pos = z((n_grasp, G), wp.vec3)
        self.sphere_pos = z((n_grasp, S), wp.vec3)
        self.contact_pos = z((n_grasp, n_contact), wp.vec3)
        self.contact_dist = z((n_grasp, n_contact))
        self.force_sum = z(n_grasp, wp.vec3)
        self.torque_sum = z(n_grasp, wp.vec3)
        self.E_fc = z(n_grasp)
        self.E_dis = z(n_grasp)
        self.E_pen = z(n_grasp)
        self.E_spen = z(n_grasp)
        self.E_joints = z(n_grasp)
        self.energy = z(n_grasp)
        # fused reverse penetration: value and gradient in one pass, gradient applied by a recorded callback
        self.fused_penetration = fused_penetration
        self.pen_d_rot = wp.zeros((n_grasp, G), dtype=wp.mat33, device=dev)
        self.pen_d_pos = wp.zeros((n_grasp, G), dtype=wp.vec3, device=dev)
        self.sphere_d_pos = wp.zeros((n_grasp, S), dtype=wp.vec3, device=dev)
        self.ones = wp.ones(n_grasp, dtype=float, device=dev)
        self.max_dist = 10.0 * obj.radius + 1.0  # far enough that every query finds the closest point
        self.bury_reach = 0.05  # [m] hand spheres buried deeper than this are left to the reverse term
        self._accumulated = (self.force_sum, self.torque_sum, self.E_dis, self.E_pen, self.E_spen, self.E_joints)

    def forward(self, pose: wp.array, contact_idx: wp.array, tape: wp.Tape | None = None) -> wp.array:
        """Energy (n_grasp,) of ``pose`` (n_grasp, 9 + J) with contacts ``contact_idx`` (n_grasp, n_contact).

        To differentiate, call it inside ``with tape:`` and pass that ``tape``: the fused penetration kernels record
        their hand-written adjoints on it (Warp has no public way to find the tape being recorded).
        """
        h, n, dev = self.hand, self.n_grasp, self.device
        for a in self._accumulated:
            a.zero_()
        L = h.hand.num_links
        wp.launch(fk.forward_kinematics, dim=(n, L), device=dev,
                  inputs=[pose, h.link_chain, h.offset_rot, h.offset_pos, h.link_joint, h.joint_axis, h.joint_anchor],
                  outputs=[self.link_rot, self.link_pos])
        wp.launch(fk.geom_frames, dim=(n, h.geom_type.shape[0]), device=dev,
                  inputs=[self.link_rot, self.link_pos, h.geom_link, h.geom_rot, h.geom_pos],
                  outputs=[self.geom_rot, self.geom_pos])
        wp.launch(fk.points_on_links, dim=(n, h.sphere_radius.shape[0]), device=dev,
                  inputs=[self.link_rot, self.link_pos, h.sphere_link, h.sphere_center], outputs=[self.sphere_pos])
        wp.launch(energy_kernels.contact_terms, dim=(n, self.n_contact), device=dev,
                  inputs=[self.obj.mesh.id, self.link_rot, self.link_pos, contact_idx, h.cand_link, h.cand_point,
                          self.max_dist, self.obj.winding],
                  outputs=[self.contact_pos, self.contact_dist, self.force_sum, self.torque_sum, self.E_dis])
        wp.launch(energy_kernels.force_closure, dim=n, device=dev, inputs=[self.force_sum, self.torque_sum],
                  outputs=[self.E_fc])
        if self.fused_penetration:
            self._reverse_penetration_fused(tape)
        else:
            wp.launch(energy_kernels.reverse_penetration, dim=(n, self.obj.surface_points.shape[0]), device=dev,
                      inputs=[self.geom_rot, self.geom_pos, h.geom_type, h.geom_size, h.geom_bound,
                              self.obj.surface_points], outputs=[self.E_pen])
        if self.fused_penetration:
            self._sphere_penetration_fused(tape)
        else:
            wp.launch(energy_kernels.sphere_penetration, dim=(n, h.sphere_radius.shape[0]), device=dev,
                      inputs=[self.obj.mesh.id, self.sphere_pos, h.sphere_radius, self.obj.lower, self.obj.upper,
                              self.bury_reach, self.obj.winding], outputs=[self.E_pen])
        if h.sphere_pairs.shape[0] > 0:
            wp.launch(energy_kernels.self_penetration, dim=(n, h.sphere_pairs.shape[0]), device=dev,
                      inputs=[self.sphere_pos, h.sphere_radius, h.sphere_pairs], outputs=[self.E_spen])
        wp.launch(energy_kernels.joint_limits, dim=(n, h.joint_lower.shape[0]), device=dev,
                  inputs=[pose, h.joint_lower, h.joint_upper], outputs=[self.E_joints])
        if h.coupling_ratio.shape[0] > 0:
            wp.launch(energy_kernels.joint_couplings, dim=(n, h.coupling_ratio.shape[0]), device=dev,
                      inputs=[pose, h.coupling_follower, h.coupling_leader, h.coupling_ratio, h.coupling_tolerance],
                      outputs=[self.E_joints])
        w = self.weights
        wp.launch(energy_kernels.weighted_sum, dim=n, device=dev,
                  inputs=[self.E_fc, self.E_dis, self.E_pen, self.E_spen, self.E_joints,
                          w.fc, w.dis, w.pen, w.spen, w.joints], outputs=[self.energy])
        return self.energy

    def _reverse_penetration_fused(self, tape: wp.Tape | None) -> None:
        h, n, dev = self.hand, self.n_grasp, self.device
        G = h.geom_type.shape[0]
        wp.launch(energy_kernels.reverse_penetration_fused, dim=(n, G), device=dev,
                  inputs=[self.geom_rot, self.geom_pos, h.geom_type, h.geom_size, h.geom_bound,
                          self.obj.surface_points], outputs=[self.E_pen, self.pen_d_rot, self.pen_d_pos],
                  record_tape=False)  # its gradient is recorded below as a function
        if tape is not None:
            def backward():
                wp.launch(energy_kernels.reverse_penetration_adjoint, dim=(n, G), device=dev,
                          inputs=[self.E_pen.grad, self.pen_d_rot, self.pen_d_pos],
                          outputs=[self.geom_rot.grad, self.geom_pos.grad])

            tape.record_func(backward, arrays=[self.E_pen, self.geom_rot, self.geom_pos])

    def _sphere_penetration_fused(self, tape: wp.Tape | None) -> None:
        h, n, dev = self.hand, self.n_grasp, self.device
        S = h.sphere_radius.shape[0]
        wp.launch(energy_kernels.sphere_penetration_fused, dim=(n, S), device=dev,
                  inputs=[self.obj.mesh.id, self.sphere_pos, h.sphere_radius, self.obj.lower, self.obj.upper,
                          self.bury_reach, self.obj.winding], outputs=[self.E_pen, self.sphere_d_pos],
                  record_tape=False)
        if tape is not None:
            def backward():
                wp.launch(energy_kernels.sphere_penetration_adjoint, dim=(n, S), device=dev,
                          inputs=[self.E_pen.grad, self.sphere_d_pos], outputs=[self.sphere_pos.grad])

            tape.record_func(backward, arrays=[self.E_pen, self.sphere_pos])

    def terms_numpy(self) -> dict[str, np.ndarray]:
        """Every term of the last forward pass, name in ENERGY_TERMS -> (n_grasp,) (each term is the attribute of
        its name)."""
        return {t: getattr(self, t).numpy().copy() for t in ENERGY_TERMS}

    def penetration_depth(self) -> np.ndarray:
        """(n_grasp,) [m] max penetration of the last forward pass: object points in the hand, hand in the object."""
        h, n, dev = self.hand, self.n_grasp, self.device
        depth = wp.zeros(n, dtype=float, device=dev)
        wp.launch(penetration.hand_penetration_depth, dim=(n, self.obj.surface_points.shape[0]), device=dev,
                  inputs=[self.geom_rot, self.geom_pos, h.geom_type, h.geom_size, self.obj.surface_points],
                  outputs=[depth])
        wp.launch(penetration.sphere_depth, dim=(n, h.sphere_radius.shape[0]), device=dev,
                  inputs=[self.obj.mesh.id, self.sphere_pos, h.sphere_radius, self.obj.lower, self.obj.upper,
                          self.bury_reach, self.obj.winding], outputs=[depth])
        return depth.numpy()
