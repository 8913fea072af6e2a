"""The grasp energy of a batch of hand poses, with every buffer allocated once (the host side of
:mod:`dgn_warp.kernels.energy`).

``GraspEnergy.forward`` poses the hand (forward kinematics, primitive and sphere frames), finds the sampled
contacts, then launches each term of :mod:`dgn_warp.energy_terms` and sums them with their weights. Record it
inside a ``wp.Tape`` and call ``tape.backward(grads={energy.energy: ones})`` for dE/dpose. It allocates nothing, so
it can be captured in a CUDA graph.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from dgn_warp.energy_terms import DEFAULT_TERMS, EnergyTerm, check_terms
from dgn_warp.hand_arrays import HandArrays
from dgn_warp.kernels import energy as energy_kernels
from dgn_warp.kernels import contact_queries, energy_sum, fk, penetration
from dgn_warp.object_arrays import ObjectArrays


class GraspEnergy:
    """Buffers and launches for the energy of ``n_grasp`` poses with ``n_contact`` sampled contacts each.

    Shared by every term (shapes per batch): link frames (n_grasp, L), primitive frames (n_grasp, G), sphere
    centres (n_grasp, S) [m], contact positions and signed distances (n_grasp, n_contact) [m], their nearest faces
    and sides and the object's unit normals there, and the sums of the contacts' unit normals and torques
    (n_grasp,). ``values[name]`` is each term's (n_grasp,) value and ``energy`` their weighted sum.
    """

    def __init__(self, hand: HandArrays, obj: ObjectArrays, n_grasp: int, n_contact: int = 4,
                 terms: tuple[EnergyTerm, ...] = DEFAULT_TERMS, snap_contacts: bool = False):
        self.hand = hand
        self.obj = obj
        self.n_grasp = n_grasp
        self.n_contact = n_contact
        self.terms = check_terms(terms, complete=False)
        self.snap_contacts = snap_contacts
        self.device = dev = hand.device
        model = hand.model
        self.num_links, self.num_geoms, self.num_spheres = (model.num_links, len(model.geom_names),
                                                            len(model.sphere_radius))
        L, G, S = self.num_links, self.num_geoms, self.num_spheres
        z = lambda shape, dtype=float: wp.zeros(shape, dtype=dtype, device=dev, requires_grad=True)  # noqa: E731
        self.link_rot = z((n_grasp, L), wp.mat33)
        self.link_pos = z((n_grasp, L), wp.vec3)
        self.geom_rot = z((n_grasp, G), wp.mat33)
        self.geom_pos = z((n_grasp, G), wp.vec3)
        self.sphere_pos = z((n_grasp, S), wp.vec3)
        self.contact_pos = z((n_grasp, n_contact), wp.vec3)
        self.contact_dist = z((n_grasp, n_contact))
        self.contact_normal = z((n_grasp, n_contact), wp.vec3)
        self.contact_face = wp.zeros((n_grasp, n_contact), dtype=int, device=dev)  # nearest face, -1: none
        self.contact_sign = wp.zeros((n_grasp, n_contact), dtype=float, device=dev)  # [1] -1 inside, +1 outside
        self.force_sum = z(n_grasp, wp.vec3)
        self.torque_sum = z(n_grasp, wp.vec3)
        self.max_dist = 10.0 * obj.radius + 1.0  # [m] far enough that every query finds the closest point
        self.bury_reach = 0.05  # [m] hand spheres buried deeper than this are left to the reverse term
        # [m] how far beyond its radius a hand sphere's query looks, to prove a clearance that spares it the next
        # few queries (Penetration's fused kernel). Off where the sign is the winding number's: that sign can flip
        # away from the surface of an open mesh, so the distance bound that the clearance rests on does not hold.
        self.sphere_skin = 0.0 if obj.winding else 0.004
        self.surface_reach = 0.01  # [m] the surface samples' query radius: deeper, the spheres are in the object too
        # (T, n_grasp) every term's values, a row per term in the terms' order; values[name] is that term's row
        self.term_values = z((len(self.terms), n_grasp))
        self.values = {t.name: self.term_values[i] for i, t in enumerate(self.terms)}
        self.term_weights = wp.array(np.array([t.weight for t in self.terms], np.float32), dtype=float, device=dev)
        self.term_buffers = {t.name: t.buffers(self) for t in self.terms}
        self.energy = z(n_grasp)
        self.ones = wp.ones(n_grasp, dtype=float, device=dev)
        self._accumulated = (self.force_sum, self.torque_sum, self.term_values)

    def device_arrays(self):
        """Every device array this energy holds (for memory accounting)."""
        yield from (v for v in vars(self).values() if isinstance(v, wp.array))  # term_values holds values' rows
        for buffers in self.term_buffers.values():
            yield from buffers.values()

    def forward(self, pose: wp.array, contact_idx: wp.array, tape: wp.Tape | None = None) -> wp.array:
        """Energy (n_grasp,) of ``pose`` (n_grasp, 9 + J) with contacts ``contact_idx`` (n_grasp, n_contact).

        To differentiate, call it inside ``with tape:`` and pass that ``tape``: the fused penetration kernels record
        their hand-written adjoints on it (Warp has no public way to find the tape being recorded).
        """
        h, n, dev = self.hand, self.n_grasp, self.device
        for a in self._accumulated:
            a.zero_()
        wp.launch(fk.forward_kinematics, dim=(n, self.num_links), device=dev,
                  inputs=[h.link_chain, h.offset_rot, h.offset_pos, h.link_joint, h.joint_axis, h.joint_anchor, pose],
                  outputs=[self.link_rot, self.link_pos])
        wp.launch(fk.geom_frames, dim=(n, self.num_geoms), device=dev,
                  inputs=[h.geom_link, h.geom_rot, h.geom_pos, self.link_rot, self.link_pos],
                  outputs=[self.geom_rot, self.geom_pos])
        wp.launch(fk.points_on_links, dim=(n, self.num_spheres), device=dev,
                  inputs=[h.sphere_link, h.sphere_center, self.link_rot, self.link_pos], outputs=[self.sphere_pos])
        if self.snap_contacts:  # integer indices: nothing to differentiate, so kept off the tape
            wp.launch(contact_queries.snap_contacts, dim=(n, self.n_contact), device=dev, record_tape=False,
                      inputs=[self.obj.mesh.id, h.cand_point, h.cand_link, h.cand_group_start, h.cand_group_end,
                              h.cand_by_link, self.max_dist, self.obj.winding, self.link_rot, self.link_pos],
                      outputs=[contact_idx])
        # the BVH query off the tape, then the distance to the face it found on it
        wp.launch(contact_queries.closest_faces, dim=(n, self.n_contact), device=dev, record_tape=False,
                  inputs=[self.obj.mesh.id, h.cand_link, h.cand_point, self.max_dist, self.obj.winding,
                          self.link_rot, self.link_pos, contact_idx],
                  outputs=[self.contact_face, self.contact_sign])
        wp.launch(energy_kernels.contact_points, dim=(n, self.n_contact), device=dev,
                  inputs=[self.obj.points, self.obj.indices, h.cand_link, h.cand_point, self.max_dist,
                          self.link_rot, self.link_pos, contact_idx, self.contact_face, self.contact_sign],
                  outputs=[self.contact_pos, self.contact_dist, self.contact_normal, self.force_sum, self.torque_sum])
        for t in self.terms:
            t.launch(self, self.values[t.name], self.term_buffers[t.name], pose, contact_idx, tape)
        wp.launch(energy_sum.weighted_sum, dim=n, device=dev, inputs=[self.term_weights, self.term_values],
                  outputs=[self.energy], record_tape=False)  # its gradient is recorded below
        if tape is not None:
            def sum_backward():
                wp.launch(energy_sum.weighted_sum_adjoint, dim=(len(self.terms), n), device=dev,
                          inputs=[self.term_weights, self.energy.grad], outputs=[self.term_values.grad])

            tape.record_func(sum_backward, arrays=[self.energy, self.term_values])
        return self.energy

    def terms_numpy(self) -> dict[str, np.ndarray]:
        """Every term of the last forward pass, name -> (n_grasp,) copy."""
        return {name: value.numpy().copy() for name, value in self.values.items()}

    def penetration_depth(self, hand_surface: bool = False) -> np.ndarray:
        """(n_grasp,) [m] max penetration of the last forward pass: object points in the hand, and the hand's
        spheres in the object; ``hand_surface`` also the hand's collision-surface samples in the object, which see
        the rims and edges that fall between the object's points."""
        h, n, dev = self.hand, self.n_grasp, self.device
        depth = wp.zeros(n, dtype=float, device=dev)
        wp.launch(penetration.hand_penetration_depth, dim=(n, self.obj.surface_points.shape[0]), device=dev,
                  inputs=[h.geom_type, h.geom_size, self.obj.surface_points, self.geom_rot, self.geom_pos],
                  outputs=[depth])
        wp.launch(penetration.sphere_depth, dim=(n, self.num_spheres), device=dev,
                  inputs=[self.obj.mesh.id, h.sphere_radius, self.obj.sign_grid, self.obj.grid_origin,
                          self.obj.grid_cell, self.bury_reach,
                          self.obj.winding, self.sphere_pos], outputs=[depth])
        if hand_surface:
            wp.launch(penetration.surface_sample_depth, dim=(n, h.surface_link.shape[0]), device=dev,
                      inputs=[self.obj.mesh.id, h.surface_link, h.surface_point, self.obj.sign_grid,
                              self.obj.grid_origin, self.obj.grid_cell, self.surface_reach, self.obj.winding,
                              self.link_rot, self.link_pos],
                      outputs=[depth])
        return depth.numpy()
