"""ValidationConfig checks every numeric field against the range declared with it."""

import numpy as np
import pytest

from dgn_warp.validation import ValidationConfig


@pytest.mark.parametrize("name,bad,rule", [
    ("steps", 0, "a positive integer"), ("steps", 2.5, "a positive integer"), ("steps", True, "a positive integer"),
    ("settle_steps", -1, "a non-negative integer"), ("dt", 0.0, "positive"), ("kp", float("nan"), "positive"),
    ("friction", -0.1, "non-negative"), ("object_mass", 0.0, "positive or None"),
    ("worlds_per_batch", 0, "a positive integer or None"), ("squeeze_steps", 0, "a positive integer or None"),
])
def test_a_value_out_of_range_names_the_field(name, bad, rule):
    with pytest.raises(ValueError, match=rf"ValidationConfig\.{name} must be {rule}, got"):
        ValidationConfig(**{name: bad})


def test_numpy_numbers_and_none_are_accepted_where_allowed():
    c = ValidationConfig(steps=np.int64(50), dt=np.float32(0.01), object_mass=None, worlds_per_batch=None,
                         squeeze_steps=np.int64(3))
    assert c.steps == 50 and c.squeeze_steps == 3
