"""Energy terms as components: the total is each term's value times its weight, a new term is one class that plugs
into GraspEnergy (its value, weight and gradient), and the filter reads the terms' own thresholds."""

import dataclasses
from typing import ClassVar

import numpy as np
import pytest
import trimesh
import warp as wp

from dgn_warp.config import SynthesisConfig
from dgn_warp.energy_terms import DEFAULT_TERMS, ENERGY_TERMS, EnergyTerm, ForceClosure, Penetration
from dgn_warp.filter import filter_term_failures, filter_terms, passes_filter
from dgn_warp.grasp_energy import GraspEnergy
from dgn_warp.hand_arrays import HandArrays
from dgn_warp.initialization import InitConfig, PalmAnchors, initial_poses
from dgn_warp.object_arrays import ObjectArrays
from dgn_warp.random_streams import GraspKeys


@wp.kernel
def _root_height(
    # Inputs:
    pose_in: wp.array2d[float],  # (n_grasp, D)
    # Outputs:
    value_out: wp.array[float],  # (n_grasp,) [m], accumulated
):
    g = wp.tid()
    wp.atomic_add(value_out, g, pose_in[g, 2])


@dataclasses.dataclass(frozen=True, kw_only=True)
class RootHeight(EnergyTerm):
    """A toy term: the palm root's z [m]. Adding a term takes this much."""

    name: ClassVar[str] = "E_height"
    unit: ClassVar[str] = "m"
    weight: float = 3.0

    def launch(self, energy, value, buffers, pose, contact_idx, tape) -> None:
        wp.launch(_root_height, dim=energy.n_grasp, device=energy.device, inputs=[pose], outputs=[value])


@pytest.fixture
def setup(shadow, device):
    mesh = trimesh.creation.box((0.08, 0.06, 0.1))
    obj = ObjectArrays(mesh.vertices, mesh.faces, trimesh.sample.sample_surface(mesh, 300, seed=0)[0], device)
    # anchors on the bare hull (hull_inflation=0): the pose this test was tuned on, penetration active
    anchors = PalmAnchors.build(mesh, 3, seed=1, config=InitConfig(hull_inflation=0.0))
    pose = initial_poses(shadow, anchors, GraspKeys.of(1, np.arange(3))).astype(np.float32)
    pose[:, :3] *= 0.5  # pulled in: contacts, penetration active
    contacts = np.array([[3, 40, 77, 130], [10, 55, 91, 139], [0, 20, 60, 100]], np.int32)
    return HandArrays.upload(shadow, device), obj, pose, contacts


def _run(setup, terms, device):
    hand, obj, p0, c0 = setup
    E = GraspEnergy(hand, obj, len(p0), 4, terms)
    pose = wp.array(p0, dtype=float, device=device, requires_grad=True)
    tape = wp.Tape()
    with tape:
        E.forward(pose, wp.array(c0, dtype=int, device=device), tape)
    tape.backward(grads={E.energy: E.ones})
    return E, pose.grad.numpy().copy()


def test_the_energy_is_the_weighted_sum_of_the_terms(setup, device):
    E, _ = _run(setup, DEFAULT_TERMS, device)
    values = E.terms_numpy()
    assert list(values) == list(ENERGY_TERMS)
    want = sum(t.weight * values[t.name].astype(np.float64) for t in DEFAULT_TERMS)
    np.testing.assert_allclose(E.energy.numpy(), want, rtol=1e-5)
    # a weight is the term's own: dropping penetration's weight removes exactly its share
    no_pen = tuple(Penetration(weight=0.0) if t.name == "E_pen" else t for t in DEFAULT_TERMS)
    E0, _ = _run(setup, no_pen, device)
    assert values["E_pen"].max() > 0
    np.testing.assert_allclose(E0.energy.numpy(), want - 100.0 * values["E_pen"], rtol=1e-4, atol=1e-5)


def test_a_new_term_is_one_class_with_its_value_weight_and_gradient(setup, device):
    base, grad0 = _run(setup, DEFAULT_TERMS, device)
    E, grad = _run(setup, (*DEFAULT_TERMS, RootHeight()), device)
    z = setup[2][:, 2]
    np.testing.assert_array_equal(E.values["E_height"].numpy(), z)
    np.testing.assert_allclose(E.energy.numpy(), base.energy.numpy() + 3.0 * z, rtol=1e-5, atol=1e-6)
    extra = grad - grad0  # d(3 z)/d pose: 3 on the root's z, nothing elsewhere
    np.testing.assert_allclose(extra[:, 2], 3.0, rtol=1e-5)
    np.testing.assert_allclose(np.delete(extra, 2, axis=1), 0.0, atol=1e-5)


def test_a_synthesis_config_needs_every_stored_term_once():
    with pytest.raises(ValueError, match="one each of"):
        SynthesisConfig(terms=DEFAULT_TERMS[:-1])
    with pytest.raises(ValueError, match="one each of"):
        SynthesisConfig(terms=(*DEFAULT_TERMS, RootHeight()))  # a GraspSet and a stage carry ENERGY_TERMS only
    with pytest.raises(ValueError, match="distinct"):
        SynthesisConfig(terms=(*DEFAULT_TERMS, ForceClosure()))
    with pytest.raises(ValueError, match="non-negative"):
        SynthesisConfig(terms=(ForceClosure(weight=-1.0), *DEFAULT_TERMS[1:]))


def test_with_term_replaces_one_terms_fields_and_checks_them():
    """SynthesisConfig.with_term changes the named term only, in place in the order; an unknown name, or a value the
    term refuses, is a ValueError. from_settings is synth's config: its fc_friction is that term's friction, 0.5 by
    default (the default terms), None for the reference's E_fc."""
    config = SynthesisConfig().with_term("E_fc", friction=0.5, load=0.25)
    assert [t.name for t in config.terms] == list(ENERGY_TERMS)
    assert (config.terms[0].friction, config.terms[0].load) == (0.5, 0.25)
    assert config.terms[1:] == DEFAULT_TERMS[1:]
    with pytest.raises(ValueError, match="no energy term 'E_nope'"):
        SynthesisConfig().with_term("E_nope", weight=2.0)
    with pytest.raises(ValueError, match="friction"):
        SynthesisConfig().with_term("E_fc", friction=-1.0)
    settings = dict(num_grasps=8, steps=100, seed=3, batch_size=4, closure_friction=0.5)
    plain = SynthesisConfig.from_settings(**settings)
    gravity = SynthesisConfig.from_settings(**settings, fc_friction=0.6)
    reference = SynthesisConfig.from_settings(**settings, fc_friction=None)
    assert plain.terms == DEFAULT_TERMS and DEFAULT_TERMS[0].friction == 0.5
    assert gravity == plain.with_term("E_fc", friction=0.6) and reference.terms[0].friction is None
    assert (plain.num_grasps, plain.annealing.steps, plain.seed, plain.batch_size, plain.filter.closure_friction) == (
        8, 100, 3, 4, 0.5)


def test_term_options_out_of_range_are_refused():
    from dgn_warp.energy_terms import Penetration

    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="Penetration.point_area"):
            Penetration(point_area=bad)
    assert Penetration(point_area=5.17e-5).point_area == 5.17e-5
    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="Penetration.surface_weight"):
            Penetration(surface_weight=bad)
    for bad in (0.5, float("nan")):
        with pytest.raises(ValueError, match="ForceClosure.force_ratio"):
            ForceClosure(force_ratio=bad)


def test_the_filter_reads_each_terms_threshold():
    n = 4
    terms = {k: np.zeros(n, np.float32) for k in ENERGY_TERMS}
    terms["E_fc"][:] = [0.0, 0.1, 0.3, np.nan]
    cd, pen = np.zeros(n, np.float32), np.zeros(n, np.float32)
    assert filter_terms() == ("contact distance", "penetration", "E_fc", "E_spen", "E_joints", "closure")
    np.testing.assert_array_equal(passes_filter(terms, cd, pen), [True, True, False, False])
    strict = tuple(ForceClosure(filter_max=0.05) if t.name == "E_fc" else t for t in DEFAULT_TERMS)
    np.testing.assert_array_equal(passes_filter(terms, cd, pen, energy_terms=strict), [True, False, False, False])
    np.testing.assert_array_equal(filter_term_failures(terms, cd, pen, energy_terms=strict)["E_fc"],
                                  [False, True, True, True])
