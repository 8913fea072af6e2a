"""The terms of the grasp energy, one class each (modelled on Newton's IK objectives): E = sum_t weight_t * E_t.
The module runs over 300 lines because the five terms are one concept, the energy's weighted sum in one fixed
order (``DEFAULT_TERMS``), and are read together; each class is short.

A term knows its name (the key in ``GraspSet.terms`` and the stage attribute ``dgn:<name>``), its unit, its weight,
its filter threshold (``filter_max``: grasps above it fail the filter; None: the filter ignores it), the device
buffers it needs besides its (n_grasp,) value, and the kernels that accumulate that value. The terms read what
:class:`~dgn_warp.grasp_energy.GraspEnergy` computes once per pass for all of them: link, primitive and sphere
frames, and the sampled contacts (positions, signed distances, sums of normals and torques).

Terms are frozen configuration (they sit in :class:`~dgn_warp.config.SynthesisConfig`'s ``terms``); buffers
belong to the GraspEnergy that allocates them, one set per batch. ``ENERGY_TERMS`` is the one list of term names,
in the order of the weighted sum (which fixes the float rounding of E, so results depend on it).

Adding a term: one subclass here (``name``, ``unit``, defaults for ``weight`` and ``filter_max``, ``launch`` and,
if it needs scratch arrays, ``buffers``), its entry in ``DEFAULT_TERMS``, and its test (tests/test_energy.py checks
every term's tape gradient against finite differences). The stage schema, the reference format, the filter and
the reports pick it up from ``ENERGY_TERMS`` and ``DEFAULT_TERMS``.

Warp is imported inside the methods: ``dgn_warp.grasps`` (and so the stage reader) imports this module for the
term names and must stay light.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

STANDARD_GRAVITY = 9.8  # [m/s^2] the validator's (ValidationConfig.gravity), for ForceClosure.push_force's weight
DEFAULT_FC_FRICTION = 0.5  # [1] ForceClosure.friction's default, and dgn-warp synth / dataset's --fc-friction's


@dataclasses.dataclass(frozen=True, kw_only=True)
class EnergyTerm:
    """One term of the grasp energy. Subclasses set ``name``, ``unit`` and the defaults of the two fields."""

    name: ClassVar[str]  # key in GraspSet.terms, stage attribute dgn:<name>
    unit: ClassVar[str]  # of its value and of filter_max
    weight: float  # its weight in the total energy (E's units per term unit)
    filter_max: float | None = None  # [unit] grasps whose value is larger fail the filter; None: not filtered

    def buffers(self, energy) -> dict:
        """Device arrays (besides the (n_grasp,) value) this term needs, allocated once per GraspEnergy."""
        return {}

    def launch(self, energy, value, buffers: dict, pose, contact_idx, tape) -> None:
        """Accumulate the term of every grasp into ``value`` (n_grasp,), zeroed before; ``pose`` (n_grasp, D),
        ``contact_idx`` (n_grasp, n_contact); ``tape`` is the wp.Tape being recorded, or None."""
        raise NotImplementedError


@dataclasses.dataclass(frozen=True, kw_only=True)
class ForceClosure(EnergyTerm):
    """E_fc = ||sum_i w_i n_i||^2 + ||sum_i w_i x_i x n_i||^2 / r^2 over the sampled contacts, x_i in the object
    frame [m], n_i the object's unit normals: 0 is a perfect force closure. Filter: measured on the mug and
    bottle, grasps above 0.1 pass strict validation about half as often as those below 0.02.

    ``force_ratio``: None gives every contact the unit force, w_i = 1, as the reference (DexGraspNet); a value R
    lets each contact push with any magnitude in [1, R] and takes the magnitudes that minimize E_fc (a few
    projected-gradient steps per evaluation, ``kernels.contact_forces``; the gradient holds them fixed, which is
    exact at the minimum). Unit forces cancel only where the contacts split evenly between opposing faces, so on
    a thin plate the natural grasp (the thumb above, two or three fingers below) scores 4 or more, and the optimizer
    settles instead for the same candidate drawn twice on each side: a 2-point pinch that scores 0 and falls out in
    simulation (benchmarks/RESULTS.md). With R = 3 that thumb-against-three-fingers grasp scores 0.

    ``torque_radius``: r is the object's radius (``ObjectArrays.radius``), so the torque part is dimensionless and
    weighs the same on every object size; False: r = 1 m, as the reference (which sums x_i x n_i in metres and so,
    on a 10 cm object, weighs torques ~100x less than forces).

    ``friction``: a Coulomb coefficient mu adds to the value above how well the contacts hold the object in the
    validator's test: for each of the 6 gravity directions d (+-x, +-y, +-z of the object frame) a load ``load`` d
    acts at the object's centre of mass c, and the contacts push with forces f_i in their friction cones, pushes
    capped at 1 (``kernels.contact_forces.gravity_resisting_forces``, a projected-gradient solve per evaluation):
    sum_d min_f |sum_i f_i + load d|^2 + |s sum_i (x_i - c) x f_i|^2, 0 when every direction is held, up to
    6 load^2 when none is. It sees where the centre of mass lies (a pinch beside it cannot stop the object
    turning) and that friction lets contacts oppose at an angle. It is added to the cancelling of normals, not
    put in its place: the validator closes the hand by pressing every touching link about equally far in, and
    only contacts whose normals cancel are in balance under equal pushes (on its own, the gravity form kept
    bottle grasps of which 8 % held, against 61 %: benchmarks/RESULTS.md). The gradient holds each contact's push
    and friction force fixed, its direction turning with the normal. Here s is always 1 / the object's radius
    (``torque_radius`` is for the cancelling part): a load's torque about c matters as much as its force on
    every object size.

    On by default at friction 0.5 (``DEFAULT_FC_FRICTION``; None, ``--fc-friction off``, is the reference's E_fc).
    At the bar's setting on every built-in hand (benchmarks/RESULTS.md, "The bar at `7e27d74`") more of the kept
    grasps hold (74 % against 65 %) and fewer are kept; on CUDA, at 4096 ShadowHand grasps, 82 % of the mug's kept
    grasps hold against 70 % and 61 % of the bottle's against 47 %, for as many strictly validated grasps per second
    end to end ("GPU session, 2026-12-22 (twentieth session)"). The step takes 1.4-1.6x as long on the CPU and
    1.3x on CUDA. ``min_thickness``: an object thinner than this (``ObjectArrays.thickness``, its smallest extent
    along its principal axes) gets no gravity part: there it costs more strictly validated grasps than its
    higher hold rate wins back (of 1024 CUDA grasps the 3 mm plate's fall from 82 to 36, the 2.5 cm bowl's from
    64 to 22, the 1.5 cm flat box's from 249 to 185); 3 cm lies between the thickest shape that loses (the bowl)
    and the thinnest measured that does not (the 6.9 cm box, 16 of 64 either way). ``push_force`` [N] (None: off)
    makes the load the object's weight (``density`` x its volume x 9.8 m/s^2) against a contact's largest push of
    that many newtons, instead of ``load`` pushes whatever it weighs (``push_cap``)."""

    name: ClassVar[str] = "E_fc"
    unit: ClassVar[str] = "1"
    weight: float = 1.0
    filter_max: float | None = 0.2
    torque_radius: bool = False
    force_ratio: float | None = None
    force_iterations: int = 32  # projected-gradient steps of the force magnitudes (with force_ratio)
    friction: float | None = DEFAULT_FC_FRICTION  # [1] Coulomb coefficient of the added gravity-load part (None: off)
    load: float = 0.5  # [1] the gravity load of the friction form, in units of one contact's largest push
    load_iterations: int = 64  # accelerated projected-gradient steps of the friction form's forces
    min_thickness: float = 0.03  # [m] objects thinner than this (ObjectArrays.thickness) get no gravity-load part
    push_force: float | None = None  # [N] the friction form's largest push of one contact, against the weight
    density: float = 500.0  # [kg/m^3] the object's, for its weight under push_force (ValidationConfig.density's)

    def __post_init__(self):
        if self.force_ratio is not None and not (self.force_ratio >= 1.0):
            raise ValueError(f"ForceClosure.force_ratio must be >= 1 or None, got {self.force_ratio}")
        if not self.force_iterations >= 1:
            raise ValueError(f"ForceClosure.force_iterations must be >= 1, got {self.force_iterations}")
        if self.friction is not None and not (self.friction >= 0.0):
            raise ValueError(f"ForceClosure.friction must be >= 0 or None, got {self.friction}")
        if not self.load_iterations >= 1:
            raise ValueError(f"ForceClosure.load_iterations must be >= 1, got {self.load_iterations}")
        if not (self.load > 0.0):
            raise ValueError(f"ForceClosure.load must be > 0, got {self.load}")
        if self.push_force is not None and not (0.0 < self.push_force < float("inf")):
            raise ValueError(f"ForceClosure.push_force must be a positive number of newtons or None, "
                             f"got {self.push_force}")
        if not (0.0 < self.density < float("inf")):
            raise ValueError(f"ForceClosure.density must be > 0, got {self.density}")
        if not (0.0 <= self.min_thickness < float("inf")):
            raise ValueError(f"ForceClosure.min_thickness must be >= 0 m, got {self.min_thickness}")

    def gravity_applies(self, obj) -> bool:
        """Whether the gravity-load part is added on this object (``ObjectArrays``): the form is on (``friction``)
        and the object is at least ``min_thickness`` thick (``obj.thickness``, measured only when the form is on)."""
        return self.friction is not None and obj.thickness >= self.min_thickness

    def push_cap(self, obj) -> float:
        """[1] one contact's largest push in the friction form, in the units in which the load is ``load``: 1
        without ``push_force``; with it, ``load`` x push_force / (the object's weight, density x volume x
        9.8 m/s^2), so that the load stands for the weight and the cap for what a finger pushes (1 for a mesh
        that encloses no volume)."""
        if self.push_force is None or obj.volume is None:
            return 1.0
        return self.load * self.push_force / (self.density * obj.volume * STANDARD_GRAVITY)

    def buffers(self, energy) -> dict:
        import warp as wp

        n, c, dev = energy.n_grasp, energy.n_contact, energy.device
        gravity = {}
        if self.gravity_applies(energy.obj):
            gravity = {"push": wp.zeros((n, 6, c), dtype=float, device=dev),  # [1] per load direction
                       "tangent": wp.zeros((n, 6, c), dtype=wp.vec3, device=dev),  # [1]
                       "lookahead": wp.zeros((n, 6, c), dtype=wp.vec3, device=dev),  # [1] the solve's scratch
                       "load_force": wp.zeros((n, 6), dtype=wp.vec3, device=dev, requires_grad=True),
                       "load_torque": wp.zeros((n, 6), dtype=wp.vec3, device=dev, requires_grad=True)}
        if self.force_ratio is None:
            return gravity
        return {**gravity, "magnitude": wp.zeros((n, c), dtype=float, device=dev),  # [1] best force magnitudes
                "force_sum": wp.zeros(n, dtype=wp.vec3, device=dev, requires_grad=True),  # sum w_i n_i
                "torque_sum": wp.zeros(n, dtype=wp.vec3, device=dev, requires_grad=True)}  # [m] sum w_i x_i x n_i

    def launch(self, energy, value, buffers, pose, contact_idx, tape) -> None:
        import warp as wp

        from dgn_warp.kernels import contact_forces
        from dgn_warp.kernels import energy as energy_kernels

        e, dev = energy, energy.device
        torque_scale = 1.0 / e.obj.radius if self.torque_radius else 1.0
        force_sum, torque_sum = e.force_sum, e.torque_sum
        if self.force_ratio is not None:
            magnitude, force_sum, torque_sum = buffers["magnitude"], buffers["force_sum"], buffers["torque_sum"]
            force_sum.zero_()
            torque_sum.zero_()
            wp.launch(contact_forces.best_force_magnitudes, dim=e.n_grasp, device=dev,
                      inputs=[torque_scale, float(self.force_ratio), int(self.force_iterations), e.contact_pos,
                              e.contact_normal], outputs=[magnitude], record_tape=False)
            wp.launch(energy_kernels.weighted_wrench_sums, dim=(e.n_grasp, e.n_contact), device=dev,
                      inputs=[magnitude, e.contact_pos, e.contact_normal], outputs=[force_sum, torque_sum])
        wp.launch(energy_kernels.force_closure, dim=e.n_grasp, device=dev,
                  inputs=[torque_scale, force_sum, torque_sum], outputs=[value])
        if self.gravity_applies(e.obj):
            self._launch_gravity(e, value, buffers, 1.0 / e.obj.radius)

    def _launch_gravity(self, e, value, buffers, torque_scale) -> None:
        import warp as wp

        from dgn_warp.kernels import contact_forces
        from dgn_warp.kernels import energy as energy_kernels

        dev, com = e.device, wp.vec3(*e.obj.center_of_mass.tolist())
        wp.launch(contact_forces.gravity_resisting_forces, dim=(e.n_grasp, 6), device=dev, record_tape=False,
                  inputs=[torque_scale, float(self.friction), self.push_cap(e.obj), float(self.load), com,
                          int(self.load_iterations),
                          e.contact_pos, e.contact_normal],
                  outputs=[buffers["push"], buffers["tangent"], buffers["lookahead"]])
        buffers["load_force"].zero_()
        buffers["load_torque"].zero_()
        wp.launch(energy_kernels.resisting_wrench_sums, dim=(e.n_grasp, 6, e.n_contact), device=dev,
                  inputs=[torque_scale, com, buffers["push"], buffers["tangent"], e.contact_pos, e.contact_normal],
                  outputs=[buffers["load_force"], buffers["load_torque"]])
        wp.launch(energy_kernels.gravity_residual, dim=(e.n_grasp, 6), device=dev,
                  inputs=[float(self.load), buffers["load_force"], buffers["load_torque"]], outputs=[value])


@dataclasses.dataclass(frozen=True, kw_only=True)
class ContactDistance(EnergyTerm):
    """E_dis = sum_i |d(x_i)|, the contacts' distances to the object surface [m]. Not filtered here: the filter
    bounds the largest single distance instead (FilterConfig.max_contact_distance)."""

    name: ClassVar[str] = "E_dis"
    unit: ClassVar[str] = "m"
    weight: float = 100.0

    def launch(self, energy, value, buffers, pose, contact_idx, tape) -> None:
        import warp as wp

        from dgn_warp.kernels import energy as energy_kernels

        wp.launch(energy_kernels.contact_distance, dim=(energy.n_grasp, energy.n_contact), device=energy.device,
                  inputs=[energy.contact_dist], outputs=[value])


@dataclasses.dataclass(frozen=True, kw_only=True)
class Penetration(EnergyTerm):
    """E_pen = the summed depth of the object's surface samples inside the hand's primitives, plus the depth of
    the hand's spheres inside the object (which catches a palm buried deeper than any surface point) [m]. Not
    filtered here: the filter bounds the deepest point instead (FilterConfig.max_penetration).

    ``fused``: value and gradient in one pass, the gradient applied by a function recorded on the tape (no replay
    of the point loops or mesh queries); False runs the plain kernels and lets the tape differentiate them (the
    two agree, tests/test_energy.py).

    ``point_area`` [m^2] makes the object-points part an area integral: each point's depth counts
    (object area / points) / point_area, so a given penetration costs the same on every object size. None: the
    reference's plain sum of a fixed number of points, under which the same penetration costs more the smaller
    the object's surface (2000 points: 43x more on a 5 mm rod than on the mug, benchmarks/RESULTS.md).

    ``surface_weight`` > 0 adds the depths of the hand's collision-surface samples inside the object
    (``HandArrays.surface_point``, 3 mm apart, the samples ``FilterConfig.hand_surface_samples`` measures), each
    counting ``surface_weight``: the optimizer then sees the rims and edges that press into a link between the
    object's points, which that measure rejects. Its gradient is always the fused kernel's. 0: the reference's E_pen."""

    name: ClassVar[str] = "E_pen"
    unit: ClassVar[str] = "m"
    weight: float = 100.0
    fused: bool = True
    point_area: float | None = None
    surface_weight: float = 0.0

    def __post_init__(self):
        if self.point_area is not None and not (0.0 < self.point_area < float("inf")):
            raise ValueError(f"Penetration.point_area must be a positive area [m^2] or None, got {self.point_area}")
        if not (0.0 <= self.surface_weight < float("inf")):
            raise ValueError(f"Penetration.surface_weight must be >= 0, got {self.surface_weight}")

    def point_weight(self, obj) -> float:
        """[1] What one object point's depth counts in E_pen on ``obj`` (ObjectArrays)."""
        if self.point_area is None:
            return 1.0
        return obj.area / obj.surface_points.shape[0] / self.point_area

    def buffers(self, energy) -> dict:
        import warp as wp

        n, G, S, L, dev = energy.n_grasp, energy.num_geoms, energy.num_spheres, energy.num_links, energy.device
        out = {}
        if self.surface_weight > 0:
            out = {"link_d_rot": wp.zeros((n, L), dtype=wp.mat33, device=dev),  # dE_pen(surface) / d link rotation
                   "link_d_pos": wp.zeros((n, L), dtype=wp.vec3, device=dev)}  # dE_pen(surface) / d link position
        if not self.fused:
            return out
        return {**out, "d_rot": wp.zeros((n, G), dtype=wp.mat33, device=dev),  # dE_pen / d primitive rotation
                "d_pos": wp.zeros((n, G), dtype=wp.vec3, device=dev),  # dE_pen / d primitive position [1]
                "sphere_d_pos": wp.zeros((n, S), dtype=wp.vec3, device=dev),  # dE_pen / d sphere centre [1]
                # each sphere's last proved clearance of the object and where (sphere_penetration_fused)
                "sphere_clear_pos": wp.zeros((n, S), dtype=wp.vec3, device=dev),  # [m]
                "sphere_clear_dist": wp.full((n, S), -1.0, dtype=float, device=dev)}  # [m], < 0: none

    def launch(self, energy, value, buffers, pose, contact_idx, tape) -> None:
        import warp as wp

        from dgn_warp.kernels import energy as energy_kernels
        from dgn_warp.kernels import penetration as penetration_kernels

        e, h, obj = energy, energy.hand, energy.obj
        n, G, S, dev = e.n_grasp, e.num_geoms, e.num_spheres, e.device
        if self.surface_weight > 0:
            self._launch_surface(e, value, buffers, tape)
        if not self.fused:
            wp.launch(energy_kernels.reverse_penetration, dim=(n, obj.surface_points.shape[0]), device=dev,
                      inputs=[h.geom_type, h.geom_size, h.geom_bound, obj.surface_points, self.point_weight(obj),
                              e.geom_rot, e.geom_pos],
                      outputs=[value])
            wp.launch(energy_kernels.sphere_penetration, dim=(n, S), device=dev,
                      inputs=[obj.mesh.id, h.sphere_radius, obj.sign_grid, obj.grid_origin, obj.grid_cell,
                              e.bury_reach, obj.winding,
                              e.sphere_pos], outputs=[value])
            return
        d_rot, d_pos, sphere_d_pos = buffers["d_rot"], buffers["d_pos"], buffers["sphere_d_pos"]
        wp.launch(penetration_kernels.reverse_penetration_fused, dim=(n, G), device=dev,
                  inputs=[h.geom_type, h.geom_size, h.geom_bound, obj.surface_points, obj.point_bvh.id,
                          self.point_weight(obj),
                          e.geom_rot, e.geom_pos],
                  outputs=[value, d_rot, d_pos], record_tape=False)  # its gradient is recorded below
        if tape is not None:
            def reverse_backward():
                wp.launch(penetration_kernels.frame_adjoint, dim=(n, G), device=dev,
                          inputs=[value.grad, d_rot, d_pos], outputs=[e.geom_rot.grad, e.geom_pos.grad])

            tape.record_func(reverse_backward, arrays=[value, e.geom_rot, e.geom_pos])
        wp.launch(penetration_kernels.sphere_penetration_fused, dim=(n, S), device=dev,
                  inputs=[obj.mesh.id, h.sphere_radius, obj.sign_grid, obj.grid_origin, obj.grid_cell,
                          e.bury_reach, obj.winding, e.sphere_skin,
                          e.sphere_pos],
                  outputs=[value, sphere_d_pos, buffers["sphere_clear_pos"], buffers["sphere_clear_dist"]],
                  record_tape=False)
        if tape is not None:
            def sphere_backward():
                wp.launch(penetration_kernels.sphere_penetration_adjoint, dim=(n, S), device=dev,
                          inputs=[value.grad, sphere_d_pos], outputs=[e.sphere_pos.grad])

            tape.record_func(sphere_backward, arrays=[value, e.sphere_pos])

    def _launch_surface(self, e, value, buffers, tape) -> None:
        import warp as wp

        from dgn_warp.kernels import penetration as penetration_kernels

        h, obj, n, dev = e.hand, e.obj, e.n_grasp, e.device
        d_rot, d_pos = buffers["link_d_rot"], buffers["link_d_pos"]
        d_rot.zero_()
        d_pos.zero_()
        wp.launch(penetration_kernels.surface_penetration_fused, dim=(n, h.surface_link.shape[0]), device=dev,
                  inputs=[obj.mesh.id, h.surface_link, h.surface_point, obj.sign_grid, obj.grid_origin,
                          obj.grid_cell, e.surface_reach, obj.winding, float(self.surface_weight), e.link_rot,
                          e.link_pos],
                  outputs=[value, d_rot, d_pos], record_tape=False)  # its gradient is recorded below
        if tape is not None:
            def surface_backward():
                wp.launch(penetration_kernels.frame_adjoint, dim=(n, e.num_links), device=dev,
                          inputs=[value.grad, d_rot, d_pos], outputs=[e.link_rot.grad, e.link_pos.grad])

            tape.record_func(surface_backward, arrays=[value, e.link_rot, e.link_pos])


@dataclasses.dataclass(frozen=True, kw_only=True)
class SelfPenetration(EnergyTerm):
    """E_spen = sum over the hand's sphere pairs of max(r_a + r_b - |c_a - c_b|, 0) [m].

    ``fused``: value and gradient in one pass per (grasp, sphere), the gradient applied by a function recorded on
    the tape; False launches one thread per (grasp, pair) and lets the tape differentiate it (the two agree,
    tests/test_energy.py). The fused form is the faster: ~4000 pairs per grasp on the ShadowHand, whose autodiff
    replay was a quarter of a CPU step (benchmarks/RESULTS.md)."""

    name: ClassVar[str] = "E_spen"
    unit: ClassVar[str] = "m"
    weight: float = 10.0
    filter_max: float | None = 0.005
    fused: bool = True

    def buffers(self, energy) -> dict:
        import warp as wp

        if not self.fused:
            return {}
        # dE_spen / d sphere centre [1]
        return {"d_pos": wp.zeros((energy.n_grasp, energy.num_spheres), dtype=wp.vec3, device=energy.device)}

    def launch(self, energy, value, buffers, pose, contact_idx, tape) -> None:
        import warp as wp

        from dgn_warp.kernels import energy as energy_kernels
        from dgn_warp.kernels import penetration as penetration_kernels
        from dgn_warp.kernels import self_penetration as self_penetration_kernels

        e, h, n, dev = energy, energy.hand, energy.n_grasp, energy.device
        if h.sphere_pairs.shape[0] == 0:
            return
        if not self.fused:
            wp.launch(energy_kernels.self_penetration, dim=(n, h.sphere_pairs.shape[0]), device=dev,
                      inputs=[h.sphere_radius, h.sphere_pairs, e.sphere_pos], outputs=[value])
            return
        d_pos = buffers["d_pos"]
        wp.launch(self_penetration_kernels.self_penetration_fused, dim=(n, e.num_spheres), device=dev,
                  inputs=[h.sphere_radius, h.sphere_partner_start, h.sphere_partner, h.sphere_group_start,
                          h.sphere_group_end, h.sphere_group_rep, h.sphere_group_radius, e.sphere_pos],
                  outputs=[value, d_pos], record_tape=False)  # its gradient is recorded below
        if tape is not None:
            def self_backward():
                wp.launch(penetration_kernels.sphere_penetration_adjoint, dim=(n, e.num_spheres), device=dev,
                          inputs=[value.grad, d_pos], outputs=[e.sphere_pos.grad])

            tape.record_func(self_backward, arrays=[value, e.sphere_pos])


@dataclasses.dataclass(frozen=True, kw_only=True)
class JointLimits(EnergyTerm):
    """E_joints = the summed joint-limit violations plus the tendon-coupling violations beyond their tolerance
    [rad]."""

    name: ClassVar[str] = "E_joints"
    unit: ClassVar[str] = "rad"
    weight: float = 1.0
    filter_max: float | None = 0.02

    def launch(self, energy, value, buffers, pose, contact_idx, tape) -> None:
        import warp as wp

        from dgn_warp.kernels import energy as energy_kernels

        h, n, dev = energy.hand, energy.n_grasp, energy.device
        wp.launch(energy_kernels.joint_limits, dim=(n, h.joint_lower.shape[0]), device=dev,
                  inputs=[h.joint_lower, h.joint_upper, pose], outputs=[value])
        if h.coupling_ratio.shape[0] > 0:
            wp.launch(energy_kernels.joint_couplings, dim=(n, h.coupling_ratio.shape[0]), device=dev,
                      inputs=[h.coupling_follower, h.coupling_leader, h.coupling_ratio, h.coupling_tolerance, pose],
                      outputs=[value])


# The paper's energy (weights from DexGraspNet), in the order of the weighted sum.
DEFAULT_TERMS: tuple[EnergyTerm, ...] = (ForceClosure(), ContactDistance(), Penetration(), SelfPenetration(),
                                         JointLimits())
ENERGY_TERMS: tuple[str, ...] = tuple(t.name for t in DEFAULT_TERMS)  # GraspSet.terms keys, stage attributes


def check_terms(terms, *, complete: bool = True) -> tuple[EnergyTerm, ...]:
    """``terms`` as a tuple of EnergyTerms with distinct names, non-negative weights and thresholds; ValueError
    otherwise. ``complete``: also require exactly the names in ENERGY_TERMS, as a GraspSet and a stage carry
    (SynthesisConfig asks for that; a GraspEnergy on its own takes any terms)."""
    terms = tuple(terms)
    names = [getattr(t, "name", None) for t in terms]
    if not all(isinstance(t, EnergyTerm) for t in terms) or len(set(names)) != len(names):
        raise ValueError(f"energy terms must be EnergyTerms with distinct names; got {names}")
    if complete and sorted(names) != sorted(ENERGY_TERMS):
        raise ValueError(f"energy terms must be one each of {', '.join(ENERGY_TERMS)}; got {names}")
    for t in terms:
        if not (t.weight >= 0.0) or (t.filter_max is not None and not (t.filter_max >= 0.0)):
            raise ValueError(f"energy term {t.name}: weight and filter_max must be non-negative, got {t}")
    return terms
