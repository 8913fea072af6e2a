"""Refactors keep results: a short fixed-seed CPU run is bit-identical to the stored golden arrays (tests/golden.py)."""

import numpy as np

from golden import PATH, golden_run


def test_short_cpu_run_is_bit_identical_to_the_golden_arrays():
    stored = np.load(PATH)
    now = golden_run()
    assert sorted(stored.files) == sorted(now), "the set of stored arrays changed"
    for name in stored.files:
        np.testing.assert_array_equal(now[name], stored[name], err_msg=name)
    assert np.isfinite(stored["energy"]).all() and stored["energy"].std() > 0  # a real run, not a constant
