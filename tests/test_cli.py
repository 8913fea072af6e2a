"""The command line as a user runs it: clean one-line errors with exit code 2 and no output file, and a tiny run."""

import os
import subprocess
import sys

import numpy as np
import pytest

from dgn_warp.cli import main as cli_main


def run_cli(*args, cwd=None):
    env = dict(os.environ)
    p = subprocess.run([sys.executable, "-m", "dgn_warp.cli", *args], capture_output=True, text=True, cwd=cwd,
                       env=env, timeout=600)
    return p.returncode, p.stdout, p.stderr


def assert_clean_error(rc, err, needle, out_path):
    assert rc == 2, err
    assert "Traceback" not in err
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert needle in lines[0], lines[0]
    assert not os.path.exists(out_path)
    assert not any(f.startswith(".tmp-") for f in os.listdir(os.path.dirname(out_path)))


def _bad_files(tmp_path):
    files = {}
    (tmp_path / "empty.obj").write_text("")
    files["empty"] = tmp_path / "empty.obj"
    (tmp_path / "garbage.stl").write_bytes(b"\x00\x01not a mesh at all" * 7)
    files["garbage"] = tmp_path / "garbage.stl"
    (tmp_path / "nan.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 nan 0\nv 0 0 1\nf 1 2 3\nf 1 3 4\nf 1 2 4\nf 2 3 4\n")
    files["nan"] = tmp_path / "nan.obj"
    (tmp_path / "flat.obj").write_text("v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n")
    files["degenerate"] = tmp_path / "flat.obj"
    files["missing"] = tmp_path / "does_not_exist.obj"
    return files


@pytest.mark.parametrize("case", ["empty", "garbage", "nan", "degenerate", "missing"])
def test_bad_object_gives_clean_error(tmp_path, case, capsys):
    path = _bad_files(tmp_path)[case]
    out = tmp_path / "out.usda"
    rc = cli_main(["synth", "--object", str(path), "--out", str(out), "--num", "2", "--steps", "2", "--quiet"])
    err = capsys.readouterr().err
    assert_clean_error(rc, err, os.path.basename(str(path)), str(out))


def test_unknown_hand(tmp_path, capsys):
    out = tmp_path / "out.usda"
    rc = cli_main(["synth", "--hand", "octopus", "--out", str(out), "--quiet"])
    assert_clean_error(rc, capsys.readouterr().err, "octopus", str(out))


def test_malformed_hand_spec_and_mjcf(tmp_path, capsys):
    out = tmp_path / "out.usda"
    spec = tmp_path / "bad.json"
    spec.write_text("{ not json")
    rc = cli_main(["synth", "--hand", str(spec), "--out", str(out), "--quiet"])
    assert_clean_error(rc, capsys.readouterr().err, "bad.json", str(out))
    mjcf = tmp_path / "broken.xml"
    mjcf.write_text("<mujoco><worldbody><body name='palm'>")
    spec2 = tmp_path / "hand.json"
    spec2.write_text('{"mjcf": {"file": "broken.xml", "root_body": "palm"}, "canonical_pose": {}, '
                     '"palm_normal": [0, -1, 0], "palm_center": [0, 0, 0], "generated": {"contact_links": [], '
                     '"contact_points": [], "contact_normals": [], "sphere_links": [], "sphere_centers": [], '
                     '"sphere_radii": [], "sphere_pairs": []}}')
    rc = cli_main(["synth", "--hand", str(spec2), "--out", str(out), "--quiet"])
    assert_clean_error(rc, capsys.readouterr().err, "broken.xml", str(out))


def test_bad_arguments(tmp_path, capsys):
    out = tmp_path / "out.usda"
    rc = cli_main(["synth", "--out", str(tmp_path / "grasps.txt"), "--quiet"])
    assert_clean_error(rc, capsys.readouterr().err, "grasps.txt", str(out))
    rc = cli_main(["synth", "--out", str(tmp_path / "a_dir"), "--quiet"])  # no extension: not a stage
    assert_clean_error(rc, capsys.readouterr().err, "a_dir", str(out))
    import warp as wp

    if not wp.is_cuda_available():
        rc = cli_main(["synth", "--device", "cuda", "--out", str(out), "--quiet"])
        assert_clean_error(rc, capsys.readouterr().err, "--device cuda", str(out))
    for bad in (["--scale", "-1"], ["--scale", "nan"], ["--num", "0"], ["--steps", "x"]):
        with pytest.raises(SystemExit) as e:
            cli_main(["synth", *bad, "--out", str(out)])
        assert e.value.code == 2
        assert not out.exists()


def test_tiny_synth_run_writes_a_valid_stage(tmp_path):
    from dgn_warp.stages import check_grasp_stage, read_grasp_stage

    out = tmp_path / "tiny.usda"
    rc, so, se = run_cli("synth", "--object", "box", "--num", "3", "--steps", "20", "--out", str(out), "--quiet")
    assert rc == 0, se
    assert "passed filter" in so and str(out) in so
    assert check_grasp_stage(str(out)) == []
    stage = read_grasp_stage(str(out))
    grasps = stage.grasps
    assert len(grasps) == 3 and stage.obj.source == "box" and stage.obj.name == "box"
    assert np.all(np.isfinite(grasps.root_position)) and np.all(np.isfinite(grasps.energy))
    assert "closure test" not in so  # off by default
    assert np.isnan(grasps.closure_q1).all()


def test_synth_fc_friction_is_the_gravity_form_of_e_fc(tmp_path):
    """--fc-friction MU runs SynthesisConfig.with_term("E_fc", friction=MU), the default's MU being 0.5 (the
    library's default): the stage's poses and E_fc equal the library's run with that config (a deterministic CPU
    run); --fc-friction off is the reference's E_fc (friction None), whose poses differ."""
    import dgn_warp as dgn
    from dgn_warp.stages import read_grasp_stage

    hand, obj = dgn.load_hand("shadow", visuals=False), dgn.load_object("box", scale=0.1)
    base = dgn.SynthesisConfig(num_grasps=4, seed=2, annealing=dgn.AnnealingConfig(steps=60))
    assert base.terms[0].friction == 0.5
    runs = {}
    for flag, mu in ((None, 0.5), ("0.7", 0.7), ("off", None)):
        out = tmp_path / f"fc_{flag}.usda"
        rc, so, se = run_cli("synth", "--object", "box", "--num", "4", "--seed", "2", "--steps", "60",
                             *(["--fc-friction", flag] if flag else []), "--out", str(out), "--quiet")
        assert rc == 0, se
        assert ("E_fc: the reference's" if mu is None else f"E_fc with gravity loads, friction {mu:g}") in so
        stored = read_grasp_stage(str(out)).grasps
        runs[mu] = dgn.synthesize(hand, obj, base.with_term("E_fc", friction=mu), device="cpu", progress=False).grasps
        np.testing.assert_allclose(stored.joint_positions, runs[mu].joint_positions, rtol=0, atol=1e-6)
        np.testing.assert_allclose(stored.terms["E_fc"], runs[mu].terms["E_fc"], rtol=1e-5, atol=1e-7)
    assert not np.allclose(runs[0.5].joint_positions, runs[None].joint_positions, atol=1e-4)


def test_synth_skips_the_gravity_loads_on_a_thin_object_and_says_so(tmp_path):
    """The built-in plate is 8 mm thick, under ForceClosure.min_thickness (3 cm): the default run's E_fc has no
    gravity part (its poses equal those of --fc-friction off), and the summary says why."""
    from dgn_warp.stages import read_grasp_stage

    poses, says = {}, {}
    for flag in ("default", "off"):
        out = tmp_path / f"plate_{flag}.usda"
        rc, so, se = run_cli("synth", "--object", "plate", "--num", "2", "--seed", "1", "--steps", "40",
                             *(["--fc-friction", flag] if flag == "off" else []), "--out", str(out), "--quiet")
        assert rc == 0, se
        poses[flag], says[flag] = read_grasp_stage(str(out)).grasps.joint_positions, so
    assert "E_fc without gravity loads: the object is 0.8 cm thick, under 3 cm" in says["default"]
    assert "E_fc: the reference's" in says["off"]
    np.testing.assert_array_equal(poses["default"], poses["off"])


def test_synth_closure_friction_reaches_the_filter(tmp_path):
    """--closure-friction MU is FilterConfig(closure_friction=MU): the summary reports the test and the stage
    records Q1 on exactly the grasps it tested (those passing the other tests)."""
    from dgn_warp.stages import read_grasp_stage

    out = tmp_path / "closure.usda"
    rc, so, se = run_cli("synth", "--object", "bottle", "--num", "48", "--seed", "5", "--steps", "1500",
                         "--closure-friction", "0.5", "--out", str(out), "--quiet")
    assert rc == 0, se
    g = read_grasp_stage(str(out)).grasps
    tested = np.isfinite(g.closure_q1)
    failed = int((tested & (g.closure_q1 <= 0)).sum())
    assert tested.sum() >= 3
    assert f"{failed} of {int(tested.sum())} grasps passing the other tests have Q1 = 0: not kept" in so
    np.testing.assert_array_equal(g.passed_filter, tested & (g.closure_q1 > 0))
