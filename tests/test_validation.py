"""Physics validation in Newton (dgn_warp.validation): a firm hand-built pinch passes, a hand far away fails, a
penetrating grasp reports its depth, broken input fails without crashing; and the pre-squeeze geometry."""

import dataclasses

import numpy as np
import pytest

from dgn_warp.grasps import GraspSet
from dgn_warp.hands.kinematics import link_transforms, matrix_to_quat, points_in_world
from dgn_warp.pipeline.validator import Validator, validate_grasps
from dgn_warp.validation import ValidationConfig, ValidationSolver, resolve_solver
from dgn_warp.sampling import hand_surface_samples
from dgn_warp.validation_scene import point_jacobian, presqueeze_targets

# A thumb/index/middle pinch of the ShadowHand, found offline by a small optimization of the FK (pads of the index
# and middle distal phalanges facing the thumb pad ~27 mm apart, the middle finger's pad on the index finger's plane).
PINCH_JOINTS = np.array([-0.349, 1.3396, 0.2177, 0.0, -0.2267, 1.571, 0.0438, 0.029, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                         0.0, 0.0, 0.0, 0.5485, 1.222, -0.0091, 0.524, 0.0])
FF_DISTAL, MF_DISTAL, TH_DISTAL = 4, 8, 22


def _grasp_set(hand, R_root, t_root, joints) -> GraspSet:
    """GraspSet from palm rotations (N, 3, 3) and positions (N, 3) in the object frame."""
    q = matrix_to_quat(np.asarray(R_root))  # xyzw
    n = len(q)
    return GraspSet(hand=hand.name, joint_names=hand.joint_names,
                    root_position=np.asarray(t_root, np.float32).reshape(n, 3),
                    root_orientation=np.concatenate([q[:, 3:], q[:, :3]], 1).astype(np.float32),
                    joint_positions=np.asarray(joints, np.float32).reshape(n, -1), energy=np.zeros(n, np.float32),
                    terms={}, passed_filter=np.ones(n, bool))


def _box_object(tmp_path, half, name):
    """A box object with the given half extents [m], through the object layer (centred, scale = corner radius)."""
    import trimesh

    from dgn_warp.objects import load_object

    path = tmp_path / f"{name}.stl"
    trimesh.creation.box(2.0 * np.asarray(half)).export(path)
    obj = load_object(str(path), scale=float(np.linalg.norm(half)))
    np.testing.assert_allclose(obj.vertices.max(0), half, atol=1e-9)
    return obj


def _pinch(hand):
    """The pinch pose and a box that fits between the pads exactly: (R_root, t_root, joints, half extents)."""
    q = PINCH_JOINTS
    R, p = link_transforms(hand, q)
    links, pts, _ = hand_surface_samples(hand, 0.001)
    X = np.einsum("pij,pj->pi", R[links], pts) + p[links]
    pf, nf = R[FF_DISTAL] @ [0, -0.00705, 0.012] + p[FF_DISTAL], R[FF_DISTAL] @ [0, -1.0, 0]  # pad point, normal
    pm = R[MF_DISTAL] @ [0, -0.00705, 0.012] + p[MF_DISTAL]
    pt, nt = R[TH_DISTAL] @ [-0.00918, 0, 0.013] + p[TH_DISTAL], R[TH_DISTAL] @ [-1.0, 0, 0]
    d = (nf - nt) / np.linalg.norm(nf - nt)  # box x: from the fingers to the thumb
    u = pm - pf
    u = (u - d * (d @ u)) / np.linalg.norm(u - d * (d @ u))  # box y: across the two fingers
    fingers, thumb = np.isin(links, [3, 4, 7, 8]), np.isin(links, [21, 22])
    s1, s2 = (X[fingers] @ d).max(), (X[thumb] @ d).min()  # the faces touch the outermost samples
    c = (pf + pm) / 4 + pt / 2
    c = c + d * ((s1 + s2) / 2 - d @ c)
    half = np.array([(s2 - s1) / 2, 0.02, 0.012])
    R_box = np.stack([d, u, np.cross(d, u)], 1)  # box frame in the palm frame
    return R_box.T, -R_box.T @ c, q, half  # palm pose in the box (object) frame


@pytest.fixture(scope="module")
def pinch(shadow, tmp_path_factory):
    R_root, t_root, q, half = _pinch(shadow)
    obj = _box_object(tmp_path_factory.mktemp("objects"), half, "pinch_box")
    return obj, _grasp_set(shadow, R_root[None], t_root[None], q[None])


def test_firm_pinch_passes(shadow, pinch, device):
    obj, grasps = pinch
    out = validate_grasps(shadow, obj, grasps, device=device, progress=False)
    assert out.sim_success[0] and out.sim_success_strict[0], (out.object_displacement, out.object_rotation)
    assert out.object_displacement[0] < 0.005  # [m] worst of the 6 gravity directions
    assert out.object_rotation[0] < 10.0  # [deg]
    assert 0.0 <= out.max_penetration[0] < 0.001
    # the input is untouched
    assert not grasps.sim_success[0] and np.isnan(grasps.object_displacement[0])


def test_far_hand_nan_and_mask(shadow, pinch):
    """A hand 30 cm away does not hold the object; NaN input fails without a crash; masked grasps stay unset."""
    obj, g = pinch
    far = g.subset([0, 0, 0])
    far.root_position = far.root_position + np.array([0.0, 0.0, 0.3], np.float32)  # object frame, far away
    far.joint_positions[1, 3] = np.nan
    cfg = ValidationConfig(steps=30, settle_steps=2)  # 0.5 s of free fall is plenty
    out = validate_grasps(shadow, obj, far, config=cfg, device="cpu", progress=False, mask=[True, True, False])
    assert not out.sim_success.any() and not out.sim_success_strict.any()
    assert out.object_displacement[0] > 0.5 * 0.5 * 9.8 * 0.5 ** 2  # it fell freely
    assert out.max_penetration[0] == 0.0
    assert np.isnan(out.object_displacement[1]) and np.isnan(out.max_penetration[1])  # NaN input: fails, no metrics
    assert np.isnan(out.object_displacement[2]) and np.isnan(out.max_penetration[2])  # not validated


def test_penetrating_palm_reports_depth_and_fails(shadow, tmp_path):
    """The palm's front box pushed a known 3 mm into a box object: the depth comes back within 0.5 mm, and fails."""
    depth, half = 0.003, np.array([0.015, 0.015, 0.015])
    obj = _box_object(tmp_path, half, "cube")
    g = next(i for i, n in enumerate(shadow.geom_names) if n.endswith("C_palm0"))
    face_y = shadow.geom_pos[g, 1] - shadow.geom_size[g, 1]  # the palm's front face (it faces -y) in the palm frame
    centre = np.array([0.0, face_y + depth - half[1], 0.05])  # the cube's centre in the palm frame, identity rotation
    q = shadow.canonical_joints.copy()
    q[17:] = 0.0  # the thumb straight, clear of the cube
    far = -centre + np.array([0.0, 0.0, 0.3])  # and one far away, in the same call
    grasps = _grasp_set(shadow, np.stack([np.eye(3)] * 2), np.stack([-centre, far]), np.stack([q, q]))
    out = validate_grasps(shadow, obj, grasps, config=ValidationConfig(steps=30, settle_steps=2), device="cpu",
                          progress=False)
    assert abs(out.max_penetration[0] - depth) < 0.0005, out.max_penetration
    assert not out.sim_success[0] and not out.sim_success_strict[0]
    assert np.isnan(out.object_displacement[0])  # failed on penetration: not simulated
    assert out.max_penetration[1] == 0.0 and out.object_displacement[1] > 0.5  # simulated: fell


def test_many_world_backend_matches_mujoco_c(shadow, pinch, device):
    """MuJoCo Warp, many worlds per launch, on ``device`` (on CUDA: the simulation loop replayed from a CUDA graph,
    and also stepped live), against MuJoCo's C library on the CPU."""
    obj, g = pinch
    both = g.subset([0, 0])
    both.root_position[1] += np.array([0.0, 0.0, 0.3], np.float32)  # the second one far away
    cfg = ValidationConfig(steps=50)
    ref = validate_grasps(shadow, obj, both, config=dataclasses.replace(cfg, solver="mujoco_cpu"), device="cpu",
                          progress=False)
    runs = [dataclasses.replace(cfg, solver="mujoco_warp")]
    if device.startswith("cuda"):
        runs.append(dataclasses.replace(cfg, solver="mujoco_warp", cuda_graph=False))
    for run_cfg in runs:
        out = validate_grasps(shadow, obj, both, config=run_cfg, device=device, progress=False)
        np.testing.assert_array_equal(out.sim_success, [True, False])
        np.testing.assert_array_equal(out.sim_success_strict, ref.sim_success_strict)
        np.testing.assert_allclose(out.object_displacement, ref.object_displacement, rtol=0.02, atol=2e-4)
        np.testing.assert_allclose(out.object_rotation, ref.object_rotation, rtol=0.02, atol=0.3)


def test_point_jacobian_matches_finite_differences(shadow):
    rng = np.random.default_rng(0)
    q = shadow.joint_lower + (shadow.joint_upper - shadow.joint_lower) * rng.uniform(size=shadow.num_joints)
    point = np.array([0.003, -0.007, 0.01])
    for link in (FF_DISTAL, TH_DISTAL, 17):
        J = point_jacobian(shadow, q, link, point)
        num = np.zeros_like(J)
        for j in range(shadow.num_joints):
            e = np.zeros_like(q)
            e[j] = 1e-6
            num[:, j] = (points_in_world(shadow, q + e, [link], point[None])[0]
                         - points_in_world(shadow, q - e, [link], point[None])[0]) / 2e-6
        np.testing.assert_allclose(J, num, atol=1e-7)


def test_presqueeze_moves_contacts_into_the_object(shadow):
    q = 0.5 * (shadow.joint_lower + shadow.joint_upper)  # mid-range: no joint limit in the way
    links = np.array([FF_DISTAL, MF_DISTAL, TH_DISTAL])
    points = np.array([[0, -0.00705, 0.012], [0, -0.00705, 0.012], [-0.00918, 0, 0.013]])
    R, p = link_transforms(shadow, q)
    normals = -np.stack([R[k] @ n for k, n in zip(links, [[0, -1.0, 0], [0, -1.0, 0], [-1.0, 0, 0]])])  # object's
    target = presqueeze_targets(shadow, q, links, points, normals, 0.001)
    before = points_in_world(shadow, q, links, points)
    after = points_in_world(shadow, target, links, points)
    moved = np.einsum("ki,ki->k", after - before, normals)
    np.testing.assert_allclose(moved, -0.001, atol=1e-4)  # 1 mm into the object, to first order
    assert np.all(target >= shadow.joint_lower) and np.all(target <= shadow.joint_upper)
    # at a joint limit the step is clipped: the pinch's middle-finger MCP (MFJ2) sits at its upper limit and the
    # squeeze would flex it further
    R, p = link_transforms(shadow, PINCH_JOINTS)
    n_mf = -(R[MF_DISTAL] @ np.array([0, -1.0, 0]))
    step = presqueeze_targets(shadow, PINCH_JOINTS, links[1:2], points[1:2], n_mf[None], 0.001)
    assert PINCH_JOINTS[5] == shadow.joint_upper[5] and step[5] == shadow.joint_upper[5]
    assert np.any(step[4:8] != PINCH_JOINTS[4:8])  # the other middle-finger joints take the motion
    # no contacts: the joints stay (clipped to the limits)
    np.testing.assert_array_equal(presqueeze_targets(shadow, q, np.zeros(0, int), np.zeros((0, 3)),
                                                     np.zeros((0, 3)), 0.001), np.clip(q, shadow.joint_lower,
                                                                                        shadow.joint_upper))


def test_hand_surface_samples_lie_on_the_geoms(shadow):
    from dgn_warp.hands import GeomType
    from dgn_warp.hands.kinematics import quat_to_matrix

    links, pts, nrm = hand_surface_samples(shadow, 0.003)
    assert len(links) > 1000
    np.testing.assert_allclose(np.linalg.norm(nrm, axis=1), 1.0, atol=1e-9)
    # every sample is on the surface of some geom of its link (distance 0 to that geom's surface)
    best = np.full(len(pts), np.inf)
    for g in range(len(shadow.geom_names)):
        sel = links == shadow.geom_link[g]
        x = (pts[sel] - shadow.geom_pos[g]) @ quat_to_matrix(shadow.geom_quat[g])  # into the geom frame
        s = shadow.geom_size[g]
        if shadow.geom_type[g] == GeomType.CAPSULE:
            z = np.clip(x[:, 2], -s[1], s[1])
            d = np.abs(np.linalg.norm(x - np.stack([0 * z, 0 * z, z], 1), axis=1) - s[0])
        else:
            q = np.abs(x) - s[:3]
            d = np.abs(np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(1), 0))
        best[sel] = np.minimum(best[sel], d)
    assert best.max() < 1e-9


def test_config_and_solver_choice():
    with pytest.raises(ValueError):
        ValidationConfig(steps=0)
    with pytest.raises(ValueError):
        ValidationConfig(kp=-1.0)
    with pytest.raises(ValueError):
        ValidationConfig(solver="no-such-solver")
    assert ValidationConfig(solver="xpbd").solver is ValidationSolver.XPBD
    cfg = ValidationConfig()
    assert resolve_solver(cfg, "cpu", 3) == (ValidationSolver.MUJOCO_CPU, 1)
    assert resolve_solver(cfg, "cpu", 20) == (ValidationSolver.MUJOCO_WARP, 6 * 20)
    assert resolve_solver(cfg, "cpu", 1000) == (ValidationSolver.MUJOCO_WARP, 6 * 64)
    assert resolve_solver(dataclasses.replace(cfg, worlds_per_batch=7), "cpu", 1000)[1] == 6


def test_batched_presqueeze_matches_per_grasp_least_squares(shadow):
    """The vectorized pre-squeeze (one batched pseudo-inverse) against a per-grasp lstsq of the contacting rows."""
    from dgn_warp.validation_scene import presqueeze_targets_batched

    rng = np.random.default_rng(3)
    G, links = 6, np.array([0, 3, 4, 8, 12, 22])
    lo, hi = shadow.joint_lower, shadow.joint_upper
    q = lo + (hi - lo) * rng.uniform(0.2, 0.8, (G, shadow.num_joints))
    mask = rng.uniform(size=(G, len(links))) < 0.6
    mask[0] = False  # a grasp with no contact keeps its joints
    pts = rng.normal(scale=0.005, size=(G, len(links), 3))
    nrm = rng.normal(size=(G, len(links), 3))
    nrm /= np.linalg.norm(nrm, axis=2, keepdims=True)
    out = presqueeze_targets_batched(shadow, q, mask, links, pts, nrm, 0.001)
    for g in range(G):
        rows = [nrm[g, c] @ point_jacobian(shadow, q[g], int(links[c]), pts[g, c]) for c in np.flatnonzero(mask[g])]
        rows = [r for r in rows if np.linalg.norm(r) > 1e-9]
        dq = np.linalg.lstsq(np.array(rows), np.full(len(rows), -0.001), rcond=None)[0] if rows else 0.0
        np.testing.assert_allclose(out[g], np.clip(q[g] + dq, lo, hi), atol=1e-10)
        if rows:  # the step does what it is for: each contacting row moves by -depth (where no limit clips it)
            assert not np.allclose(out[g], q[g])


def test_protocols_and_the_dexgraspbench_preset():
    from dgn_warp.validation import ValidationProtocol, dexgraspbench_config, protocol_config

    assert ValidationConfig().protocol is ValidationProtocol.DEXGRASPNET
    assert protocol_config("strict").protocol is ValidationProtocol.STRICT
    assert protocol_config("strict").max_displacement == ValidationConfig().max_displacement  # same physics
    assert ValidationProtocol("dexgraspnet").success_field == "sim_success"
    assert ValidationProtocol.STRICT.success_field == ValidationProtocol.DEXGRASPBENCH.success_field \
        == "sim_success_strict"
    c = dexgraspbench_config()
    assert protocol_config("dexgraspbench") == c and c.protocol is ValidationProtocol.DEXGRASPBENCH
    # DexGraspBench config/task/eval.yaml, src/util/hand_util.py, src/task/eval_func/fc_mocap.py
    assert (c.object_mass, c.friction, c.torsional_friction) == (0.1, 0.6, 0.02)
    assert (c.max_displacement, c.max_rotation_deg, c.max_penetration) == (0.05, 15.0, 0.01)
    assert c.dt / c.substeps == pytest.approx(0.004) and c.steps * c.dt == pytest.approx(2.0)  # a 2 s hold
    assert c.gravity * c.object_mass == pytest.approx(1.0)  # the benchmark's force: 10 * obj_mass N
    assert c.pregrasp_steps * c.dt == pytest.approx(0.4) and c.squeeze_steps * c.dt == pytest.approx(0.4)
    assert c.settle_steps == c.pregrasp_steps + c.squeeze_steps and c.pregrasp_distance > 0
    assert (c.mujoco_cone, c.mujoco_impratio, c.contact_time_constant) == ("elliptic", 10.0, 0.0125)
    assert dexgraspbench_config(solver="mujoco_cpu").solver is ValidationSolver.MUJOCO_CPU
    with pytest.raises(ValueError):
        ValidationConfig(protocol="nope")
    with pytest.raises(ValueError):
        ValidationConfig(pregrasp_distance=0.005)  # a pregrasp needs closing steps
    with pytest.raises(ValueError):
        ValidationConfig(settle_steps=10, pregrasp_steps=8, squeeze_steps=8)
    with pytest.raises(ValueError):
        ValidationConfig(object_mass=0.0)


def test_dexgraspbench_protocol_pinch_holds_far_hand_fails(shadow, pinch):
    """The firm pinch holds under the DexGraspBench test (100 g, mu 0.6 / 0.02, pregrasp -> grasp -> squeeze,
    1 N along 6 directions for 2 s); the same hand 30 cm away does not."""
    from dgn_warp.grasps import DIRECTION_STEADY
    from dgn_warp.validation import dexgraspbench_config

    obj, g = pinch
    both = g.subset([0, 0])
    both.root_position[1] += np.array([0.0, 0.0, 0.3], np.float32)
    out = validate_grasps(shadow, obj, both, config=dexgraspbench_config(solver="mujoco_cpu"), device="cpu",
                          progress=False)
    assert out.sim_success_strict[0], (out.object_displacement, out.object_rotation)
    assert out.object_displacement[0] < 0.05 and out.object_rotation[0] < 15.0
    assert (out.direction_outcome[0] & DIRECTION_STEADY).all()
    assert not out.sim_success_strict[1] and not out.sim_success[1]
    assert out.object_displacement[1] > 0.05  # 1 N on 100 g for 2 s: it flew off
    assert not (out.direction_outcome[1] & DIRECTION_STEADY).any()


def test_object_mass_override_sets_the_mass(shadow, pinch):
    from dgn_warp.validation_scene import build_world

    obj, _ = pinch
    parts = Validator(shadow, obj, ValidationConfig()).object_parts
    for cfg, want in ((ValidationConfig(object_mass=0.1), 0.1), (ValidationConfig(torsional_friction=0.02), None)):
        _, layout = build_world(shadow, parts, cfg.scene_params())
        if want is not None:
            assert layout.object_mass == pytest.approx(want, rel=1e-4)
        else:  # from the density: 500 kg/m^3 times the box's volume
            assert layout.object_mass == pytest.approx(500.0 * np.prod(2 * obj.vertices.max(0)), rel=0.02)


@pytest.mark.parametrize("solver", ["mujoco_cpu", "mujoco_warp", "xpbd"])
def test_holding_the_object_while_the_hand_closes(shadow, pinch, solver):
    """The pinch's box moved 0.6 mm into the fingers: closing, they push it toward the thumb. Free, it is on its way
    by the end of the gravity-free settle; held, it is where it started (and is let go only with gravity). Every
    solver: the MuJoCo ones read the held generalized state, XPBD the body state."""
    obj, g = pinch
    shoved = g.subset([0])
    # the object frame is the box's: x runs from the fingers' face to the thumb's, so +x moves the fingers in
    shoved.root_position[0, 0] += 0.0006
    runs = {}
    for hold in (False, True):
        cfg = ValidationConfig(gravity=0.0, steps=1, hold_object_while_closing=hold, solver=solver)
        runs[hold] = validate_grasps(shadow, obj, shoved, config=cfg, device="cpu", progress=False)
    free, held = runs[False].object_displacement[0], runs[True].object_displacement[0]
    assert free > 1e-3, free  # [m] pushed during the settle (MuJoCo 1.7 mm, XPBD 1.2 mm when written)
    assert held < 0.5 * free, (held, free)  # only the one released step moves it (0.3 mm, 0.13 mm)
