"""The public API: every exported name resolves to the object of its one home module, and cached hands are
immutable."""

import importlib

import pytest

import dgn_warp


@pytest.mark.parametrize("name", dgn_warp.__all__)
def test_every_export_is_its_home_modules_object(name):
    home = importlib.import_module(dgn_warp._EXPORTS[name])
    assert getattr(dgn_warp, name) is getattr(home, name)


def test_a_cached_hands_arrays_are_read_only():
    # (not the session's `shadow` fixture: earlier tests load more hands than the cache holds, evicting it)
    shadow = dgn_warp.load_hand("shadow")
    again = dgn_warp.load_hand("shadow")
    assert again is shadow  # the cache hands every caller the same model ...
    with pytest.raises(ValueError, match="read-only"):
        again.joint_lower[0] = 0.0  # ... so no caller can change it under the others
    for field in ("link_offset_pos", "geom_size", "contact_point", "sphere_radius", "canonical_joints", "palm_normal"):
        assert not getattr(shadow, field).flags.writeable, field
    assert all(not v.vertices.flags.writeable and not v.faces.flags.writeable for v in shadow.visuals)
