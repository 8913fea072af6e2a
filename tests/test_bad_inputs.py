"""The bad-input corpus: every user mistake, for every command, gets exit code 2, one stderr line naming the thing at
fault, no traceback, no output file and no change to any input.

Each case is (command line, the text the error line must contain, the input files that must stay as they were, the
output paths that must not appear). The command runs in this process with file-descriptor capture, so output that
Warp or Newton write from C is seen too; an exception other than the CLI's handled InputError fails the case.
"""

from __future__ import annotations

import importlib.resources
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dgn_warp.cli import main


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    """Files for the corpus: one good stage, one good .npy, and broken meshes, hand specs, stages and .npy files."""
    d = tmp_path_factory.mktemp("corpus")
    stage = d / "good.usda"
    assert main(["synth", "--object", "box", "--num", "3", "--steps", "10", "--out", str(stage), "--quiet"]) == 0
    assert main(["convert", str(stage), str(d / "good.npy")]) == 0
    f = {"stage": stage, "npy": d / "good.npy", "dir": d}

    (d / "empty.obj").write_text("")
    (d / "garbage.stl").write_bytes(b"\x00\x01not a mesh at all" * 7)
    (d / "nan.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 nan 0\nv 0 0 1\nf 1 2 3\nf 1 3 4\nf 1 2 4\nf 2 3 4\n")
    (d / "flat.obj").write_text("v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n")
    (d / "mesh.xyz").write_text("0 0 0\n")
    (d / "folder.obj").mkdir()
    import trimesh

    trimesh.creation.box().export(d / "box.stl")
    binary = (d / "box.stl").read_bytes()
    (d / "truncated.stl").write_bytes(binary[: len(binary) // 2])
    (d / "noend.stl").write_text("solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\n")

    shadow = json.loads((importlib.resources.files("dgn_warp.hands") / "shadow" / "hand.json").read_text())
    shadow["package"] = "gymnasium_robotics"

    def spec(name, change):
        s = json.loads(json.dumps(shadow))
        change(s)
        (d / name).write_text(json.dumps(s))

    (d / "list.json").write_text("[1, 2, 3]")
    (d / "broken.json").write_text("{ not json")
    spec("no_palm_normal.json", lambda s: s.pop("palm_normal"))
    spec("no_palm_center.json", lambda s: s.pop("palm_center"))
    spec("no_canonical.json", lambda s: s.pop("canonical_pose"))
    spec("no_generated.json", lambda s: s.pop("generated"))
    spec("no_kinematics.json", lambda s: s.pop("mjcf"))
    spec("no_root_body.json", lambda s: s["mjcf"].pop("root_body"))
    spec("short_normal.json", lambda s: s.update(palm_normal=[0, 1]))
    spec("zero_normal.json", lambda s: s.update(palm_normal=[0, 0, 0]))
    spec("string_angle.json", lambda s: s["canonical_pose"].update({"robot0:FFJ3": "wide"}))
    spec("few_points.json", lambda s: s["generated"].update(contact_points=s["generated"]["contact_points"][:-1]))
    spec("bad_radius.json", lambda s: s["generated"]["sphere_radii"].__setitem__(0, -1.0))
    spec("bad_pair.json", lambda s: s["generated"]["sphere_pairs"].__setitem__(0, [0, 10**6]))
    spec("bad_angle_unit.json", lambda s: s["mjcf"].update(angle="gradian"))
    spec("zero_object_scale.json", lambda s: s.update(object_scale=0))
    spec("text_object_scale.json", lambda s: s.update(object_scale="large"))

    (d / "junk.usda").write_text("this is not USD")
    (d / "bare.usda").write_text("#usda 1.0\n")
    (d / "stage_folder.usda").mkdir()
    (d / "notes.txt").write_text("hello")
    (d / "zero.npy").write_bytes(b"")
    np.save(d / "empty.npy", np.array([]))
    (d / "garbage.npy").write_bytes(b"\x93NUMPY garbage")
    np.save(d / "wrong.npy", np.array([{"scale": 0.1, "qpos": {"WRJTx": 0.0}}], dtype=object), allow_pickle=True)
    entries = np.load(d / "good.npy", allow_pickle=True).tolist()
    for e in entries:
        e.pop("scale")
    np.save(d / "noscale.npy", np.array(entries, dtype=object), allow_pickle=True)
    (d / "out_is_dir.npy").mkdir()
    (d / "out_is_dir.usda").mkdir()
    (d / "out_is_dir.png").mkdir()
    (d / "a_file").write_text("not a folder")
    return f


@pytest.fixture(scope="module")
def read_only_dir(corpus):
    """A folder no new file can be created in, even by root: mode 0555, and immutable where chattr works (root
    ignores mode bits); /proc where neither holds (no new files can be made there)."""
    d = corpus["dir"] / "read_only"
    d.mkdir()
    shutil.copy(corpus["stage"], d / "stage.usda")  # validate writes into its stage, eval beside it
    d.chmod(0o555)
    immutable = os.geteuid() == 0 and shutil.which("chattr") and subprocess.run(
        ["chattr", "+i", str(d)], capture_output=True).returncode == 0
    try:
        (d / "probe").write_text("")
        (d / "probe").unlink()
        folder = "/proc"
    except OSError:
        folder = str(d)
    yield folder
    if immutable:
        subprocess.run(["chattr", "-i", str(d)], check=True)
    d.chmod(0o755)


def _snapshot(paths):
    out = {}
    for p in paths:
        p = str(p)
        out[p] = (open(p, "rb").read(), os.stat(p).st_mtime_ns) if os.path.isfile(p) else os.path.exists(p)
    return out


def _listing(folders):
    return {f: sorted(os.listdir(f)) for f in folders if os.path.isdir(f)}


def check_bad_input(capfd, argv, needle, inputs=(), outputs=()):
    """Run the CLI on ``argv``; assert the corpus contract (see the module docstring)."""
    before = _snapshot(inputs)
    folders = {os.path.dirname(os.path.abspath(str(o))) for o in outputs}
    listed = _listing(folders)
    existed = {str(o): os.path.exists(str(o)) for o in outputs}
    capfd.readouterr()
    try:
        rc = main([str(a) for a in argv])
    except SystemExit as e:  # argparse
        rc = e.code
    out, err = capfd.readouterr()
    assert rc == 2, f"exit code {rc}; stderr: {err!r}"
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, f"expected one stderr line, got {lines!r}"
    assert needle.lower() in lines[0].lower(), f"{needle!r} not in {lines[0]!r}"
    assert _snapshot(inputs) == before, "an input file was modified"
    for o in outputs:
        if not existed[str(o)]:
            assert not os.path.exists(str(o)), f"{o} was created"
    assert _listing(folders) == listed, "files appeared or vanished beside the outputs"
    return lines[0]


def _cases(f, ro):
    d = f["dir"]
    stage, npy = f["stage"], f["npy"]
    out = d / "out.usda"
    synth = ["synth", "--num", "2", "--steps", "2", "--quiet"]

    def s(*args, needle, outs=(out,)):
        return ([*synth, *args, *(["--out", out] if "--out" not in args else [])], needle, (), outs)

    c = {
        # synth: objects
        "synth-missing-mesh": s("--object", d / "nope.obj", needle="nope.obj: no such file"),
        "synth-empty-mesh": s("--object", d / "empty.obj", needle="empty.obj: empty mesh"),
        "synth-garbage-stl": s("--object", d / "garbage.stl", needle="garbage.stl"),
        "synth-truncated-stl": s("--object", d / "truncated.stl", needle="truncated or corrupt binary STL"),
        "synth-ascii-stl-without-end": s("--object", d / "noend.stl", needle="truncated or corrupt ASCII STL"),
        "synth-nan-vertices": s("--object", d / "nan.obj", needle="NaN"),
        "synth-degenerate-mesh": s("--object", d / "flat.obj", needle="degenerate"),
        "synth-unknown-format": s("--object", d / "mesh.xyz", needle="unknown mesh format"),
        "synth-mesh-is-a-folder": s("--object", d / "folder.obj", needle="is a directory"),
        "synth-unknown-object-name": s("--object", "teapot", needle="not a built-in object"),
        # synth: hands
        "synth-unknown-hand": s("--hand", "octopus", needle="octopus"),
        "synth-spec-missing": s("--hand", d / "nope.json", needle="nope.json: hand spec file not found"),
        "synth-spec-broken-json": s("--hand", d / "broken.json", needle="malformed hand spec JSON"),
        "synth-spec-is-a-list": s("--hand", d / "list.json", needle="must be a JSON object"),
        "synth-spec-no-palm-normal": s("--hand", d / "no_palm_normal.json", needle="'palm_normal' is missing"),
        "synth-spec-no-palm-center": s("--hand", d / "no_palm_center.json", needle="'palm_center' is missing"),
        "synth-spec-no-canonical-pose": s("--hand", d / "no_canonical.json", needle="'canonical_pose' is missing"),
        "synth-spec-no-generated": s("--hand", d / "no_generated.json",
                                     needle="no 'generated' block; run python -m dgn_warp.hands.generate"),
        "synth-spec-no-kinematics": s("--hand", d / "no_kinematics.json", needle="'mjcf' is missing"),
        "synth-spec-no-root-body": s("--hand", d / "no_root_body.json", needle="'mjcf.root_body' is missing"),
        "synth-spec-short-normal": s("--hand", d / "short_normal.json", needle="'palm_normal' must be a list of 3"),
        "synth-spec-zero-normal": s("--hand", d / "zero_normal.json", needle="'palm_normal' must not be the zero"),
        "synth-spec-string-angle": s("--hand", d / "string_angle.json", needle="canonical_pose.robot0:FFJ3"),
        "synth-spec-points-count": s("--hand", d / "few_points.json", needle="generated.contact_points"),
        "synth-spec-negative-radius": s("--hand", d / "bad_radius.json", needle="generated.sphere_radii"),
        "synth-spec-pair-out-of-range": s("--hand", d / "bad_pair.json", needle="generated.sphere_pairs[0]"),
        "synth-spec-angle-unit": s("--hand", d / "bad_angle_unit.json", needle="mjcf.angle"),
        "synth-spec-zero-object-scale": s("--hand", d / "zero_object_scale.json", needle="'object_scale' must be"),
        "synth-spec-text-object-scale": s("--hand", d / "text_object_scale.json", needle="'object_scale' must be"),
        # synth: numbers (refused by the argument parser, before anything is loaded: the object does not exist)
        "synth-negative-seed": s("--seed", "-1", "--object", d / "nope.obj", needle="--seed"),
        "synth-text-seed": s("--seed", "abc", needle="--seed"),
        "synth-zero-num": s("--num", "0", needle="--num"),
        "synth-negative-scale": s("--scale", "-1", needle="--scale"),
        "synth-nan-scale": s("--scale", "nan", needle="--scale"),
        "synth-text-steps": s("--steps", "x", needle="--steps"),
        "synth-zero-batch": s("--batch-size", "0", needle="--batch-size"),
        "synth-zero-closure-friction": s("--closure-friction", "0", needle="--closure-friction"),
        "synth-negative-fc-friction": s("--fc-friction", "-0.5", needle="--fc-friction"),
        "synth-bad-keep": s("--keep", "some", needle="--keep"),
        "synth-unknown-protocol": s("--validate", "--protocol", "bodex", needle="--protocol"),
        "synth-protocol-without-validate": s("--protocol", "strict", needle="--protocol"),
        "synth-unknown-device": s("--device", "tpu", needle="--device tpu"),
        "synth-missing-cuda-ordinal": s("--device", "cuda:99", needle="--device cuda:99"),
        # synth: outputs, all refused before loading or compiling anything
        "synth-out-extension": s("--out", d / "grasps.txt", needle="grasps.txt", outs=(d / "grasps.txt",)),
        "synth-out-is-a-directory": s("--out", d / "out_is_dir.usda", needle="is a directory", outs=()),
        "synth-out-read-only-folder": s("--out", f"{ro}/g.usda", needle="cannot write into folder",
                                        outs=(f"{ro}/g.usda",)),
        "synth-out-under-a-file": s("--out", d / "a_file" / "g.usda", needle="is a file", outs=()),
        # validate
        "validate-missing-stage": (["validate", d / "nope.usda"], "nope.usda: no such file", (), ()),
        "validate-junk-stage": (["validate", d / "junk.usda"], "junk.usda", [d / "junk.usda"], ()),
        "validate-empty-usd": (["validate", d / "bare.usda"], "no /World/Grasps", [d / "bare.usda"], ()),
        "validate-stage-extension": (["validate", d / "notes.txt"], "must end in .usda", [d / "notes.txt"], ()),
        "validate-stage-is-a-folder": (["validate", d / "stage_folder.usda"], "is a directory", (), ()),
        "validate-bad-device": (["validate", stage, "--device", "tpu"], "--device tpu", [stage], ()),
        "validate-bad-mu": (["validate", stage, "--mu", "-1"], "--mu", [stage], ()),
        "validate-unknown-protocol": (["validate", stage, "--protocol", "DexGraspBench2"], "--protocol", [stage], ()),
        "validate-unknown-hand": (["validate", stage, "--hand", "octopus"], "octopus", [stage], ()),
        "validate-stage-in-read-only-folder": (["validate", f"{ro}/stage.usda", "--all"], "cannot write into folder",
                                               [f"{ro}/stage.usda"], ()),
        # eval
        "eval-missing-stage": (["eval", d / "nope.usda"], "nope.usda: no such file", (), ()),
        "eval-junk-stage": (["eval", d / "junk.usda", "--sheet", d / "s.png"], "junk.usda", [d / "junk.usda"],
                            [d / "s.png"]),
        "eval-sheet-not-png": (["eval", stage, "--sheet", d / "sheet.jpg"], "must be a .png", [stage],
                               [d / "sheet.jpg"]),
        "eval-sheet-is-a-directory": (["eval", stage, "--sheet", d / "out_is_dir.png"], "is a directory", [stage],
                                      ()),
        "eval-sheet-read-only-folder": (["eval", stage, "--sheet", f"{ro}/s.png"], "cannot write into folder",
                                        [stage], [f"{ro}/s.png"]),
        "eval-default-sheet-read-only-folder": (["eval", f"{ro}/stage.usda"], "cannot write into folder",
                                                [f"{ro}/stage.usda"], [f"{ro}/stage_sheet.png"]),
        "eval-zero-count": (["eval", stage, "--count", "0"], "--count", [stage], ()),
        # convert
        "convert-npy-needs-object": (["convert", npy, d / "back.usda"], "--object", [npy], [d / "back.usda"]),
        "convert-zero-byte-npy": (["convert", d / "zero.npy", d / "back.usda", "--object", "box"], "empty file",
                                  [d / "zero.npy"], [d / "back.usda"]),
        "convert-empty-npy": (["convert", d / "empty.npy", d / "back.usda", "--object", "box"], "holds no grasps",
                              [d / "empty.npy"], [d / "back.usda"]),
        "convert-garbage-npy": (["convert", d / "garbage.npy", d / "back.usda", "--object", "box"],
                                "not a .npy file", [d / "garbage.npy"], [d / "back.usda"]),
        "convert-npy-wrong-entries": (["convert", d / "wrong.npy", d / "back.usda", "--object", "box"], "entry 0",
                                      [d / "wrong.npy"], [d / "back.usda"]),
        "convert-npy-without-scale": (["convert", d / "noscale.npy", d / "back.usda", "--object", "box"],
                                      "no valid scale", [d / "noscale.npy"], [d / "back.usda"]),
        "convert-npy-missing-mesh": (["convert", npy, d / "back.usda", "--object", d / "nope.obj"], "nope.obj",
                                     [npy], [d / "back.usda"]),
        "convert-missing-npy": (["convert", d / "nope.npy", d / "back.usda", "--object", "box"], "nope.npy",
                                (), [d / "back.usda"]),
        "convert-two-stages": (["convert", stage, d / "copy.usda"], "one stage", [stage], [d / "copy.usda"]),
        "convert-npy-onto-a-directory": (["convert", stage, d / "out_is_dir.npy"], "is a directory", [stage], ()),
        "convert-stage-onto-a-directory": (["convert", npy, d / "out_is_dir.usda", "--object", "box"],
                                           "is a directory", [npy], ()),
        "convert-npy-read-only-folder": (["convert", stage, f"{ro}/g.npy"], "cannot write into folder", [stage],
                                         [f"{ro}/g.npy"]),
        "convert-missing-stage": (["convert", d / "nope.usda", d / "g2.npy"], "nope.usda", (), [d / "g2.npy"]),
        "convert-bad-scale": (["convert", npy, d / "back.usda", "--object", "box", "--scale", "0"], "--scale",
                              [npy], [d / "back.usda"]),
        # hand check and hand show
        "hand-check-unknown-hand": (["hand", "check", "octopus"], "octopus", (), ()),
        "hand-check-spec-is-a-list": (["hand", "check", d / "list.json"], "must be a JSON object", (), ()),
        "hand-check-zero-poses": (["hand", "check", "shadow", "--poses", "0"], "--poses", (), ()),
        "hand-show-not-png": (["hand", "show", "shadow", "--out", d / "hand.jpg"], "hand.jpg", (), [d / "hand.jpg"]),
        "hand-show-onto-a-directory": (["hand", "show", "shadow", "--out", d / "out_is_dir.png"], "is a directory",
                                       (), ()),
        "hand-show-read-only-folder": (["hand", "show", "shadow", "--out", f"{ro}/h.png"], "cannot write into folder",
                                       (), [f"{ro}/h.png"]),
        "hand-show-unknown-hand": (["hand", "show", "octopus", "--out", d / "h.png"], "octopus", (), [d / "h.png"]),
        # info and the command itself
        "info-unknown-option": (["info", "--verbose"], "--verbose", (), ()),
        "info-extra-argument": (["info", "hands"], "hands", (), ()),
        "no-command": ([], "command", (), ()),
        "unknown-command": (["frobnicate"], "frobnicate", (), ()),
    }
    return c


CASE_NAMES = sorted(_cases({"dir": Path("/corpus"), "stage": Path("/corpus/s.usda"), "npy": Path("/corpus/n.npy")},
                           "/read-only"))


def test_the_corpus_is_big_enough():
    commands = {name.split("-")[0] for name in CASE_NAMES}
    assert len(CASE_NAMES) >= 40
    assert {"synth", "validate", "eval", "convert", "info"} <= commands


@pytest.mark.parametrize("name", CASE_NAMES)
def test_bad_input(name, corpus, read_only_dir, capfd):
    argv, needle, inputs, outputs = _cases(corpus, read_only_dir)[name]
    check_bad_input(capfd, argv, needle, inputs=[corpus["stage"], corpus["npy"], *inputs], outputs=outputs)


def test_help_texts_state_each_default_once(capsys):
    for command in ("synth", "validate", "eval", "convert", "info"):
        with pytest.raises(SystemExit):
            main([command, "--help"])
        text = " ".join(capsys.readouterr().out.split())
        assert "(default: None)" not in text
        for chunk in text.split("--")[1:]:
            assert chunk.count("(default:") <= 1, chunk


def _run(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "dgn_warp.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, env=dict(os.environ))


def test_a_negative_seed_fails_at_once_in_a_fresh_process(tmp_path):
    """As a user sees it: one line, before the hand, the object or any kernel is loaded."""
    import time

    t = time.perf_counter()
    p = _run("synth", "--seed", "-1", "--out", tmp_path / "g.usda")
    assert p.returncode == 2
    assert p.stderr.strip().splitlines() == [
        "dgn-warp synth: error: argument --seed: '-1' must be a non-negative integer (see dgn-warp synth --help)"]
    assert time.perf_counter() - t < 60 and not (tmp_path / "g.usda").exists()


def test_cpu_runs_do_not_show_warps_missing_driver_warning():
    p = _run("info")
    assert p.returncode == 0, p.stderr
    assert "Warp CUDA warning" not in p.stderr and "Warp CUDA warning" not in p.stdout
    assert "devices: cpu" in p.stdout
