"""One Newton model of ``W`` identical validation worlds and its solver, run batch after batch.

:class:`WorldRunner` takes grasps in the object frame, computes their pre-squeeze targets (step 2 of the protocol
in :mod:`dgn_warp.validation`), lays out one world per (grasp, gravity direction) and steps them: the settle
phase, then the object's weight along each direction. It measures how far the object moved and turned and whether
it still touches the hand. The protocol around it (which grasps, the penetration gate, the criteria) is
:class:`dgn_warp.pipeline.validator.Validator`; the model itself is built by :mod:`dgn_warp.validation_scene`.
"""

from __future__ import annotations

import dataclasses
import logging

import numpy as np
import warp as wp

from dgn_warp.hands import HandModel
from dgn_warp.hands.kinematics import link_transforms, matrix_to_quat
from dgn_warp.kernels import validation as validation_kernels
from dgn_warp.kernels.object_sdf import object_sdf_points
from dgn_warp.object_arrays import ObjectArrays
from dgn_warp.validation import ValidationConfig, ValidationSolver
from dgn_warp.sampling import hand_surface_samples
from dgn_warp.validation_scene import build_model, presqueeze_targets_batched

log = logging.getLogger(__name__)

# The 6 gravity directions, in the object (grasp world) frame, in this order.
GRAVITY_DIRECTIONS = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], np.float64)


@dataclasses.dataclass
class RunResult:
    """Per grasp (N) and gravity direction (6)."""

    displacement: np.ndarray  # (N, 6) [m]
    rotation: np.ndarray  # (N, 6) [deg]
    distance: np.ndarray  # (N, 6) [m] smallest hand-object distance at the end
    targets: np.ndarray  # (N, J) [rad] the pre-squeezed PD targets


class WorldRunner:
    """A Newton model of ``W`` identical worlds with its solver, reused for every batch of (grasp, direction).

    ``obj`` is the object on the device (its mesh answers the pre-squeeze and touch queries), ``parts`` its convex
    collision parts: (vertices (K, 3) [m], faces (M, 3)) each.
    """

    def __init__(self, hand: HandModel, obj: ObjectArrays, parts, config: ValidationConfig, *,
                 kind: ValidationSolver, world_count: int):
        import newton

        self.hand, self.config, self.obj = hand, config, obj
        self.device = device = obj.device
        self.kind, self.world_count = kind, (1 if kind is ValidationSolver.MUJOCO_CPU else int(world_count))
        # hand surface samples: pre-squeeze and the end-of-run contact check
        self.s_link, self.s_point, _ = hand_surface_samples(hand, config.sample_spacing)

        model, layout = build_model(hand, parts, config.scene_params(), self.world_count, device=device)
        self.model, self.layout = model, layout
        W = self.world_count
        self.sample_body = wp.array(layout.hand_link_body[self.s_link].astype(np.int32), dtype=int, device=device)
        self.sample_point = wp.array(self.s_point.astype(np.float32), dtype=wp.vec3, device=device)
        self.com = wp.vec3(*model.body_com.numpy()[layout.object_body].tolist())
        self.state_0, self.state_1 = model.state(), model.state()
        self.control = model.control()
        self.contacts = None
        self.pipeline = None
        if self.kind in (ValidationSolver.MUJOCO_CPU, ValidationSolver.MUJOCO_WARP):
            cpu = self.kind is ValidationSolver.MUJOCO_CPU
            self.solver = newton.solvers.SolverMuJoCo(
                model, use_mujoco_cpu=cpu, solver="newton", integrator="implicitfast", cone=config.mujoco_cone,
                impratio=config.mujoco_impratio, iterations=config.mujoco_iterations,
                ls_iterations=config.mujoco_ls_iterations,
                nconmax=None if cpu else 128, njmax=None if cpu else 600, kinematic_switchable_roots=False)
        else:
            self.solver = newton.solvers.SolverXPBD(model, iterations=config.xpbd_iterations)
            self.pipeline = newton.CollisionPipeline(model)
            self.contacts = self.pipeline.contacts()
        self.q_template = model.joint_q.numpy().reshape(W, -1).copy()
        self.target_template = model.joint_target_q.numpy().reshape(W, -1).copy()
        self.force = wp.zeros(W, dtype=wp.vec3, device=device)
        self.target_start = wp.zeros(model.joint_coord_count, dtype=float, device=device)
        self.target_end = wp.zeros(model.joint_coord_count, dtype=float, device=device)
        self.target_pre = wp.zeros(model.joint_coord_count, dtype=float, device=device)
        self.initial_q = wp.zeros(W, dtype=wp.transform, device=device)
        self.initial_coords = wp.zeros((W, 7), dtype=float, device=device)  # the object's free-joint coordinates
        self.displacement = wp.zeros(W, dtype=float, device=device)
        self.rotation = wp.zeros(W, dtype=float, device=device)
        self.distance = wp.zeros(W, dtype=float, device=device)
        self._graph = None  # CUDA graph of the simulation loop: None until captured, False if capture failed
        self._final_state = None

    def chunks(self, idx: np.ndarray):
        """``idx`` in chunks that fill one batch of worlds (6 directions per grasp)."""
        per = max(self.world_count // 6, 1)
        for s in range(0, len(idx), per):
            yield idx[s:s + per]

    # -- per-grasp host work

    def presqueeze(self, R_root: np.ndarray, t_root: np.ndarray, joints: np.ndarray):
        """(N, J) squeeze PD targets (see the module docstring, step 2), and the (N, J) pregrasp joints where
        ``pregrasp_distance`` > 0 (else None)."""
        hand, N, P = self.hand, len(joints), len(self.s_link)
        R, p = link_transforms(hand, joints)  # (N, L, 3, 3), (N, L, 3)
        pts_palm = np.einsum("gpij,pj->gpi", R[:, self.s_link], self.s_point) + p[:, self.s_link]
        pts_obj = np.einsum("gij,gpj->gpi", R_root, pts_palm) + t_root[:, None, :]
        q = wp.array(pts_obj.reshape(-1, 3).astype(np.float32), dtype=wp.vec3, device=self.device)
        dist = wp.zeros(N * P, dtype=float, device=self.device)
        nrm = wp.zeros(N * P, dtype=wp.vec3, device=self.device)
        far = self.config.contact_threshold + 0.01
        wp.launch(object_sdf_points, dim=N * P, inputs=[self.obj.mesh.id, far, self.obj.winding, q],
                  outputs=[dist, nrm], device=self.device)
        dist = dist.numpy().reshape(N, P)
        nrm = nrm.numpy().reshape(N, P, 3)
        # per link, the closest of its samples in each grasp; the link touches when that one is within the threshold
        links = np.unique(self.s_link)
        ar = np.arange(N)
        closest = np.stack([np.flatnonzero(self.s_link == link)[np.argmin(dist[:, self.s_link == link], axis=1)]
                            for link in links], 1)  # (N, C) sample indices
        touching = dist[ar[:, None], closest] <= self.config.contact_threshold
        points = self.s_point[closest]  # (N, C, 3) link frame
        normals = np.einsum("gji,gcj->gci", R_root, nrm[ar[:, None], closest])  # object frame -> palm frame
        squeeze = presqueeze_targets_batched(hand, joints, touching, links, points, normals, self.config.squeeze_depth)
        if self.config.pregrasp_distance <= 0:
            return squeeze, None
        # the pregrasp: the same contacting links, backed off along the normal (a negative squeeze)
        return squeeze, presqueeze_targets_batched(hand, joints, touching, links, points, normals,
                                                   -self.config.pregrasp_distance)

    def run(self, R_root: np.ndarray, t_root: np.ndarray, joints: np.ndarray) -> RunResult:
        """Simulate N grasps (palm rotation (N, 3, 3) and position (N, 3) in the object frame, joints (N, J))."""
        N = len(joints)
        targets, pregrasp = self.presqueeze(R_root, t_root, joints)
        # world layout: the object at the inverse root pose, gravity in the palm frame
        R_obj = np.transpose(R_root, (0, 2, 1))
        p_obj = -np.einsum("gij,gj->gi", R_obj, t_root)
        quat_obj = matrix_to_quat(R_obj)  # xyzw
        grav = self.config.gravity * np.einsum("gji,dj->gdi", R_root, GRAVITY_DIRECTIONS)  # R_root^T g_d
        gi_all = np.repeat(np.arange(N), 6)  # world order: grasp-major, then the 6 directions
        di_all = np.tile(np.arange(6), N)
        flat = np.full((3, N * 6), np.inf)  # displacement, rotation, distance per (grasp, direction)
        W = self.world_count
        for s in range(0, N * 6, W):
            n = min(W, N * 6 - s)
            pad = np.full(W - n, s + n - 1)  # pad: repeat the last world, ignore it
            sel = np.concatenate([np.arange(s, s + n), pad])
            gi, di = gi_all[sel], di_all[sel]
            res = self._simulate(p_obj[gi], quat_obj[gi], joints[gi], targets[gi], grav[gi, di],
                                 None if pregrasp is None else pregrasp[gi])
            for k in range(3):
                flat[k, s:s + n] = res[k][:n]
        disp, rot, dist = (f.reshape(N, 6) for f in flat)
        return RunResult(displacement=disp, rotation=rot, distance=dist, targets=targets)

    # -- the simulation of one batch of worlds

    def _simulate(self, p_obj, quat_obj, joints, targets, gravity, pregrasp=None):
        import newton

        lay, cfg, model, W = self.layout, self.config, self.model, self.world_count
        mass = lay.object_mass
        q = self.q_template.copy()
        q[:, lay.hand_joint_coord] = np.clip(joints, self.hand.joint_lower, self.hand.joint_upper)
        if pregrasp is not None:  # start opened; the targets close pregrasp -> grasp -> squeeze
            tq_pre = self.target_template.copy()
            tq_pre[:, lay.hand_joint_coord] = np.clip(pregrasp, self.hand.joint_lower, self.hand.joint_upper)
            self.target_pre.assign(tq_pre.reshape(-1).astype(np.float32))
        q[:, lay.object_coord:lay.object_coord + 3] = p_obj
        q[:, lay.object_coord + 3:lay.object_coord + 7] = quat_obj
        tq = self.target_template.copy()
        tq[:, lay.hand_joint_coord] = targets
        tq0 = self.target_template.copy()
        tq0[:, lay.hand_joint_coord] = q[:, lay.hand_joint_coord]
        self.target_start.assign(tq0.reshape(-1).astype(np.float32))
        self.target_end.assign(tq.reshape(-1).astype(np.float32))
        if pregrasp is not None:
            q[:, lay.hand_joint_coord] = tq_pre[:, lay.hand_joint_coord]
        else:  # no pregrasp: a pregrasp ramp (if any) holds the grasp
            self.target_pre.assign(tq0.reshape(-1).astype(np.float32))
        s0, s1 = self.state_0, self.state_1
        s0.joint_q.assign(q.reshape(-1).astype(np.float32))
        s0.joint_qd.zero_()
        newton.eval_fk(model, s0.joint_q, s0.joint_qd, s0)
        wp.copy(s1.joint_q, s0.joint_q)
        s1.joint_qd.zero_()
        wp.copy(s1.body_q, s0.body_q)
        s1.body_qd.zero_()
        self.force.assign((gravity * mass).astype(np.float32))
        for st in (s0, s1):
            st.body_f.zero_()
        self.initial_q.assign(s0.body_q.numpy()[lay.object_body::lay.bodies_per_world])
        self.initial_coords.assign(q[:, lay.object_coord:lay.object_coord + 7].astype(np.float32))
        if isinstance(self.solver, newton.solvers.SolverMuJoCo):
            self.solver.reset(s0, flags=0)
        k = validation_kernels
        if self.device.is_cuda and cfg.cuda_graph and self._graph is not False:
            if self._graph is None:
                self._graph = self._capture_loop()
            if self._graph is not False:
                wp.capture_launch(self._graph)
                final = self._final_state
            else:
                final = self._simulation_loop()
        else:
            final = self._simulation_loop()
        s0 = final
        wp.launch(k.object_motion, dim=W, inputs=[self.com, lay.bodies_per_world, lay.object_body, s0.body_q,
                                                  self.initial_q], outputs=[self.displacement, self.rotation],
                  device=self.device)
        reach = cfg.touch_distance + 0.01  # farther samples need no exact distance
        self.distance.fill_(reach)
        wp.launch(k.hand_object_distance, dim=(W, len(self.s_link)),
                  inputs=[lay.bodies_per_world, lay.object_body, self.sample_body, self.sample_point,
                          self.obj.mesh.id, reach, self.obj.winding, s0.body_q], outputs=[self.distance],
                  device=self.device)
        return self.displacement.numpy(), self.rotation.numpy(), self.distance.numpy()

    def _simulation_loop(self):
        """Launch the settle-and-gravity steps on ``state_0``/``state_1``; return the state holding the last step.

        The launch sequence and the buffers it touches are the same for every batch of worlds (per-batch values
        live in device arrays set before the loop), which is what lets CUDA replay one captured graph.
        """
        cfg, W, lay = self.config, self.world_count, self.layout
        k = validation_kernels
        h = cfg.dt / cfg.substeps
        settle = cfg.settle_steps
        ramp = max(settle // 2, 1)
        s0, s1 = self.state_0, self.state_1
        staged = cfg.pregrasp_steps > 0 or cfg.squeeze_steps is not None
        pre = cfg.pregrasp_steps
        squeeze = cfg.squeeze_steps if cfg.squeeze_steps is not None else ramp
        for step in range(settle + cfg.steps):
            if not staged:
                if step <= ramp:  # close the hand: targets from the grasp's joints to the pre-squeeze
                    wp.launch(k.lerp_targets, dim=len(self.target_start),
                              inputs=[self.target_start, self.target_end, min((step + 1) / ramp, 1.0)],
                              outputs=[self.control.joint_target_q], device=self.device)
            elif step < pre:  # pregrasp -> grasp
                wp.launch(k.lerp_targets, dim=len(self.target_start),
                          inputs=[self.target_pre, self.target_start, (step + 1) / pre],
                          outputs=[self.control.joint_target_q], device=self.device)
            elif step < pre + squeeze:  # grasp -> squeeze
                wp.launch(k.lerp_targets, dim=len(self.target_start),
                          inputs=[self.target_start, self.target_end, (step - pre + 1) / squeeze],
                          outputs=[self.control.joint_target_q], device=self.device)
            if step == settle:  # then gravity: the object's weight as an external force
                for st in (s0, s1):
                    wp.launch(k.set_object_force, dim=W, inputs=[lay.bodies_per_world, lay.object_body, self.force],
                              outputs=[st.body_f], device=self.device)
            for _ in range(cfg.substeps):
                if cfg.hold_object_while_closing and step < settle:
                    wp.launch(k.hold_object, dim=(W, 7),
                              inputs=[lay.bodies_per_world, lay.object_body, lay.coords_per_world, lay.dofs_per_world,
                                      lay.object_coord, lay.object_dof, self.initial_coords, self.initial_q],
                              outputs=[s0.joint_q, s0.joint_qd, s0.body_q, s0.body_qd], device=self.device)
                if self.pipeline is not None:
                    self.pipeline.collide(s0, self.contacts)
                self.solver.step(s0, s1, self.control, self.contacts, h)
                s0, s1 = s1, s0
        return s0

    def _capture_loop(self):
        """The simulation loop as a CUDA graph, or False when the solver cannot be captured (it then runs live)."""
        try:
            with wp.ScopedCapture(device=self.device) as cap:
                self._final_state = self._simulation_loop()
            return cap.graph
        except RuntimeError as exc:  # Warp's capture error: a solver that syncs with the host inside its step
            log.warning("validation: CUDA graph capture failed (%s); stepping without a graph", exc)
            return False
