"""The annealer's contact resampling kernel: distinct contacts stay distinct, every candidate stays reachable."""

import numpy as np
import warp as wp

from dgn_warp.kernels.annealing import resample_contacts
from dgn_warp.random_streams import GraspKeys, Stream


def _resample(device, current, steps, num_candidates, distinct, probability=1.0):
    """Run ``steps`` resampling steps from ``current`` (n, c), each proposal becoming the next current."""
    n = current.shape[0]
    cur = wp.array(current.astype(np.int32), dtype=int, device=device)
    prop = wp.zeros_like(cur)
    seed = wp.array(GraspKeys.of(5, np.arange(n)).kernel_seed(Stream.CONTACT_RESAMPLING), dtype=int, device=device)
    seen = []
    for s in range(steps):
        step = wp.array([s], dtype=int, device=device)
        wp.launch(resample_contacts, dim=n, device=device,
                  inputs=[probability, probability, steps, num_candidates, distinct, 0.0, cur, step, seed],
                  outputs=[prop])
        wp.copy(cur, prop)
        seen.append(prop.numpy().copy())
    return np.stack(seen)  # (steps, n, c)


def test_distinct_contacts_stay_distinct_and_cover_the_candidates(device):
    keys = GraspKeys.of(5, np.arange(64))
    start = keys.distinct_integers(Stream.INITIAL_CONTACTS, 4, 6)
    assert all(len(set(r)) == 4 for r in start)
    seen = _resample(device, start, 200, 6, True)  # 4 of only 6 candidates: collisions would be frequent
    assert all(len(set(row)) == 4 for row in seen.reshape(-1, 4)), "a grasp repeated a contact"
    assert seen.min() >= 0 and seen.max() < 6
    counts = np.bincount(seen.reshape(-1), minlength=6)
    assert counts.min() > 0.8 * counts.mean(), counts  # every candidate drawn about equally often


def test_with_replacement_repeats_happen(device):
    """The reference's sampling (distinct off) does repeat contacts: the test above is not vacuous."""
    start = GraspKeys.of(5, np.arange(64)).distinct_integers(Stream.INITIAL_CONTACTS, 4, 6)
    seen = _resample(device, start, 50, 6, False)
    assert np.mean([len(set(row)) < 4 for row in seen.reshape(-1, 4)]) > 0.5


def test_resampling_probability_zero_keeps_contacts(device):
    start = GraspKeys.of(5, np.arange(8)).distinct_integers(Stream.INITIAL_CONTACTS, 4, 140)
    seen = _resample(device, start, 5, 140, True, probability=0.0)
    np.testing.assert_array_equal(seen[-1], start)


def test_synthesis_with_distinct_contacts_ends_with_distinct_contacts(shadow, device):
    """AnnealingConfig(distinct_contacts=True) through synthesize: the initial draw and every resampling keep
    each grasp's contacts distinct candidates, to the end of the run."""
    from dgn_warp.annealing import AnnealingConfig
    from dgn_warp.config import SynthesisConfig
    from dgn_warp.objects import load_object
    from dgn_warp.pipeline.synthesizer import synthesize

    cfg = SynthesisConfig(num_grasps=8, seed=1, annealing=AnnealingConfig(steps=60, distinct_contacts=True))
    result = synthesize(shadow, load_object("box", scale=0.1), cfg, device=device, progress=False)
    idx = result.contact_indices
    assert idx.shape == (8, 4)
    assert all(len(set(row)) == 4 for row in idx.tolist()), idx


def _short_run(shadow, device, **refine):
    """8 grasps on the box after 80 annealing steps (too few for the contacts to reach the surface), with the
    refinement options ``refine`` (AnnealingConfig fields); the GraspSet and the final contact indices."""
    from dgn_warp.annealing import AnnealingConfig
    from dgn_warp.config import SynthesisConfig
    from dgn_warp.objects import load_object
    from dgn_warp.pipeline.synthesizer import synthesize

    cfg = SynthesisConfig(num_grasps=8, seed=2, annealing=AnnealingConfig(steps=80, **refine))
    result = synthesize(shadow, load_object("box", scale=0.1), cfg, device=device, progress=False)
    return result.grasps, result.contact_indices


def test_refinement_pulls_contacts_in_and_never_raises_the_energy(shadow, device):
    """AnnealingConfig.refine_steps: the same annealed grasps (the refinement comes after the annealing), then
    gradient steps with the contacts held. Each grasp's energy is no higher than without the refinement (the
    lowest-energy pose is kept, the accepted one included), the contacts are the annealer's, and the contacts end
    closer to the surface; weighting E_dis up pulls them closer still."""
    before, idx_before = _short_run(shadow, device)
    after, idx_after = _short_run(shadow, device, refine_steps=150, refine_step_size=2e-4)
    np.testing.assert_array_equal(idx_after, idx_before)  # no resampling during the refinement
    assert np.all(after.energy <= before.energy), (after.energy, before.energy)
    assert np.mean(after.energy) < 0.9 * np.mean(before.energy), (after.energy, before.energy)
    cd0, cd1 = before.contact_distance_max, after.contact_distance_max
    assert np.mean(cd1) < 0.8 * np.mean(cd0), (cd0, cd1)
    weighted, _ = _short_run(shadow, device, refine_steps=150, refine_step_size=2e-4, refine_distance_weight=10.0)
    assert np.mean(weighted.contact_distance_max) < np.mean(cd1), (weighted.contact_distance_max, cd1)


def test_refinement_off_leaves_the_run_bit_identical(shadow, device):
    """refine_steps=0 (the default) runs no refinement, whatever its other fields say: the arrays equal those of a
    plain AnnealingConfig bit for bit on the CPU (the golden test pins the plain run itself). On CUDA two runs of one
    config already differ in the last digits, because float atomic sums there have no fixed order (measured on an
    H200: one grasp of 8 off by 9e-6 m after 80 steps), so there the floats agree to 1e-4 (the energy to 1e-5 of
    itself) and the rest exactly."""
    plain, idx_plain = _short_run(shadow, device)
    off, idx_off = _short_run(shadow, device, refine_steps=0, refine_step_size=5e-4, refine_distance_weight=10.0)
    np.testing.assert_array_equal(idx_off, idx_plain)
    np.testing.assert_array_equal(off.passed_filter, plain.passed_filter)
    for name in ("root_position", "root_orientation", "joint_positions", "energy", "contact_distance_max",
                 "max_penetration"):
        if device == "cpu":
            np.testing.assert_array_equal(getattr(off, name), getattr(plain, name), err_msg=name)
        else:
            # the energy (10-30 here) to 1e-5 of itself: an H100 gave 20.39349 against 20.39336 (6.5e-6)
            np.testing.assert_allclose(getattr(off, name), getattr(plain, name), rtol=1e-5, atol=1e-4, err_msg=name)


def test_refinement_fields_are_checked():
    import pytest

    from dgn_warp.annealing import AnnealingConfig

    for bad in ({"refine_steps": -1}, {"refine_steps": 2.5}, {"refine_step_size": 0.0},
                {"refine_distance_weight": 0.5}):
        with pytest.raises(ValueError):
            AnnealingConfig(**bad)
