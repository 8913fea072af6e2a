"""AnnealingConfig.snap_probability: a marked contact moves to the candidate of its own link nearest the object
surface. Checked against numpy forward kinematics and trimesh's signed distance, which share no code with the
kernels."""

import numpy as np
import pytest
import warp as wp


def _poses_near(shadow, obj, n, seed):
    """(n, D) poses from the pipeline's own initialization, pulled towards the object so fingers come close."""
    from dgn_warp.config import SynthesisConfig
    from dgn_warp.initialization import PalmAnchors, initial_poses
    from dgn_warp.random_streams import GraspKeys

    cfg = SynthesisConfig(num_grasps=n, seed=seed)
    anchors = PalmAnchors.build(obj, n, seed=seed, config=cfg.init)
    pose = initial_poses(shadow, anchors, GraspKeys.of(seed, np.arange(n)), cfg.init)
    pose[:, :3] *= 0.45  # the anchors sit 0.2 m out on the inflated hull: bring the hands to the object
    return pose.astype(np.float32)


def _candidate_distances(shadow, obj, pose):
    """(n, K) [m] |signed distance| of every contact candidate to the object, by numpy FK and trimesh."""
    import trimesh

    from dgn_warp.hands.kinematics import link_transforms
    from dgn_warp.pose import split_pose

    position, rotation, joints = split_pose(pose.astype(np.float64))
    R, p = link_transforms(shadow, joints, rotation, position)
    cl = shadow.contact_link
    pts = np.einsum("nkij,kj->nki", R[:, cl], shadow.contact_point) + p[:, cl]
    mesh = trimesh.Trimesh(obj.vertices, obj.faces)
    n, k = pts.shape[:2]
    return np.abs(trimesh.proximity.signed_distance(mesh, pts.reshape(-1, 3))).reshape(n, k)


def test_marked_contacts_move_to_their_links_nearest_candidate(shadow, device):
    from dgn_warp.grasp_energy import GraspEnergy
    from dgn_warp.hand_arrays import HandArrays
    from dgn_warp.object_arrays import ObjectArrays
    from dgn_warp.objects import load_object
    from dgn_warp.sampling import sample_surface_points

    obj = load_object("mug", scale=0.1)
    n, K = 12, len(shadow.contact_link)
    pose = _poses_near(shadow, obj, n, seed=3)
    rng = np.random.default_rng(0)
    start = rng.integers(0, K, size=(n, 4))
    marked = rng.random((n, 4)) < 0.5
    marked[0] = True  # every slot of one grasp, and none of another
    marked[1] = False
    idx = np.where(marked, -(start + 1), start).astype(np.int32)

    energy = GraspEnergy(HandArrays.upload(shadow, device),
                         ObjectArrays.upload(obj, sample_surface_points(obj, 500, seed=0), device), n, 4,
                         snap_contacts=True)
    contact_idx = wp.array(idx, dtype=int, device=device)
    energy.forward(wp.array(pose, dtype=float, device=device), contact_idx)
    got = contact_idx.numpy()

    np.testing.assert_array_equal(got[~marked], start[~marked])  # unmarked slots are left alone
    dist = _candidate_distances(shadow, obj, pose)
    cl = shadow.contact_link
    for g, s in zip(*np.nonzero(marked)):
        k0, k = start[g, s], got[g, s]
        assert cl[k] == cl[k0], "a snapped contact left its link"
        same_link = np.flatnonzero(cl == cl[k0])
        # the kernel's distance is float32 against trimesh's float64: a tie within 20 um may go either way
        assert dist[g, k] <= dist[g, same_link].min() + 2e-5, (g, s, dist[g, k], dist[g, same_link].min())
    # not vacuous: most marked contacts do move, and the move brings them closer
    moved = marked & (got != start)
    assert moved.sum() > 0.5 * marked.sum()
    assert (dist[np.nonzero(moved)[0], got[moved]] < dist[np.nonzero(moved)[0], start[moved]]).all()


def test_synthesis_with_snapping_brings_contacts_closer(shadow, device):
    """Every contact marked every step (snap_probability 1) through synthesize: the indices stay valid
    candidates, and after the same short run the contacts are nearer the surface than without snapping."""
    from dgn_warp.annealing import AnnealingConfig
    from dgn_warp.config import SynthesisConfig
    from dgn_warp.objects import load_object
    from dgn_warp.pipeline.synthesizer import synthesize

    obj = load_object("box", scale=0.1)
    runs = {}
    for p in (0.0, 1.0):
        cfg = SynthesisConfig(num_grasps=32, seed=4, annealing=AnnealingConfig(steps=150, snap_probability=p))
        runs[p] = synthesize(shadow, obj, cfg, device=device, progress=False)
    idx = runs[1.0].contact_indices
    assert idx.min() >= 0 and idx.max() < len(shadow.contact_link)
    far = {p: float(np.median(r.grasps.contact_distance_max)) for p, r in runs.items()}
    assert far[1.0] < far[0.0], far


def test_snap_probability_is_checked():
    from dgn_warp.annealing import AnnealingConfig

    for bad in (-0.1, 1.5, float("nan")):
        with pytest.raises(ValueError, match="snap_probability"):
            AnnealingConfig(snap_probability=bad)
