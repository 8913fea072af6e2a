"""End-to-end synthesis on two objects, checked against independent geometry (numpy FK + trimesh)."""

import numpy as np
import pytest
import trimesh

from dgn_warp.annealing import AnnealingConfig
from dgn_warp.config import SynthesisConfig
from dgn_warp.hands import GeomType
from dgn_warp.hands.kinematics import link_transforms, quat_to_matrix
from dgn_warp.objects import load_object
from dgn_warp.sampling import sample_surface_points
from dgn_warp.pose import grasp_poses, split_pose
from dgn_warp.pipeline.synthesizer import synthesize


def _hand_signed_distance(hand, joints, R0, p0, points):
    """Reference hand SDF in numpy: min over capsules and boxes, negative inside."""
    R, p = link_transforms(hand, joints, R0, p0)
    best = np.full(len(points), np.inf)
    for g in range(len(hand.geom_names)):
        li = hand.geom_link[g]
        Rg = R[li] @ quat_to_matrix(hand.geom_quat[g])
        c = R[li] @ hand.geom_pos[g] + p[li]
        local = (points - c) @ Rg
        s = hand.geom_size[g]
        if hand.geom_type[g] == GeomType.CAPSULE:
            z = np.clip(local[:, 2], -s[1], s[1])
            d = np.linalg.norm(local - np.stack([0 * z, 0 * z, z], 1), axis=1) - s[0]
        else:
            q = np.abs(local) - s
            d = np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)
        best = np.minimum(best, d)
    return best


@pytest.mark.parametrize("name", ["bottle", "box"])
def test_end_to_end_kept_grasps_touch_and_do_not_penetrate(shadow, name, device):
    obj = load_object(name, scale=0.1)
    # This test checks the geometry of the kept grasps, not the pass rate (benchmarks/synthesis_quality.py does).
    # At ~15-20 % per grasp, 16 grasps kept 3 or more for some seeds and toolchains only, and any change of float
    # rounding (CUDA's unordered atomics, another Warp, a reordered sum) moves the trajectories. 64 grasps keep 3 or
    # more at 15 % with probability 0.9997, and cost about what 16 did before the BVH-culled E_pen.
    n = 64
    cfg = SynthesisConfig(num_grasps=n, seed=5, annealing=AnnealingConfig(steps=1500))
    result = synthesize(shadow, obj, cfg, device=device, progress=False)
    g = result.grasps
    assert len(g) == n
    kept = np.flatnonzero(g.passed_filter)
    assert len(kept) >= 3, f"only {len(kept)} of {n} grasps passed the filter"

    mesh = trimesh.Trimesh(obj.vertices, obj.faces)
    surface = sample_surface_points(obj, 2000, seed=5)
    root, R, joints = split_pose(grasp_poses(g))
    for i in kept:
        # contact points: recomputed from the candidates with numpy FK, then measured with trimesh
        Rl, pl = link_transforms(shadow, joints[i], R[i], root[i])
        idx = result.contact_indices[i]
        li = shadow.contact_link[idx]
        x = np.einsum("kij,kj->ki", Rl[li], shadow.contact_point[idx]) + pl[li]
        np.testing.assert_allclose(x, result.contact_points[i], atol=1e-4)
        d = np.abs(trimesh.proximity.signed_distance(mesh, x))
        assert d.max() < 0.005, f"grasp {i}: a contact is {1000 * d.max():.1f} mm from the surface"
        # penetration of object surface points into the hand, with an independent hand SDF
        depth = np.maximum(-_hand_signed_distance(shadow, joints[i], R[i], root[i], surface), 0).max()
        assert depth < 0.005, f"grasp {i}: penetration {1000 * depth:.1f} mm"


def test_batches_are_concatenated_in_order(shadow):
    obj = load_object("box", scale=0.05)
    cfg = SynthesisConfig(num_grasps=5, batch_size=2, seed=3, annealing=AnnealingConfig(steps=5))
    res = synthesize(shadow, obj, cfg, device="cpu", progress=False)
    g = res.grasps
    assert len(g) == 5 and res.contact_points.shape == (5, 4, 3)
    for name in ("root_position", "root_orientation", "joint_positions", "energy", "passed_filter",
                 "contact_distance_max", "max_penetration", "sim_success", "q1"):
        assert len(getattr(g, name)) == 5, name
    assert all(len(v) == 5 for v in g.terms.values())
    # batches start from different initial poses
    assert len(np.unique(np.round(g.root_position, 5), axis=0)) == 5


def _same_grasps(a, b):
    for name in ("root_position", "root_orientation", "joint_positions", "energy", "passed_filter",
                 "contact_distance_max", "max_penetration"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    for k in a.terms:
        np.testing.assert_array_equal(a.terms[k], b.terms[k], err_msg=k)


def test_results_do_not_depend_on_the_batch_size(shadow):
    """Each grasp draws from streams keyed by (seed, object, scale, index): batching changes nothing (CPU)."""
    obj = load_object("box", scale=0.05)
    cfg = SynthesisConfig(num_grasps=5, seed=3, annealing=AnnealingConfig(steps=12))
    whole = synthesize(shadow, obj, cfg, device="cpu", progress=False)
    split = synthesize(shadow, obj, cfg.replace(batch_size=2), device="cpu", progress=False)
    _same_grasps(whole.grasps, split.grasps)
    np.testing.assert_array_equal(whole.contact_indices, split.contact_indices)
    # the key includes the object's code: another name for the same mesh gives other grasps
    other = synthesize(shadow, obj, cfg, device="cpu", progress=False, code="box_copy")
    assert not np.array_equal(other.grasps.root_position, whole.grasps.root_position)


def test_a_short_run_on_a_3mm_plate_keeps_some_grasps(shadow, tmp_path):
    """The thin-shape guard: 32 grasps x 2000 steps on a disc 12 cm across and 3 mm thick keep some grasps.
    Measured with this toolchain: 7 of 32 (5 with the anchors on the bare hull, so this guards against thin
    shapes breaking, not for the initialization's gain, which test_initialization checks); the bound leaves room
    for another toolchain's trajectories (the annealer is chaotic)."""
    path = tmp_path / "plate3mm.stl"
    trimesh.creation.cylinder(radius=0.06, height=0.003, sections=96).export(path)
    obj = load_object(str(path), scale=0.06)
    assert np.ptp(obj.vertices, axis=0).min() < 0.0031
    g = synthesize(shadow, obj, SynthesisConfig(num_grasps=32, annealing=AnnealingConfig(steps=2000)),
                   device="cpu", progress=False).grasps
    assert g.passed_filter.sum() >= 2, f"{g.passed_filter.sum()} of 32 grasps passed the filter on the plate"


def test_the_closure_test_drops_exactly_the_kept_grasps_without_force_closure(shadow):
    """FilterConfig(closure_friction=0.5) changes no pose: it runs after the other filter tests, on the grasps that
    pass them, and keeps those whose touching links' contacts have Q1 > 0 at that friction (GraspSet.closure_q1,
    the same Q1 validation's metric computes at that friction)."""
    from dgn_warp.filter import FilterConfig
    from dgn_warp.pipeline.validator import with_q1

    obj = load_object("bottle", scale=0.1)
    cfg = SynthesisConfig(num_grasps=48, seed=5, annealing=AnnealingConfig(steps=1500))
    plain = synthesize(shadow, obj, cfg, device="cpu", progress=False).grasps
    closed = synthesize(shadow, obj, cfg.replace(filter=FilterConfig(closure_friction=0.5)), device="cpu",
                        progress=False).grasps
    np.testing.assert_array_equal(closed.joint_positions, plain.joint_positions)
    assert np.isnan(plain.closure_q1).all()
    tested = np.isfinite(closed.closure_q1)
    np.testing.assert_array_equal(tested, plain.passed_filter)
    assert tested.sum() >= 3
    np.testing.assert_array_equal(closed.passed_filter, plain.passed_filter & (closed.closure_q1 > 0))
    q1 = with_q1(shadow, obj, plain, plain.passed_filter, friction=0.5).q1
    np.testing.assert_allclose(closed.closure_q1[tested], q1[tested], rtol=1e-6)
    assert (closed.closure_q1[tested] >= 0).all()


@pytest.mark.parametrize("seed", [0, 1])
def test_e_pen_samples_the_object_apart_from_the_validators_gate(shadow, seed):
    """E_pen's object surface samples come from their own random stream, never the bare seed: the validator's
    penetration gate samples the surface with seed 0 (``Validator``'s default), and a synthesis at seed 0 with the
    same 2000 points would keep grasps pressed between them that the gate, blind at the same places, then passes.
    The samples are the same for the same job and differ between seeds."""
    from dgn_warp.pipeline.synthesizer import Synthesizer
    from dgn_warp.validation import ValidationConfig

    obj = load_object("mug")
    cfg = SynthesisConfig(num_grasps=2, seed=seed)
    points = Synthesizer(shadow, obj, cfg, device="cpu").object_arrays.surface_points.numpy()
    gate = sample_surface_points(obj, ValidationConfig().surface_points, seed=0)
    assert points.shape == gate.shape
    # nearest gate point to each E_pen point: a shared set would put every one at distance 0
    nearest = np.min(np.linalg.norm(points[:, None, :] - gate[None, :, :].astype(np.float32), axis=2), axis=1)
    assert np.mean(nearest < 1e-6) < 0.01, np.mean(nearest < 1e-6)
    again = Synthesizer(shadow, obj, cfg, device="cpu").object_arrays.surface_points.numpy()
    np.testing.assert_array_equal(points, again)
    other = SynthesisConfig(num_grasps=2, seed=seed + 2)
    other_points = Synthesizer(shadow, obj, other, device="cpu").object_arrays.surface_points.numpy()
    assert not np.array_equal(points, other_points)
