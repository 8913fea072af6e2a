"""Each hand's own object size (``HandModel.object_scale``, the spec's ``object_scale``): where it comes from, and
that ``dgn-warp synth``, ``dgn-warp dataset`` and ``benchmarks/hands.py`` default to it."""

import json
import os
import subprocess
import sys

import importlib.resources
import pytest

from dgn_warp.cli import main as cli_main
from dgn_warp.dataset.config import DEXGRASPNET_SCALES, scales_for_hand
from dgn_warp.hands import load_hand
from dgn_warp.hands.builtin import BUILTIN, SHORT_HAND_OBJECT_SCALE

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _shadow_spec_with(tmp_path, drop=(), **fields):
    """A copy of the ShadowHand's spec with ``fields`` changed and ``drop`` removed, reading its MJCF from the
    package it comes from."""
    spec = json.loads((importlib.resources.files("dgn_warp.hands") / "shadow" / "hand.json").read_text())
    spec["package"] = "gymnasium_robotics"
    spec.update(fields)
    for key in drop:
        spec.pop(key)
    path = tmp_path / "small_shadow.json"
    path.write_text(json.dumps(spec))
    return path


def test_builtin_hands_carry_their_object_scale():
    assert load_hand("shadow", visuals=False).object_scale == 0.1
    short = {"ability", "schunk_svh", "inspire", "inspire_left"}
    for name in BUILTIN:
        want = SHORT_HAND_OBJECT_SCALE if name in short else 0.1
        assert load_hand(name, visuals=False).object_scale == want, name


def test_a_spec_without_the_field_gets_dexgraspnets_middle_scale(tmp_path):
    path = _shadow_spec_with(tmp_path, drop=("object_scale",))
    assert "object_scale" not in json.loads(path.read_text())
    assert load_hand(str(path), visuals=False).object_scale == DEXGRASPNET_SCALES[2]


def test_dataset_scales_are_dexgraspnets_resized_to_the_hand():
    assert scales_for_hand(0.1) == DEXGRASPNET_SCALES
    assert scales_for_hand(0.07) == (0.042, 0.056, 0.07, 0.084, 0.105)


def test_synth_defaults_to_the_hands_object_scale(tmp_path):
    from dgn_warp.stages import read_grasp_stage

    spec = _shadow_spec_with(tmp_path, object_scale=0.05)
    out = tmp_path / "g.usda"
    assert cli_main(["synth", "--hand", str(spec), "--object", "box", "--num", "2", "--steps", "2",
                     "--out", str(out), "--quiet"]) == 0
    assert read_grasp_stage(str(out)).obj.scale == pytest.approx(0.05)
    out2 = tmp_path / "g2.usda"  # an explicit --scale wins
    assert cli_main(["synth", "--hand", str(spec), "--object", "box", "--num", "2", "--steps", "2", "--scale", "0.08",
                     "--out", str(out2), "--quiet"]) == 0
    assert read_grasp_stage(str(out2)).obj.scale == pytest.approx(0.08)


def test_dataset_defaults_to_the_hands_scales(tmp_path, monkeypatch):
    from dgn_warp.dataset.config import DatasetConfig

    spec = _shadow_spec_with(tmp_path, object_scale=0.07)
    assert DatasetConfig(hand=str(spec)).object_scales() == scales_for_hand(0.07)
    assert DatasetConfig(hand=str(spec), scales=(0.05, 0.09)).object_scales() == (0.05, 0.09)
    assert DatasetConfig().object_scales() == DEXGRASPNET_SCALES  # the ShadowHand: DexGraspNet's own

    import dgn_warp.dataset.build as build

    seen = {}

    class Planned(Exception):
        pass

    def planned(inputs, config, out, runner):  # stop before any compute: only the settings are under test
        seen["scales"] = config.object_scales()
        raise Planned

    monkeypatch.setattr(build, "build_dataset", planned)
    for args, want in (([], scales_for_hand(0.07)), (["--scales", "0.05,0.09"], (0.05, 0.09))):
        with pytest.raises(Planned):
            cli_main(["dataset", "box", "--out", str(tmp_path / "d"), "--hand", str(spec), *args])
        assert seen["scales"] == want


def test_a_dataset_at_the_hands_scales_plans_its_jobs_so(tmp_path):
    from dgn_warp.dataset.build import prepare
    from dgn_warp.dataset.config import DatasetConfig, RunnerConfig

    spec = _shadow_spec_with(tmp_path, object_scale=0.05)
    jobs, out, lock, records = prepare(["box"], DatasetConfig(hand=str(spec)), str(tmp_path / "d"), RunnerConfig())
    lock.close()
    assert sorted(j.scale for j in jobs) == list(scales_for_hand(0.05))


def test_dataset_with_a_bad_hand_and_no_scales_is_one_line(tmp_path, capsys):
    rc = cli_main(["dataset", "box", "--out", str(tmp_path / "d"), "--hand", "octopus"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "octopus" in err[0]
    assert not (tmp_path / "d").exists()


def test_hands_benchmark_runs_each_hand_at_its_own_scale(tmp_path):
    spec = _shadow_spec_with(tmp_path, object_scale=0.06)
    env = dict(os.environ, PYTHONPATH=ROOT)
    run = subprocess.run([sys.executable, os.path.join(ROOT, "benchmarks", "hands.py"), "--hands", str(spec),
                          "--objects", "box", "--num", "2", "--steps", "2"], capture_output=True, text=True, env=env,
                         timeout=600)
    assert run.returncode == 0, run.stderr
    rows = [line.split() for line in run.stdout.splitlines() if line.split()[:1] == [str(spec)]]
    assert len(rows) == 1 and rows[0][1] == "box" and float(rows[0][2]) == pytest.approx(0.06)
