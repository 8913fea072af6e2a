"""Refactors keep results: a short fixed-seed CPU run is bit-identical to the stored golden arrays (tests/golden.py).

Under the toolchain that made the file (its package versions are stored in it) the comparison is bit for bit. Under
another one (CI's second run, at the dependency lower bounds) last bits differ and the chaotic annealer parts ways,
so there the test checks what still must hold: the run is deterministic and gives the same kind of result.
"""

import numpy as np

from golden import PATH, golden_run, toolchain


def test_short_cpu_run_is_bit_identical_to_the_golden_arrays():
    stored = np.load(PATH)
    now = golden_run()
    arrays = sorted(f for f in stored.files if f != "toolchain")
    assert arrays == sorted(now), "the set of stored arrays changed"
    assert np.isfinite(stored["energy"]).all() and stored["energy"].std() > 0  # a real run, not a constant
    if str(stored["toolchain"]) == toolchain():
        for name in arrays:
            np.testing.assert_array_equal(now[name], stored[name], err_msg=name)
    else:
        again = golden_run()
        for name in arrays:
            np.testing.assert_array_equal(again[name], now[name], err_msg=f"{name}: the run is not deterministic")
            assert now[name].shape == stored[name].shape and now[name].dtype == stored[name].dtype, name
