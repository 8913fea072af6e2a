"""What the CLI says on runs that work: counts that agree between validate and eval, skipped grasps named with
their reason, warnings where nothing was done, a .npy round trip that keeps every field, one rule for output
folders, and a summary that accounts for the whole wall time."""

from __future__ import annotations

import re

import numpy as np
import pytest

from dgn_warp.cli import main


@pytest.fixture(scope="module")
def synthesized(tmp_path_factory):
    from dgn_warp.stages import read_grasp_stage

    path = tmp_path_factory.mktemp("messages") / "box.usda"
    assert main(["synth", "--object", "box", "--scale", "0.05", "--num", "2", "--steps", "100", "--out", str(path),
                 "--quiet"]) == 0
    stage = read_grasp_stage(str(path))
    return stage.grasps, stage.obj


def _write(path, grasps, obj):
    from dgn_warp.hands import load_hand
    from dgn_warp.stages import write_grasp_stage

    write_grasp_stage(str(path), grasps, hand=load_hand(grasps.hand), obj=obj)
    return path


def _buried(grasps):
    """A copy of ``grasps`` whose grasp 0 has its palm at the object centre: far deeper than 1 mm."""
    g = grasps.subset(np.arange(len(grasps)))
    g.root_position[0] = 0.0
    return g


def _table(text: str) -> dict[str, str]:
    return {m[0].strip(): m[1].strip() for m in re.findall(r"^  (\S.*?)  +(\S.*)$", text, flags=re.M)}


def test_validate_names_skipped_grasps_and_agrees_with_eval(synthesized, tmp_path, capfd):
    grasps, info = synthesized
    stage = _write(tmp_path / "mixed.usda", _buried(grasps), info)
    assert main(["validate", str(stage), "--all", "--quiet"]) == 0
    rows = _table(capfd.readouterr().out)
    assert rows["validated"] == ("1 of 2 simulated (every grasp); skipped 1 for penetration over 1 mm, counted as "
                                 "failures")
    # one simulated grasp: held (1 of 1, interval 21-100 %) or not (0 of 1, 0-79 %)
    assert rows["paper criterion"] in ("1 of 1 simulated, 100.0 % (95 % interval 21-100 %)",
                                       "0 of 1 simulated, 0.0 % (95 % interval 0-79 %)"), rows["paper criterion"]
    assert "per simulated grasp" in rows["time: validate"]
    assert main(["eval", str(stage), "--sheet", str(tmp_path / "s.png")]) == 0
    validated_row = next(ln for ln in capfd.readouterr().out.splitlines() if ln.startswith("validated"))
    assert validated_row.split()[1] == "1"  # eval's N of validated grasps: the same one grasp


def test_no_time_per_grasp_when_nothing_was_simulated(synthesized, tmp_path, capfd):
    grasps, info = synthesized
    g = _buried(grasps).subset([0])
    stage = _write(tmp_path / "buried.usda", g, info)
    assert main(["validate", str(stage), "--all", "--quiet"]) == 0
    rows = _table(capfd.readouterr().out)
    assert rows["validated"].startswith("0 of 1 simulated")
    assert "per" not in rows["time: validate"] and rows["paper criterion"] == "-"


def test_validate_with_no_passing_grasp_says_so_and_leaves_the_stage(synthesized, tmp_path, capfd):
    grasps, info = synthesized
    g = grasps.subset(np.arange(len(grasps)))
    g.passed_filter[:] = False
    stage = _write(tmp_path / "none_passed.usda", g, info)
    before = stage.read_bytes()
    assert main(["validate", str(stage), "--quiet"]) == 0
    out, err = capfd.readouterr()
    assert "none of the 2 grasps" in err and "--all" in err and len(err.strip().splitlines()) == 1
    assert stage.read_bytes() == before


def test_keep_passed_with_no_passing_grasp_warns(tmp_path, capfd):
    from dgn_warp.stages import read_grasp_stage

    out = tmp_path / "kept.usda"
    assert main(["synth", "--object", "box", "--num", "2", "--steps", "2", "--keep", "passed", "--out", str(out),
                 "--quiet"]) == 0
    err = capfd.readouterr().err
    assert "no grasp passed the filter" in err and "--keep all" in err
    assert len(read_grasp_stage(str(out)).grasps) == 0


def test_synth_summary_accounts_for_the_wall_time(tmp_path, capfd):
    out = tmp_path / "new" / "folders" / "g.usda"  # missing folders are created
    assert main(["synth", "--object", "box", "--num", "2", "--steps", "20", "--out", str(out), "--quiet"]) == 0
    rows = _table(capfd.readouterr().out)
    parts = [float(x) for k in ("time: load / compile / set-up / init", "time: optimize / evaluate / write")
             for x in re.findall(r"([\d.]+) s", rows[k])]
    total = float(rows["time: total"].split()[0])
    assert len(parts) == 7 and out.exists()
    assert abs(sum(parts) - total) <= 0.1 * total + 0.4, (parts, total)


def _fields(g):
    out = {"root_position": g.root_position, "joint_positions": g.joint_positions, "energy": g.energy,
           **{f"terms.{k}": v for k, v in g.terms.items()}}
    for name in ("passed_filter", "sim_success", "sim_success_strict", "object_displacement", "object_rotation",
                 "max_penetration", "q1", "contact_distance_max"):
        out[name] = getattr(g, name)
    return out


def test_convert_round_trip_keeps_every_field(synthesized, tmp_path, capfd):
    from dgn_warp.stages import read_grasp_stage

    grasps, info = synthesized
    g = grasps.subset(np.arange(len(grasps)))
    g.passed_filter[:] = [True, False]
    g.sim_success[:] = [True, False]
    g.object_displacement[:] = [0.001, np.nan]
    g.q1[:] = [0.05, np.nan]
    stage = _write(tmp_path / "a.usda", g, info)
    npy = tmp_path / "out" / "A.NPY"  # upper-case extensions are accepted; missing folders are created
    assert main(["convert", str(stage), str(npy)]) == 0
    assert "the object mesh is not stored" in capfd.readouterr().out
    back = tmp_path / "back.USDA"
    assert main(["convert", str(npy), str(back), "--object", "box"]) == 0
    assert "note:" not in capfd.readouterr().out  # nothing was lost
    back_stage = read_grasp_stage(str(back))
    h = back_stage.grasps
    a, b = _fields(g), _fields(h)
    for name in a:
        np.testing.assert_allclose(np.asarray(b[name], float), np.asarray(a[name], float), atol=1e-6,
                                   err_msg=name, equal_nan=True)
    dots = np.abs(np.sum(h.root_orientation * g.root_orientation, axis=1))
    np.testing.assert_allclose(dots, 1.0, atol=1e-5)
    assert back_stage.obj.scale == pytest.approx(info.scale)


def test_a_reference_npy_says_what_it_lacks_and_validate_takes_its_grasps(synthesized, tmp_path, capfd):
    grasps, info = synthesized
    from dgn_warp.reference_format import to_reference

    entries = [{"scale": e["scale"], "qpos": e["qpos"]} for e in to_reference(grasps, info.scale)]
    npy = tmp_path / "reference.npy"
    np.save(npy, np.array(entries, dtype=object), allow_pickle=True)
    stage = tmp_path / "imported.usda"
    assert main(["convert", str(npy), str(stage), "--object", "box"]) == 0
    note = capfd.readouterr().out.splitlines()[-1]
    assert note.startswith("note:") and "energy" in note and "passed_filter" in note and "validate" in note
    assert main(["validate", str(stage), "--quiet"]) == 0
    rows = _table(capfd.readouterr().out)
    assert rows["validated"].startswith("2 of 2") or "skipped" in rows["validated"]
    assert "2 never filtered" in rows["validated"]


def test_cold_compile_is_detected(tmp_path):
    import warp as wp

    from dgn_warp.warmup import compile_kernels, kernels_cached, packages_cached

    compile_kernels("cpu")
    assert kernels_cached("cpu")
    saved = wp.config.kernel_cache_dir
    try:
        wp.config.kernel_cache_dir = str(tmp_path)  # an empty cache: everything would compile
        assert not kernels_cached("cpu")
        assert not packages_cached(("newton",))
        (tmp_path / "wp_newton._src.sim.model_0123abc").mkdir()
        assert packages_cached(("newton",))
    finally:
        wp.config.kernel_cache_dir = saved


def test_the_warm_up_loads_every_kernel_module_of_synthesis():
    """compile_kernels covers every module of kernels/ but validation's, so a new kernel module cannot be missed
    (its compile would then come as an unannounced silence in the middle of a run)."""
    import pkgutil

    import dgn_warp.kernels
    from dgn_warp.warmup import _synthesis_modules

    every = {m.name for m in pkgutil.iter_modules(dgn_warp.kernels.__path__)}
    warmed = {m.__name__.rsplit(".", 1)[-1] for m in _synthesis_modules()}
    assert warmed == every - {"validation"}, every - {"validation"} - warmed
