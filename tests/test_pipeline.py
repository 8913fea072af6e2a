"""The pipeline's config -> object -> result: a Synthesizer and a Validator keep their buffers across calls, give
the same results every call, and return new result objects instead of changing their inputs."""

import numpy as np
import pytest

from dgn_warp.annealing import AnnealingConfig
from dgn_warp.config import SynthesisConfig
from dgn_warp.objects import load_object
from dgn_warp.pipeline.synthesizer import SynthesisResult, Synthesizer, synthesize
from dgn_warp.pipeline.validator import ValidationResult, Validator, validate_grasps, with_q1
from dgn_warp.validation import ValidationConfig, ValidationProtocol, ValidationSolver


@pytest.fixture(scope="module")
def mug():
    return load_object("mug", scale=0.1)


@pytest.fixture(scope="module")
def synthesized(shadow, mug):
    cfg = SynthesisConfig(num_grasps=5, batch_size=3, seed=1, annealing=AnnealingConfig(steps=20))
    synth = Synthesizer(shadow, mug, cfg, device="cpu")
    return synth, synth.run(progress=False)


def _arrays(g):
    return {"root_position": g.root_position, "joint_positions": g.joint_positions, "energy": g.energy,
            "passed_filter": g.passed_filter, **{f"terms.{k}": v for k, v in g.terms.items()}}


def test_a_synthesizer_keeps_its_buffers_and_gives_the_same_grasps_every_run(shadow, mug, synthesized):
    synth, first = synthesized
    assert isinstance(first, SynthesisResult) and len(first.grasps) == 5
    optimizers = dict(synth._optimizers)
    assert sorted(optimizers) == [2, 3]  # one buffer set per batch shape: full batches and the last one
    again = synth.run(progress=False)
    assert all(synth._optimizers[n] is opt for n, opt in optimizers.items())  # nothing reallocated
    one_shot = synthesize(shadow, mug, synth.config.replace(batch_size=None), device="cpu", progress=False)
    for name, value in _arrays(first.grasps).items():
        np.testing.assert_array_equal(_arrays(again.grasps)[name], value, err_msg=name)
        np.testing.assert_array_equal(_arrays(one_shot.grasps)[name], value, err_msg=name)
    np.testing.assert_array_equal(again.contact_indices, first.contact_indices)


def test_a_synthesis_result_keeps_seconds_apart_from_sizes(synthesized):
    synth, first = synthesized
    assert set(first.timings) == {"setup", "init", "optimize", "evaluate"}
    assert all(isinstance(v, float) and v >= 0.0 for v in first.timings.values())
    assert first.timings["setup"] > 0.0
    assert synth.run(progress=False).timings["setup"] == 0.0  # built once: counted in the first result only
    assert first.batch_size == 3 and isinstance(first.bytes_per_grasp, int) and first.bytes_per_grasp > 0


def test_a_validator_returns_new_grasps_with_q1_and_reuses_its_model(shadow, mug, synthesized):
    _, first = synthesized
    grasps = first.grasps
    before = {k: np.array(getattr(grasps, k)) for k in ("sim_success", "object_displacement", "q1")}
    mask = np.array([True, True, False, False, False])
    cfg = ValidationConfig(steps=10, settle_steps=2, solver=ValidationSolver.MUJOCO_CPU,
                           protocol=ValidationProtocol.STRICT)
    validator = Validator(shadow, mug, cfg, device="cpu")
    result = validator.validate(grasps, mask=mask, progress=False)
    assert isinstance(result, ValidationResult) and result.grasps is not grasps
    for k, v in before.items():  # the input is untouched
        np.testing.assert_array_equal(getattr(grasps, k), v)
    np.testing.assert_array_equal(result.selected, mask)
    assert not result.simulated[~mask].any()
    assert (result.simulated == (mask & (result.grasps.max_penetration <= cfg.max_penetration))).all()
    assert np.isfinite(result.grasps.object_displacement[result.simulated]).all()
    assert np.isnan(result.grasps.object_displacement[~mask]).all()
    assert result.solver is (ValidationSolver.MUJOCO_CPU if result.simulated.any() else None)
    np.testing.assert_array_equal(result.success, result.grasps.sim_success_strict)  # the protocol's field
    # Q1 for every selected grasp, the pipeline's Q1 = with_q1's, none for the others
    assert np.isfinite(result.grasps.q1[mask]).all() and np.isnan(result.grasps.q1[~mask]).all()
    np.testing.assert_array_equal(result.grasps.q1, with_q1(shadow, mug, grasps, mask).q1)
    assert set(result.timings) == {"setup", "penetration", "simulate", "q1"}
    # a second call reuses the object's arrays and the Newton model, and agrees
    again = validator.validate(grasps, mask=mask, progress=False)
    assert len(validator._runners) == (1 if result.simulated.any() else 0)
    np.testing.assert_array_equal(again.grasps.object_displacement, result.grasps.object_displacement)
    # the one-shot form: the same simulation, no Q1
    plain = validate_grasps(shadow, mug, grasps, config=cfg, device="cpu", progress=False, mask=mask)
    np.testing.assert_array_equal(plain.object_displacement, result.grasps.object_displacement)
    np.testing.assert_array_equal(plain.q1, grasps.q1)
