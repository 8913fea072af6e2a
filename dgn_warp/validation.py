"""Physics validation of grasps in Newton, its definition and settings: the reference protocol (pre-squeeze,
gravity along the 6 axis directions, 100 steps) plus a strict displacement criterion, the protocols and solvers to
choose from, and :class:`ValidationConfig`. It runs in :class:`dgn_warp.pipeline.validator.Validator` (steps 1 and
4) and :class:`dgn_warp.validation_runner.WorldRunner` (steps 2 and 3, on a model from
:mod:`dgn_warp.validation_scene`).

Protocol, per grasp (see ``../shared/docs/method.md``):

1. **Penetration.** The deepest point of the object's surface samples inside the hand (and hand spheres in the
   object; with ``hand_surface_samples``, also the hand's collision-surface samples, 3 mm apart), from
   :meth:`dgn_warp.pipeline.validator.Validator.penetration_depth`. Above ``max_penetration`` (1 mm)
   the grasp fails both criteria; by default it is then not simulated at all (``simulate_penetrating``), so its
   displacement and rotation stay NaN.
2. **Pre-squeeze.** For every link whose collision surface (samples ``sample_spacing`` apart) comes within
   ``contact_threshold`` (1 mm) of the object, its closest sample is pushed ``squeeze_depth`` (1 mm) further into
   the object along the object's outward normal there, by one least-squares Jacobian step on the joints (analytic
   point Jacobian of the numpy FK, all contacting links solved together, minimum-norm, clipped to the joint
   limits). The result is the PD target. The simulation starts from the grasp's own joint angles (clipped to the
   limits); the hand's tendon couplings are not enforced (every joint has its own drive).
3. **Simulation.** One Newton world per (grasp, gravity direction), built from the :class:`HandModel` (not the
   MJCF): the palm welded in place, one body per link, revolute joints with the model's axes and limits, capsule /
   box / sphere colliders, PD position drives (``kp``, ``kd``, torque limit ``effort_limit``); the object a free
   rigid body made of its CoACD convex parts. First ``settle_steps`` (10) gravity-free steps in which the targets
   ramp from the grasp to the pre-squeeze over the first half (the hand closes quasi-statically: without it a
   just-touching grasp free-falls for the ~50 ms the drives need to build grip, and a step target knocks the light
   object about; ``hold_object_while_closing`` also holds the object in place through these steps). Then gravity
   ``gravity`` (9.8 m/s²) along +x, -x, +y, -y, +z, -z of the object (= grasp world)
   frame, for ``steps`` (100) steps of ``dt`` (1/60 s), each of ``substeps`` (2) solver substeps. The worlds
   themselves have no gravity: the hand never feels any, and the object's weight is an external force at its centre
   of mass (see :mod:`dgn_warp.validation_scene`: every world is laid out in the palm frame, so one model serves
   every grasp and direction and the same code runs on every solver, one world or many).
4. **Criteria.** ``sim_success`` (the paper's): in all 6 runs the object still touches the hand at the end (some
   hand collision-surface sample within ``touch_distance``, 2 mm, of the object mesh, signed: penetrating counts).
   ``sim_success_strict``: in all 6 the object's centre of mass moved less than ``max_displacement`` (2 cm) and it
   turned less than ``max_rotation_deg`` (15°) relative to the palm, measured from the initial grasp (the settle
   phase included). Both also require penetration ``<= max_penetration``. The worst of the 6 displacements [m] and
   rotations [deg] are recorded.

Protocols (:class:`ValidationProtocol`). The above is ``DEXGRASPNET`` (success = ``sim_success``) and ``STRICT``
(the same run, success = ``sim_success_strict``). ``DEXGRASPBENCH`` (:func:`dexgraspbench_config`) runs the same
runner with that benchmark's physics and closing sequence: the simulation starts at a pregrasp (``pregrasp_distance``),
the targets ramp pregrasp -> grasp over ``pregrasp_steps`` and grasp -> squeeze over ``squeeze_steps``, the object's
mass is fixed (``object_mass``) and contacts get torsional friction (``torsional_friction``); its success is
``sim_success_strict`` under its thresholds (5 cm / 15°). Every protocol fills ``direction_outcome``: per grasp
and direction, whether the object still touched the hand and whether it stayed within the thresholds.

Solvers (:class:`ValidationSolver`). ``MUJOCO_CPU`` runs MuJoCo's C library through Newton's ``SolverMuJoCo``
(``use_mujoco_cpu=True``), one world at a time. ``MUJOCO_WARP`` (mujoco_warp) and ``XPBD`` put many worlds in one
model and step them all per launch. Measured on the 2-core development CPU (1 grasp = 6 worlds x 110 steps x 2
substeps; warm kernel cache; seconds per validated grasp): ``MUJOCO_CPU`` 0.6 s at any batch size;
``MUJOCO_WARP`` 0.87 s at 24 worlds, 0.58 s at 48, 0.41 s at 96, 0.34 s at 192, 0.29 s at 384 (its kernels take
~40 s to compile once on a cold cache); ``XPBD`` 0.84 s at 48 worlds with 8 substeps, and it does not hold grasps
with these drives (every object fell). Both MuJoCo backends give the same outcomes. ``AUTO`` therefore takes
``MUJOCO_WARP`` on CUDA and on a CPU from ``auto_cpu_batch_threshold`` (16) grasps on, ``MUJOCO_CPU`` below.

Physical parameters and why:

- ``kp`` = 1000 N·m/rad as the reference. The PD spring is far stiffer than a substep can integrate explicitly;
  MuJoCo's ``implicitfast`` integrator treats the damping implicitly, which keeps it stable when ``kd`` ≳ ``kp`` ·
  substep / 2; ``kd`` = 20 N·m·s/rad (time constant kd/kp = 20 ms). ``effort_limit`` = 1 N·m, the order of the
  Shadow Hand MJCF's actuator force ranges (0.7-2.4 N·m): unlimited, a 1 mm squeeze at kp = 1000 means ~15 N·m
  on a 5 g phalanx and the object is shot away. ``armature`` = 0.01 kg·m² (10x the MJCF's): with the MJCF's value the
  light fingers chatter against the light object at 1/120 s substeps and the outcome of the squeeze becomes
  chaotic (scatter of 3-20° in the object's rotation between neighbouring settings); at 0.01 it settles the same
  way for every solver setting tried.
- ``friction`` = 3.0, the reference's value, on hand and object shapes (MuJoCo takes the larger of a pair). High
  for real materials, but what the reference's success rates were measured with; lower it for a stricter test.
  MuJoCo's elliptic cone with ``mujoco_impratio`` = 10 (the pyramidal cone lets a held object creep).
- ``density`` = 500 kg/m³ (the reference); the object's mass and inertia come from its convex parts.
- ``contact_gap`` = 5 mm: contacts are detected within 5 mm but produce no force before touching. Newton's default
  0.1 m is far too large for hand-sized objects. ``contact_time_constant`` = 0.02 s, MuJoCo's default solref.
"""

from __future__ import annotations

import dataclasses
import enum

import warp as wp

from dgn_warp.field_ranges import (NON_NEGATIVE, NON_NEGATIVE_INT, POSITIVE, POSITIVE_INT, POSITIVE_INT_OR_NONE,
                                   POSITIVE_OR_NONE, check_fields, checked)
from dgn_warp.validation_scene import SceneParams


class ValidationSolver(enum.Enum):
    """The Newton solver that runs the validation worlds."""

    AUTO = "auto"  # MUJOCO_WARP on CUDA and for big CPU batches, else MUJOCO_CPU (see resolve_solver)
    MUJOCO_CPU = "mujoco_cpu"  # MuJoCo C library, one world at a time (fastest on a CPU for few grasps)
    MUJOCO_WARP = "mujoco_warp"  # mujoco_warp, many worlds per launch
    XPBD = "xpbd"  # Newton's XPBD with Newton's collision pipeline, many worlds per launch


class ValidationProtocol(enum.Enum):
    """Which validation protocol a run follows, and so which criterion is its reported success.

    ``DEXGRASPNET`` and ``STRICT`` are one simulation (the reference's physics, :class:`ValidationConfig`'s
    defaults), which computes both criteria at once: ``DEXGRASPNET`` reports ``sim_success`` (the object still
    touches the hand in all 6 directions), ``STRICT`` reports ``sim_success_strict`` (it moved < 2 cm and turned
    < 15° in all 6). ``DEXGRASPBENCH`` is other physics (:func:`dexgraspbench_config`) and reports
    ``sim_success_strict`` computed with its thresholds (5 cm / 15°, measured from before closing). Both fields are
    always filled and written; ``success_field`` names the one the protocol reports.
    """

    DEXGRASPNET = "dexgraspnet"
    STRICT = "strict"
    DEXGRASPBENCH = "dexgraspbench"

    @property
    def success_field(self) -> str:
        """The GraspSet field that holds this protocol's success."""
        return "sim_success" if self is ValidationProtocol.DEXGRASPNET else "sim_success_strict"


@dataclasses.dataclass(frozen=True, kw_only=True)
class ValidationConfig:
    """Validation settings. Defaults follow the reference protocol (see the module docstring).

    Units: lengths [m], times [s], angles [deg] unless named ``_rad``, densities [kg/m³].
    """

    steps: int = checked(100, POSITIVE_INT)  # simulation steps per gravity direction
    dt: float = checked(1.0 / 60.0, POSITIVE)  # [s] step length
    substeps: int = checked(2, POSITIVE_INT)  # solver substeps per step (the reference: 2); XPBD wants more (~8)
    gravity: float = checked(9.8, NON_NEGATIVE)  # [m/s²] magnitude, applied along each of the 6 axis directions in turn
    kp: float = checked(1000.0, POSITIVE)  # [N m/rad] joint PD stiffness
    kd: float = checked(20.0, POSITIVE)  # [N m s/rad] joint PD damping (see the module docstring for the stability bound)
    armature: float = checked(1.0e-2, NON_NEGATIVE)  # [kg m²] joint armature (reflected rotor inertia); see the module docstring
    effort_limit: float = checked(1.0, POSITIVE)  # [N m] joint drive torque limit (the Shadow Hand MJCF: 0.7-2.4 N m)
    contact_time_constant: float = checked(0.02, POSITIVE)  # [s] MuJoCo contact solref time constant (damping ratio 1)
    density: float = checked(500.0, POSITIVE)  # [kg/m³] object density
    hand_density: float = checked(1000.0, POSITIVE)  # [kg/m³] density of the hand's collision primitives (finger link masses)
    friction: float = checked(3.0, NON_NEGATIVE)  # Coulomb friction coefficient of hand and object shapes
    contact_gap: float = checked(0.005, NON_NEGATIVE)  # [m] contact detection distance (no force before touching)
    squeeze_depth: float = checked(0.001, NON_NEGATIVE)  # [m] pre-squeeze: how far contacting links are pushed into the object
    settle_steps: int = checked(10, NON_NEGATIVE_INT)  # gravity-free steps before the test: the targets ramp to the squeeze over the first half
    contact_threshold: float = checked(0.001, NON_NEGATIVE)  # [m] pre-squeeze: a link within this distance of the object is contacting
    touch_distance: float = checked(0.002, POSITIVE)  # [m] end-of-run contact check: the object still touches the hand
    max_displacement: float = checked(0.02, POSITIVE)  # [m] strict criterion: centre-of-mass travel relative to the palm
    max_rotation_deg: float = checked(15.0, POSITIVE)  # [deg] strict criterion: rotation relative to the palm
    max_penetration: float = checked(0.001, NON_NEGATIVE)  # [m] both criteria: max penetration depth
    simulate_penetrating: bool = False  # also simulate grasps that already fail the penetration test
    # the penetration test also measures the hand's collision-surface samples (3 mm apart) in the object, as
    # FilterConfig.hand_surface_samples does (off: the reference's measure)
    hand_surface_samples: bool = False
    surface_points: int = checked(2000, POSITIVE_INT)  # object surface samples for the penetration depth (the reference: 2000)
    sample_spacing: float = checked(0.003, POSITIVE)  # [m] spacing of the hand collision-surface samples (pre-squeeze, contact check)
    coacd_threshold: float = checked(0.08, POSITIVE)  # CoACD concavity threshold of the object's collision parts
    coacd_max_parts: int = checked(16, POSITIVE_INT)  # at most this many convex parts
    solver: ValidationSolver = ValidationSolver.AUTO
    worlds_per_batch: int | None = checked(None, POSITIVE_INT_OR_NONE)  # most worlds per model (many-world solvers); None: 6 * 256 CUDA, 6 * 64 CPU
    auto_cpu_batch_threshold: int = checked(16, POSITIVE_INT)  # AUTO on a CPU: MUJOCO_WARP from this many simulated grasps, else MUJOCO_CPU
    mujoco_cone: str = "elliptic"  # MuJoCo friction cone: "elliptic" or "pyramidal"
    mujoco_impratio: float = checked(10.0, POSITIVE)  # MuJoCo frictional-to-normal impedance ratio (>1: stiffer, less slip)
    mujoco_iterations: int = checked(50, POSITIVE_INT)  # MuJoCo solver iterations per substep
    mujoco_ls_iterations: int = checked(50, POSITIVE_INT)  # MuJoCo line-search iterations (fewer: mujoco_warp warns of the limit)
    xpbd_iterations: int = checked(8, POSITIVE_INT)  # XPBD iterations per substep
    cuda_graph: bool = True  # CUDA: capture the whole simulation loop once and replay it for every batch of worlds
    # -- protocol (see ValidationProtocol and dexgraspbench_config)
    protocol: ValidationProtocol = ValidationProtocol.DEXGRASPNET  # which criterion is the reported success
    object_mass: float | None = checked(None, POSITIVE_OR_NONE)  # [kg] object mass regardless of its size (None: from density)
    torsional_friction: float = checked(0.0, NON_NEGATIVE)  # [m] torsional friction coefficient; > 0: MuJoCo condim 4 contacts
    pregrasp_distance: float = checked(0.0, NON_NEGATIVE)  # [m] start opened: contacting links backed off this far (0: start at the grasp)
    pregrasp_steps: int = checked(0, NON_NEGATIVE_INT)  # steps of the pregrasp -> grasp target ramp, at the start of the settle phase
    squeeze_steps: int | None = checked(None, POSITIVE_INT_OR_NONE)  # steps of the grasp -> squeeze ramp after it (None: settle_steps // 2, >= 1)
    # hold the object at its initial pose, at rest, through the settle phase, and let go when gravity starts: the
    # closing fingers cannot knock it away. Off: the object is free throughout, as in the reference. A light object
    # is kicked by the first touch of a finger (a 17 g, 3 mm plate: 0.09 m/s and 3.8 rad/s in one substep, with no
    # opposing contact yet); benchmarks/RESULTS.md ("Holding the object while the hand closes") measures it.
    hold_object_while_closing: bool = False

    def __post_init__(self):
        check_fields(self)  # each field's own range, declared with it (checked)
        if not isinstance(self.solver, ValidationSolver):
            object.__setattr__(self, "solver", ValidationSolver(self.solver))
        if not isinstance(self.protocol, ValidationProtocol):
            object.__setattr__(self, "protocol", ValidationProtocol(self.protocol))
        if self.pregrasp_steps + (self.squeeze_steps or 0) > self.settle_steps:
            raise ValueError("ValidationConfig: pregrasp_steps + squeeze_steps must fit in settle_steps, got "
                             f"{self.pregrasp_steps} + {self.squeeze_steps} > {self.settle_steps}")
        if self.pregrasp_distance > 0 and self.pregrasp_steps == 0:
            raise ValueError("ValidationConfig.pregrasp_distance > 0 needs pregrasp_steps > 0 (the hand must close)")
        if self.mujoco_cone not in ("elliptic", "pyramidal"):
            raise ValueError(f"ValidationConfig.mujoco_cone must be 'elliptic' or 'pyramidal', got {self.mujoco_cone!r}")

    def scene_params(self) -> SceneParams:
        kd = 2.0 / self.contact_time_constant  # Newton's (ke, kd) -> MuJoCo solref (2 / kd, kd / 2 / sqrt(ke))
        return SceneParams(kp=self.kp, kd=self.kd, armature=self.armature, effort_limit=self.effort_limit,
                           hand_density=self.hand_density, min_link_mass=0.01, object_density=self.density,
                           friction=self.friction, contact_gap=self.contact_gap, contact_ke=(kd / 2.0) ** 2,
                           contact_kd=kd, object_mass=self.object_mass, torsional_friction=self.torsional_friction)


def dexgraspbench_config(**overrides) -> ValidationConfig:
    """The DexGraspBench / BODex force-closure test (Chen et al., BODex, ICRA 2025) as a :class:`ValidationConfig`.

    Values read from the benchmark's published code, repository ``JYChen18/DexGraspBench`` (commit 1e7a5a6):

    - ``config/task/eval.yaml``: ``obj_mass: 0.1`` kg -> ``object_mass`` = 0.1 (the density is set so that every
      object weighs 100 g, whatever its size); ``miu_coef: [0.6, 0.02]`` -> ``friction`` = 0.6 (tangential) and
      ``torsional_friction`` = 0.02; ``simulation_metrics``: ``trans_thre: 0.05`` m -> ``max_displacement``,
      ``angle_thre: 15`` deg -> ``max_rotation_deg``, ``max_pene: 0.01`` m -> ``max_penetration`` (grasps that
      penetrate more are failures, not simulated).
    - ``src/task/eval_func/fc_mocap.py``: six external forces on the object along -x, +x, -y, +y, -z, +z (we run
      the same six, in our order), each of magnitude ``10 * obj_mass`` N -> ``gravity`` = 10 m/s² (our weight force
      is ``gravity * mass``); per direction the hand is reset to the pregrasp, its targets interpolated pregrasp ->
      grasp, then grasp -> squeeze (10 target updates of 10 steps each, 0.4 s per stage), then the force is applied
      and the hand held for 10 x 50 steps = 2 s. Success: displacement < 5 cm and rotation < 15° of the object pose
      recorded before closing, in every direction.
    - ``src/util/hand_util.py``: ``timestep = 0.004`` s -> ``dt`` = 0.02 s with ``substeps`` = 5; integrator
      implicitfast, gravity disabled (as ours), elliptic cone (``mujoco_cone``), ``impratio = 10``
      (``mujoco_impratio``), ``condim = 4`` on every geom (what ``torsional_friction`` > 0 sets). Hand geoms get
      ``solref = [0.005, 1]``, object geoms keep MuJoCo's default 0.02 s; MuJoCo averages the two for a contact
      (equal ``solmix``), so ``contact_time_constant`` = 0.0125 s.

    So: 2 s hold = ``steps`` 100 of 0.02 s; closing = ``pregrasp_steps`` 20 + ``squeeze_steps`` 20 (0.4 s each;
    our targets move every 0.02 s step instead of their 10 updates per stage); ``settle_steps`` = 40.

    Chosen here, where the benchmark's value does not carry over (say so when comparing numbers):

    - The pregrasp and squeeze poses come with BODex's grasps; ours are made from the grasp: the links within
      ``contact_threshold`` of the object are backed off ``pregrasp_distance`` = 5 mm along the surface normal for
      the pregrasp (one least-squares joint step, as the pre-squeeze), and pushed ``squeeze_depth`` = 1 mm in
      for the squeeze (our pre-squeeze).
    - The hand is our model with our PD drives (``kp``, ``kd``, ``effort_limit``), not MuJoCo Menagerie's
      actuators (the benchmark's README notes its hand kp was raised from 1 to 5 for its main branch).
    - ``noslip_iterations = 2`` and the hand's ``solimp = [0.5, 0.99, 0.0001]`` are not set: Newton's
      ``SolverMuJoCo`` does not take them here.
    - The benchmark checks the pose every 0.2 s of the hold and stops at the first failure; we measure once at
      the end (a grasp whose object passes 5 cm and comes back would pass here and fail there). We measure the
      centre of mass, the benchmark the object frame's origin (our objects are centred, so these nearly agree).
    - The penetration gate is our depth query at the grasp pose (the benchmark: MuJoCo contact distance at the
      pregrasp).

    ``overrides`` replace any field (e.g. ``solver``).
    """
    values = dict(protocol=ValidationProtocol.DEXGRASPBENCH, object_mass=0.1, friction=0.6, torsional_friction=0.02,
                  max_displacement=0.05, max_rotation_deg=15.0, max_penetration=0.01, gravity=10.0, dt=0.02,
                  substeps=5, steps=100, settle_steps=40, pregrasp_steps=20, squeeze_steps=20,
                  pregrasp_distance=0.005, squeeze_depth=0.001, contact_time_constant=0.0125,
                  mujoco_cone="elliptic", mujoco_impratio=10.0)
    values.update(overrides)
    return ValidationConfig(**values)


def protocol_config(protocol: ValidationProtocol | str, **overrides) -> ValidationConfig:
    """The :class:`ValidationConfig` of a protocol: the defaults for ``dexgraspnet`` and ``strict`` (one
    simulation, two criteria), :func:`dexgraspbench_config` for ``dexgraspbench``."""
    protocol = ValidationProtocol(protocol)
    if protocol is ValidationProtocol.DEXGRASPBENCH:
        return dexgraspbench_config(**overrides)
    return ValidationConfig(protocol=protocol, **overrides)


def resolve_solver(config: ValidationConfig, device, num_grasps: int) -> tuple[ValidationSolver, int]:
    """The solver and the number of worlds per model for simulating ``num_grasps`` grasps on ``device``.

    ``AUTO``: ``MUJOCO_WARP`` on CUDA; on a CPU ``MUJOCO_WARP`` from ``auto_cpu_batch_threshold`` grasps on (many
    worlds per launch amortize the launch overhead: 0.29 s/grasp at 384 worlds against 0.6 s/grasp for MuJoCo C on
    the 2-core development machine) and ``MUJOCO_CPU`` below (small batches of MuJoCo Warp are slower than MuJoCo C,
    and its kernels cost ~40 s to compile once on a cold cache). A many-world model holds ``6 * min(num_grasps,
    worlds_per_batch // 6)`` worlds: never more than the call needs.
    """
    device = wp.get_device(device)
    kind = config.solver
    if kind is ValidationSolver.AUTO:
        many = device.is_cuda or num_grasps >= config.auto_cpu_batch_threshold
        kind = ValidationSolver.MUJOCO_WARP if many else ValidationSolver.MUJOCO_CPU
    if kind is ValidationSolver.MUJOCO_CPU:
        return kind, 1
    most = config.worlds_per_batch if config.worlds_per_batch is not None else 6 * (256 if device.is_cuda else 64)
    return kind, max(6 * min(max(num_grasps, 1), max(int(most) // 6, 1)), 1)
