"""The field-declared ranges of the config dataclasses (dgn_warp.field_ranges), and the configs that use them."""

import math

import numpy as np
import pytest

from dgn_warp.annealing import AnnealingConfig
from dgn_warp.field_ranges import DECAY, FRACTION, POSITIVE_INT, Range, unchecked_numeric_fields
from dgn_warp.hands.onboard import OnboardConfig
from dgn_warp.initialization import InitConfig
from dgn_warp.validation import ValidationConfig


@pytest.mark.parametrize("cls", [AnnealingConfig, InitConfig, OnboardConfig, ValidationConfig])
def test_every_numeric_field_declares_its_range(cls):
    """A numeric field added without a range would take any value unchecked."""
    assert unchecked_numeric_fields(cls) == []


@pytest.mark.parametrize("allowed, good, bad", [
    (FRACTION, [0, 0.5, 1, np.float32(0.25)], [-1e-9, 1.0000001, math.nan, math.inf, True, "0.5", None]),
    (DECAY, [1e-9, 0.95, 1], [0, -0.5, 1.5]),
    (POSITIVE_INT, [1, 7, np.int64(3), 2.0], [0, -1, 2.5, False]),
    (Range(low=-1, high=1, high_open=True), [-1, 0.999], [1, -1.1]),
    (Range(high=0), [-5, 0], [1e-12]),
    (Range(low=0, optional=True), [None, 0, 3], [-1]),
])
def test_range_admits_exactly_its_interval(allowed, good, bad):
    assert all(allowed.allows(v) for v in good)
    assert not any(allowed.allows(v) for v in bad)


def test_range_describes_its_bounds_in_the_error():
    with pytest.raises(ValueError, match=r"^X\.y must be a number in \(0, 1\], got 1\.5$"):
        DECAY.check("X.y", 1.5)
    with pytest.raises(ValueError, match=r"must be an integer >= 2 or None, got 1$"):
        Range(low=2, integer=True, optional=True).check("X.y", 1)


@pytest.mark.parametrize("cls, field, value", [
    (AnnealingConfig, "steps", 0), (AnnealingConfig, "step_decay", 1.5), (AnnealingConfig, "temperature", -1.0),
    (AnnealingConfig, "resample_probability", 2.0), (AnnealingConfig, "resample_probability_end", -0.1),
    (AnnealingConfig, "n_contact", 2.5), (AnnealingConfig, "refine_distance_weight", 0.5),
    (InitConfig, "cone_half_angle", 4.0), (InitConfig, "hull_samples", 0), (InitConfig, "pinch_roll", 2.0),
    (InitConfig, "joint_jitter", -0.1), (OnboardConfig, "seed", -1), (OnboardConfig, "normal_probe", 0.0),
])
def test_a_config_refuses_a_value_outside_its_field_range(cls, field, value):
    with pytest.raises(ValueError, match=rf"^{cls.__name__}\.{field} must be .*, got "):
        cls(**{field: value})


@pytest.mark.parametrize("backoff", [(0.02, 0.01), (-0.01, 0.02), (0.01,), "far"])
def test_init_backoff_must_be_an_ordered_non_negative_pair(backoff):
    with pytest.raises(ValueError, match=r"^InitConfig\.backoff must be"):
        InitConfig(backoff=backoff)


def test_init_backoff_from_json_becomes_a_tuple():
    assert InitConfig(backoff=[0.01, 0.02]).backoff == (0.01, 0.02)


def test_the_defaults_pass_their_own_checks():
    for cls in (AnnealingConfig, InitConfig, OnboardConfig, ValidationConfig):
        cls()
