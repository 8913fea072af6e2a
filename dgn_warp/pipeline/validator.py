"""Validation of grasps of one hand on one object: the penetration gate, Newton simulation, the criteria and Q1.

:class:`Validator` is built once per (hand, object, device, :class:`~dgn_warp.validation.ValidationConfig`). It
keeps what every call reuses: the object on the device (:class:`~dgn_warp.object_arrays.ObjectArrays`, whose mesh
answers the penetration, pre-squeeze and touch queries), its convex collision parts, the penetration buffers per
batch size and one :class:`~dgn_warp.validation_runner.WorldRunner` (Newton model, solver, CUDA graph) per solver
and world count. :meth:`Validator.validate` returns a :class:`ValidationResult` holding a new GraspSet; the grasps
passed in are never changed. The protocol itself is described in :mod:`dgn_warp.validation`.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import warp as wp

from dgn_warp.grasps import DIRECTION_NOT_RUN, DIRECTION_STEADY, DIRECTION_TOUCHING, GraspSet
from dgn_warp.hands import HandModel
from dgn_warp.hands.kinematics import wxyz_to_matrix
from dgn_warp.progress import progress_bar
from dgn_warp.validation import ValidationConfig, ValidationProtocol, ValidationSolver, resolve_solver


@dataclasses.dataclass(frozen=True, kw_only=True)
class ValidationResult:
    """What one :meth:`Validator.validate` produced; all arrays are (N,), N = the grasps passed in."""

    grasps: GraspSet  # a new GraspSet: the input's grasps with the validation fields (and q1, when scored) filled
    selected: np.ndarray  # (N,) bool, the grasps asked for (the mask)
    simulated: np.ndarray  # (N,) bool, of those the ones simulated (finite pose, within the penetration limit)
    config: ValidationConfig
    solver: ValidationSolver | None  # the solver that ran, None when nothing was simulated
    timings: dict[str, float]  # [s] "setup" (object parts, device arrays, Newton model), "penetration",
    #                            "simulate", "q1"

    @property
    def protocol(self) -> ValidationProtocol:
        return self.config.protocol

    @property
    def success(self) -> np.ndarray:
        """(N,) bool, the protocol's own success (``sim_success`` or ``sim_success_strict``)."""
        return getattr(self.grasps, self.config.protocol.success_field)


def with_q1(hand: HandModel, obj, grasps: GraspSet, which, *, friction: float = 1.0) -> GraspSet:
    """A copy of ``grasps`` with ``q1`` (Ferrari-Canny epsilon, friction coefficient ``friction``) computed for
    the grasps ``which`` selects (a mask or indices, :func:`dgn_warp.contacts.selected_q1`); the others keep
    theirs."""
    from dgn_warp.contacts import selected_q1

    out = grasps.subset(np.arange(len(grasps)))
    idx = np.arange(len(grasps))[np.asarray(which)] if len(grasps) else np.zeros(0, np.int64)
    out.q1[idx] = selected_q1(hand, obj, out, idx, friction)[idx]
    return out


class Validator:
    """Validates grasps of ``hand`` on ``obj`` (an :class:`~dgn_warp.objects.ObjectAsset`, object frame = grasp
    world frame) under ``config``.

    ``q1_friction``: the friction coefficient of the Q1 computed for every selected grasp, None for no Q1.
    ``object_parts``: (vertices (K, 3) [m], faces (M, 3)) convex colliders (default: the object's cached CoACD
    decomposition, :func:`dgn_warp.convex_parts.convex_decomposition`). ``surface_points``: (P, 3) [m] object surface
    samples of the penetration gate (default: ``config.surface_points`` farthest-point samples, seed 0; synthesis
    draws E_pen's from another stream, so the gate does not share the points the optimizer pressed between). Both
    are computed on first need, so a call that simulates nothing never decomposes the object.
    """

    def __init__(self, hand: HandModel, obj, config: ValidationConfig = ValidationConfig(), *, device=None,
                 q1_friction: float | None = 1.0, object_parts=None, surface_points: np.ndarray | None = None):
        self.hand, self.obj, self.config = hand, obj, config
        self.device = wp.get_device(device)
        self.q1_friction = q1_friction
        self._parts = object_parts
        self._surface_points = surface_points
        self._object_arrays = None
        self._hand_arrays = None
        self._penetration = {}  # batch size -> GraspEnergy holding the penetration buffers
        self._runners = {}  # (solver, world count) -> WorldRunner

    # -- what every call reuses, built on first need

    @property
    def object_parts(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """The object's convex collision parts."""
        if self._parts is None:
            from dgn_warp.convex_parts import convex_decomposition

            self._parts = convex_decomposition(self.obj, threshold=self.config.coacd_threshold,
                                               max_parts=self.config.coacd_max_parts)
        return self._parts

    def _object(self):
        if self._object_arrays is None:
            from dgn_warp.object_arrays import ObjectArrays
            from dgn_warp.sampling import sample_surface_points

            points = self._surface_points
            if points is None:
                points = sample_surface_points(self.obj, self.config.surface_points, seed=0)
            self._object_arrays = ObjectArrays.upload(self.obj, points, self.device)
        return self._object_arrays

    def _runner(self, kind: ValidationSolver, worlds: int):
        from dgn_warp.validation_runner import WorldRunner

        if (kind, worlds) not in self._runners:
            self._runners[(kind, worlds)] = WorldRunner(self.hand, self._object(), self.object_parts, self.config,
                                                        kind=kind, world_count=worlds)
        return self._runners[(kind, worlds)]

    def solver_for(self, count: int) -> ValidationSolver:
        """The solver that simulating ``count`` grasps on this device uses (see :func:`resolve_solver`)."""
        return resolve_solver(self.config, self.device, count)[0]

    def penetration_depth(self, grasps: GraspSet) -> np.ndarray:
        """(N,) [m] the deepest penetration per grasp: object surface samples inside the hand's collision
        primitives, hand spheres reaching into the object and, with ``ValidationConfig.hand_surface_samples``,
        samples of the hand's collision surface inside it (the synthesis kernels, one contact per grasp)."""
        from dgn_warp.grasp_energy import GraspEnergy
        from dgn_warp.hand_arrays import HandArrays
        from dgn_warp.pose import grasp_poses

        n = len(grasps)
        if n == 0:
            return np.zeros(0, dtype=np.float32)
        if self._hand_arrays is None:
            self._hand_arrays = HandArrays.upload(self.hand, self.device)
        if n not in self._penetration:
            self._penetration[n] = GraspEnergy(self._hand_arrays, self._object(), n, 1)
        energy = self._penetration[n]
        pose = wp.array(grasp_poses(grasps), dtype=float, device=self.device)
        energy.forward(pose, wp.zeros((n, 1), dtype=int, device=self.device))
        return energy.penetration_depth(hand_surface=self.config.hand_surface_samples)

    # -- the protocol

    def validate(self, grasps: GraspSet, *, mask=None, progress: bool = True) -> ValidationResult:
        """Validate the grasps ``mask`` selects ((N,) bool, default all); the others keep their fields.

        The selected grasps get ``sim_success``, ``sim_success_strict``, ``object_displacement`` [m, worst of 6],
        ``object_rotation`` [deg, worst of 6], ``max_penetration`` [m], ``direction_outcome`` and (with
        ``q1_friction``) ``q1``. A grasp with a non-finite pose simply fails (NaN metrics).
        """
        timings = {"setup": 0.0, "penetration": 0.0, "simulate": 0.0, "q1": 0.0}
        n = len(grasps)
        out = grasps.subset(np.arange(n))  # a deep-enough copy: every array is re-indexed
        sel = np.ones(n, dtype=bool) if mask is None else np.asarray(mask, dtype=bool).reshape(n).copy()
        simulated, solver = np.zeros(n, dtype=bool), None
        if n:
            solver = self._simulate(grasps, out, sel, simulated, timings, progress)
        if self.q1_friction is not None and sel.any():
            t = time.perf_counter()
            out = with_q1(self.hand, self.obj, out, sel, friction=self.q1_friction)
            timings["q1"] = time.perf_counter() - t
        return ValidationResult(grasps=out, selected=sel, simulated=simulated, config=self.config, solver=solver,
                                timings=timings)

    def _simulate(self, grasps: GraspSet, out: GraspSet, sel: np.ndarray, simulated: np.ndarray,
                  timings: dict[str, float], progress: bool) -> ValidationSolver | None:
        """Fill ``out``'s validation fields and ``simulated`` for the grasps in ``sel``; returns the solver used."""
        config, hand = self.config, self.hand
        for name in ("sim_success", "sim_success_strict"):
            getattr(out, name)[sel] = False
        for name in ("object_displacement", "object_rotation", "max_penetration"):
            getattr(out, name)[sel] = np.nan
        out.direction_outcome[sel] = DIRECTION_NOT_RUN

        pos = np.asarray(grasps.root_position, dtype=np.float64)
        quat = np.asarray(grasps.root_orientation, dtype=np.float64)
        joints = np.asarray(grasps.joint_positions, dtype=np.float64)
        qnorm = np.linalg.norm(quat, axis=1)
        finite = (np.isfinite(pos).all(1) & np.isfinite(quat).all(1) & np.isfinite(joints).all(1)
                  & np.isfinite(qnorm) & (qnorm > 1e-6))
        todo = np.flatnonzero(sel & finite)
        if len(todo) == 0:
            return None

        # 1. penetration
        t = time.perf_counter()
        self._object()
        timings["setup"] += time.perf_counter() - t
        t = time.perf_counter()
        clean = grasps.subset(todo)
        clean.root_orientation = (quat[todo] / qnorm[todo, None]).astype(np.float32)
        clean.joint_positions = np.clip(joints[todo], hand.joint_lower, hand.joint_upper).astype(np.float32)
        pen = np.asarray(self.penetration_depth(clean), np.float64)
        out.max_penetration[todo] = pen
        sim = np.ones(len(todo), dtype=bool) if config.simulate_penetrating else ~(pen > config.max_penetration)
        timings["penetration"] = time.perf_counter() - t

        # 2.-3. simulate
        R_root = wxyz_to_matrix(clean.root_orientation)
        idx = np.flatnonzero(sim)
        if len(idx) == 0:
            return None
        t = time.perf_counter()
        kind, worlds = resolve_solver(config, self.device, len(idx))
        runner = self._runner(kind, worlds)
        timings["setup"] += time.perf_counter() - t
        t = time.perf_counter()
        simulated[todo[idx]] = True
        with progress_bar(len(idx), "validate", "grasp", progress) as bar:
            for sub in runner.chunks(idx):  # indices into todo
                res = runner.run(R_root[sub], pos[todo[sub]], clean.joint_positions[sub].astype(np.float64))
                g = todo[sub]
                out.object_displacement[g] = res.displacement.max(1)
                out.object_rotation[g] = res.rotation.max(1)
                touching_dir = res.distance <= config.touch_distance  # (n, 6)
                steady_dir = (res.displacement < config.max_displacement) & (res.rotation < config.max_rotation_deg)
                out.direction_outcome[g] = (DIRECTION_TOUCHING * touching_dir + DIRECTION_STEADY * steady_dir)
                ok_pen = ~(pen[sub] > config.max_penetration)
                out.sim_success[g] = touching_dir.all(1) & ok_pen
                out.sim_success_strict[g] = steady_dir.all(1) & ok_pen
                bar.update(len(sub))
        timings["simulate"] = time.perf_counter() - t
        return kind


def validate_grasps(hand: HandModel, obj, grasps: GraspSet, *, config: ValidationConfig = ValidationConfig(),
                    device=None, progress: bool = True, mask=None, object_parts=None,
                    surface_points: np.ndarray | None = None) -> GraspSet:
    """One-shot validation without Q1: ``Validator(hand, obj, config, device=device, q1_friction=None,
    object_parts=object_parts, surface_points=surface_points).validate(grasps, mask=mask).grasps``.

    Build a :class:`Validator` instead to validate several grasp sets of one object without rebuilding the
    object's arrays and Newton models, or to get Q1 and the timings with the results.
    """
    validator = Validator(hand, obj, config, device=device, q1_friction=None, object_parts=object_parts,
                          surface_points=surface_points)
    return validator.validate(grasps, mask=mask, progress=progress).grasps
