"""`dgn-warp validate` and `dgn-warp eval` as a user runs them, on a small synthesized stage."""

import os

import numpy as np
import pytest

from dgn_warp.cli import main


@pytest.fixture(scope="module")
def small_stage(tmp_path_factory):
    out = tmp_path_factory.mktemp("stage") / "box.usda"
    assert main(["synth", "--object", "box", "--scale", "0.05", "--num", "3", "--steps", "200", "--out", str(out),
                 "--quiet"]) == 0
    return out


def test_validate_writes_results_into_the_stage(small_stage, capsys):
    from dgn_warp.stages import check_grasp_stage, read_grasp_stage

    assert main(["validate", str(small_stage), "--all", "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "strict criterion" in text and "validated" in text
    g = read_grasp_stage(str(small_stage)).grasps
    assert check_grasp_stage(str(small_stage)) == []
    # every grasp was validated: penetration is measured for all, and the flags agree with the numbers
    assert np.all(np.isfinite(g.max_penetration))
    sim = np.isfinite(g.object_displacement)
    assert np.all(g.sim_success_strict[sim] == ((g.object_displacement[sim] < 0.02)
                                                & (g.object_rotation[sim] < 15.0)
                                                & (g.max_penetration[sim] <= 0.001)))
    assert not np.any(g.sim_success_strict[~sim])
    # the per-direction record agrees with the summary flags: strict holds exactly when every direction is steady
    from dgn_warp.grasps import DIRECTION_NOT_RUN, DIRECTION_STEADY

    assert np.all((g.direction_outcome[sim] != DIRECTION_NOT_RUN).all(1))
    assert np.all((g.direction_outcome[~sim] == DIRECTION_NOT_RUN).all(1))
    steady = ((g.direction_outcome & DIRECTION_STEADY) != 0).all(1)
    np.testing.assert_array_equal(g.sim_success_strict[sim], steady[sim] & (g.max_penetration[sim] <= 0.001))


def test_eval_prints_the_table_and_writes_a_sheet(small_stage, capsys, tmp_path):
    sheet = tmp_path / "sheet.png"
    assert main(["eval", str(small_stage), "--sheet", str(sheet)]) == 0
    text = capsys.readouterr().out
    assert "filter %" in text and "strict %" in text and "Q1" in text and "validated" in text
    from dgn_warp.metrics import failure_breakdown, format_breakdown
    from dgn_warp.stages import read_grasp_stage

    # the breakdown of why grasps fail, as the library computes it from the stage
    assert format_breakdown(failure_breakdown(read_grasp_stage(str(small_stage)).grasps)) in text
    assert "failed the filter:" in text
    from PIL import Image

    img = np.asarray(Image.open(sheet).convert("RGB")).astype(float)
    assert img.std() > 10, "the contact sheet is blank"


def test_validate_and_eval_bad_inputs(tmp_path, capsys):
    missing = tmp_path / "none.usda"
    for cmd in (["validate", str(missing)], ["eval", str(missing)]):
        assert main(cmd) == 2
        err = capsys.readouterr().err
        assert "none.usda" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    junk = tmp_path / "junk.usda"
    junk.write_text("this is not USD")
    assert main(["validate", str(junk)]) == 2
    assert "junk.usda" in capsys.readouterr().err
    assert not os.path.exists(missing)


def test_validate_protocols_are_stored_and_reported(small_stage, capsys, tmp_path):
    import shutil

    from dgn_warp.stages import check_grasp_stage, read_grasp_stage

    stage = tmp_path / "bench.usda"
    shutil.copy(small_stage, stage)
    assert main(["validate", str(stage), "--all", "--quiet", "--protocol", "dexgraspbench"]) == 0
    text = capsys.readouterr().out
    assert "dexgraspbench (success: < 5 cm and < 15 deg" in text
    back = read_grasp_stage(str(stage))
    g = back.grasps
    assert back.validation_protocol == "dexgraspbench" and check_grasp_stage(str(stage)) == []
    sim = np.isfinite(g.object_displacement)
    # the benchmark's criterion: 5 cm / 15 deg, penetration gate 1 cm
    assert np.all(g.sim_success_strict[sim] == ((g.object_displacement[sim] < 0.05) & (g.object_rotation[sim] < 15.0)
                                                & (g.max_penetration[sim] <= 0.01)))
    assert main(["eval", str(stage), "--sheet", str(tmp_path / "s.png")]) == 0
    assert "validation protocol: dexgraspbench: its success is the strict % column" in capsys.readouterr().out
    # strict: the same simulation as dexgraspnet, reported on the strict criterion
    assert main(["validate", str(stage), "--all", "--quiet", "--protocol", "strict"]) == 0
    rows = {ln.split("  ")[1].strip(): ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("  ")}
    assert "strict (success: < 2 cm and < 15 deg" in rows["protocol"]
    assert read_grasp_stage(str(stage)).validation_protocol == "strict"
