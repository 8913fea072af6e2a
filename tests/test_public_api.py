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


def test_the_readme_python_example_runs_as_written(tmp_path, monkeypatch, capsys):
    """The README's "From Python" block, run as printed but for a smaller batch and fewer steps: the documented
    API is the real one."""
    import pathlib
    import re

    readme = (pathlib.Path(__file__).resolve().parents[1] / "README.md").read_text()
    block = re.search(r"### From Python\n\n```python\n(.*?)```", readme, re.S).group(1)
    small = block.replace("num_grasps=64", "num_grasps=3").replace("steps=2000", "steps=20")
    assert small != block, "the README example's batch size or step count changed: update this test"
    monkeypatch.chdir(tmp_path)
    scope: dict = {}
    exec(compile(small, "README.md", "exec"), scope)
    stage = scope["stage"]
    assert type(stage).__name__ == "GraspStage" and len(stage.grasps) == 3
    assert stage.obj.name == "mug" and stage.validation_protocol == scope["checked"].protocol.value
    assert (tmp_path / "grasps.usda").is_file()
