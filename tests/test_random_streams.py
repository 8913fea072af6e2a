"""Keyed random streams: a grasp's draws depend on its key alone, and look like independent uniform/normal samples."""

import numpy as np

from dgn_warp.random_streams import GraspKeys, Stream, job_key, job_stream_seed


def test_draws_depend_on_the_grasp_index_not_on_the_other_grasps_drawn_with_it():
    job = job_key(0, "mug", 0.06)
    every = GraspKeys.of(job, np.arange(10))
    some = GraspKeys.of(job, [7, 2])
    np.testing.assert_array_equal(some.uniform(Stream.INITIAL_POSE_UNIFORM, 5),
                                  every.uniform(Stream.INITIAL_POSE_UNIFORM, 5)[[7, 2]])
    np.testing.assert_array_equal(some.kernel_seed(Stream.METROPOLIS), every.kernel_seed(Stream.METROPOLIS)[[7, 2]])
    # the first draws of a stream do not change when more are drawn
    np.testing.assert_array_equal(every.bits(Stream.INITIAL_CONTACTS, 8)[:, :3], every.bits(Stream.INITIAL_CONTACTS, 3))


def test_jobs_differ_by_seed_object_and_exact_scale():
    keys = {job_key(0, "mug", 0.06), job_key(1, "mug", 0.06), job_key(0, "mug2", 0.06),
            job_key(0, "mug", 0.06 + 1e-12)}
    assert len(keys) == 4
    assert job_key(0, "mug", 0.06) == job_key(0, "mug", 0.06)
    assert job_stream_seed(job_key(0, "mug", 0.06), Stream.PALM_ANCHORS) >= 0


def test_distributions_and_independence_of_streams():
    keys = GraspKeys.of(job_key(3, "box", 0.1), np.arange(20000))
    u = keys.uniform(Stream.INITIAL_POSE_UNIFORM, 4)
    assert u.min() >= 0.0 and u.max() < 1.0
    assert abs(u.mean() - 0.5) < 0.005 and abs(u.var() - 1 / 12) < 0.002
    z = keys.normal(Stream.INITIAL_POSE_NORMAL, 4)
    assert abs(z.mean()) < 0.01 and abs(z.std() - 1.0) < 0.01
    assert abs(np.mean(np.abs(z) < 1.0) - 0.6827) < 0.01
    other = keys.uniform(Stream.INITIAL_CONTACTS, 4)
    assert abs(np.corrcoef(u.ravel(), other.ravel())[0, 1]) < 0.01  # streams are uncorrelated
    assert abs(np.corrcoef(u[:-1, 0], u[1:, 0])[0, 1]) < 0.02  # and so are neighbouring grasps
    k = keys.integers(Stream.INITIAL_CONTACTS, 4, 140)
    assert k.min() == 0 and k.max() == 139
    counts = np.bincount(k.ravel(), minlength=140)
    assert counts.min() > 0.8 * counts.mean()
    seeds = keys.kernel_seed(Stream.CONTACT_RESAMPLING)
    assert seeds.dtype == np.int32 and len(np.unique(seeds)) == len(seeds)
    assert not np.array_equal(seeds, keys.kernel_seed(Stream.METROPOLIS))
