"""`dgn-warp dataset`: bit-identical results however the work is split, killed and resumed; bad input refused early.

Everything here is kept tiny (two small meshes and a broken one, two scales, 3 grasps x 8 steps per job) so the
file runs in about a minute on two cores.
"""

import json
import os
import queue
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from dgn_warp.dataset import build, export, workers
from dgn_warp.dataset import config as dataset_config
from dgn_warp.dataset import inputs as dataset_inputs
from dgn_warp.dataset import records as dataset_records
from dgn_warp.cli import main as cli_main
from dgn_warp.errors import InputError

SCALES = (0.06, 0.1)
SETTINGS = dict(scales=SCALES, grasps=3, steps=8, seed=2)
CLI_SETTINGS = ["--scales", "0.06,0.1", "--grasps", "3", "--steps", "8", "--seed", "2", "--quiet"]
# per-record fields that describe the run (when, where, how long), not the result
RUN_FIELDS = {"device", "worker", "seconds", "synth_seconds", "validate_seconds", "finished"}


@pytest.fixture(scope="module")
def meshes(tmp_path_factory):
    import trimesh

    folder = tmp_path_factory.mktemp("meshes")
    trimesh.creation.box(extents=(1.0, 0.6, 0.4)).export(folder / "brick.obj")
    trimesh.creation.icosphere(subdivisions=1).export(folder / "ball.stl")
    (folder / "broken.obj").write_text("v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n")  # collinear: rejected on load
    (folder / "notes.md").write_text("not a mesh: ignored when the folder is scanned")
    return folder


@pytest.fixture(scope="module")
def reference(meshes, tmp_path_factory):
    """The straight run: one worker, every job's grasps in one batch, inputs in folder order."""
    out = tmp_path_factory.mktemp("reference")
    run = build.build_dataset([str(meshes)], dataset_config.DatasetConfig(**SETTINGS), str(out),
                           dataset_config.RunnerConfig(workers=1, progress=False))
    return run


def files_of(out) -> dict[str, bytes]:
    """Every stage and dataset.usda, by path relative to ``out``."""
    found = {}
    for root, _, names in os.walk(out):
        for name in names:
            rel = os.path.relpath(os.path.join(root, name), out)
            if rel.endswith(".usda") and not name.startswith(".tmp-"):
                with open(os.path.join(root, name), "rb") as f:
                    found[rel] = f.read()
    return found


def result_fields(records: dict) -> dict:
    return {k: {f: v for f, v in r.items() if f not in RUN_FIELDS} for k, r in records.items()}


def assert_same_dataset(out, reference):
    mine, theirs = files_of(out), files_of(reference.out)
    assert sorted(mine) == sorted(theirs)
    for rel in theirs:
        assert mine[rel] == theirs[rel], f"{rel} differs"
    assert result_fields(dataset_records.read_records(str(out))) == result_fields(reference.records)


def test_reference_run_records_every_job_and_the_broken_mesh(reference, meshes):
    recs = reference.records
    assert sorted(recs) == sorted(f"{o}_scale{s:g}" for o in ("ball", "brick", "broken") for s in SCALES)
    for s in SCALES:
        bad = recs[f"broken_scale{s:g}"]
        assert bad["status"] == "failed" and "broken.obj" in bad["reason"] and "\n" not in bad["reason"]
        for o in ("ball", "brick"):
            r = recs[f"{o}_scale{s:g}"]
            assert r["status"] == "done" and r["grasps"] == 3 and r["settings"]["steps"] == 8
            assert r["settings"]["dgn_warp_version"]
    with open(os.path.join(reference.out, "index.json")) as f:
        index = json.load(f)
    assert index["totals"] == {"jobs": 6, "done": 4, "failed": 2, "error": 0, "grasps": 12,
                               "kept": sum(r["kept"] for r in recs.values() if r["status"] == "done"),
                               "validated_strict": 0, "validated_paper": 0}
    assert index["settings"] == recs["ball_scale0.06"]["settings"]
    table = build.summary_table(reference)
    assert "broken_scale0.06: failed" in table and "total" in table


def test_dataset_stage_composes_every_job_and_matches_direct_synthesis(reference, shadow):
    from pxr import Usd

    from dgn_warp.annealing import AnnealingConfig
    from dgn_warp.config import SynthesisConfig
    from dgn_warp.objects import load_object
    from dgn_warp.stages import read_grasp_stage
    from dgn_warp.pipeline.synthesizer import synthesize

    stage = Usd.Stage.Open(os.path.join(reference.out, "dataset.usda"))
    jobs = [p for p in stage.Traverse() if p.HasAuthoredPayloads()]
    assert sorted(str(p.GetPath()) for p in jobs) == sorted(
        f"/Dataset/{o}/scale_{s:g}".replace(".", "_") for o in ("ball", "brick") for s in SCALES)
    grasps = stage.GetPrimAtPath("/Dataset/ball/scale_0_06/Grasps")
    assert len(grasps.GetAttribute("dgn:rootPosition").Get()) == 3
    # a job's stage holds exactly what the API gives for the same (seed, object, scale)
    stored_stage = read_grasp_stage(os.path.join(reference.out, reference.records["ball_scale0.06"]["stage"]))
    stored = stored_stage.grasps
    obj = load_object(stored_stage.obj.source, scale=0.06)
    np.testing.assert_allclose(stored_stage.obj.vertices, obj.vertices, atol=1e-7)  # float32 on disk
    direct = synthesize(shadow, obj, SynthesisConfig(num_grasps=3, seed=2, annealing=AnnealingConfig(steps=8)),
                        device="cpu", progress=False).grasps
    np.testing.assert_array_equal(stored.joint_positions, direct.joint_positions)
    np.testing.assert_array_equal(stored.energy, direct.energy)


def test_dexgraspnet_layout_and_dataset_evaluation(reference, shadow, tmp_path):
    from dgn_warp.reference_format import load_reference
    from dgn_warp.stages import read_grasp_stage

    paths = export.export_dexgraspnet(reference.out, str(tmp_path / "dexgraspnet"), which=export.GraspSelection.ALL)
    assert sorted(os.path.basename(p) for p in paths) == ["ball.npy", "brick.npy"]
    back, scales = load_reference(str(tmp_path / "dexgraspnet" / "ball.npy"), shadow)
    np.testing.assert_allclose(scales, [0.06] * 3 + [0.1] * 3)
    stored = read_grasp_stage(os.path.join(reference.out, reference.records["ball_scale0.1"]["stage"])).grasps
    np.testing.assert_allclose(back.joint_positions[3:], stored.joint_positions, atol=1e-6)
    rows, sheets = export.evaluate_dataset(reference.out, sheet_count=2)
    assert [label for label, _ in rows] == ["ball", "brick", "total"]
    assert [row["n"] for _, row in rows] == [6.0, 6.0, 12.0]
    assert sorted(os.path.basename(p) for p in sheets) == ["ball.png", "brick.png"]
    assert all(os.path.getsize(p) > 0 for p in sheets)


def test_two_workers_small_batches_and_another_job_order_give_the_same_bits(reference, meshes, tmp_path):
    inputs = [str(meshes / "broken.obj"), str(meshes / "brick.obj"), str(meshes / "ball.stl")]  # reversed
    run = build.build_dataset(inputs, dataset_config.DatasetConfig(**SETTINGS, batch_size=2), str(tmp_path),
                           dataset_config.RunnerConfig(workers=2, progress=False))
    assert len(run.ran) == 6
    assert_same_dataset(tmp_path, reference)


def _finished_files(out):
    """(inode, mtime) of every record whose job is finished: a resumed run must leave these untouched."""
    return {k: (os.stat(p).st_ino, os.stat(p).st_mtime_ns)
            for k, p in ((k, os.path.join(out, "jobs", f"{k}.json")) for k in dataset_records.read_records(str(out)))}


def _assert_nothing_partial(out, reference):
    """After a kill: every record is whole and names a whole stage; every stage file in place is finished."""
    ref = files_of(reference.out)
    for rel, data in files_of(out).items():
        if rel != "dataset.usda":
            assert data == ref[rel], f"{rel} is in place but not the finished stage"
    jobs = os.path.join(out, "jobs")
    for name in os.listdir(jobs) if os.path.isdir(jobs) else []:
        if not name.startswith("."):
            with open(os.path.join(out, "jobs", name)) as f:
                rec = json.load(f)
            if rec["status"] == "done":
                assert os.path.isfile(os.path.join(out, rec["stage"]))


def _records_written(out) -> int:
    jobs = os.path.join(out, "jobs")
    return len([n for n in os.listdir(jobs) if not n.startswith(".")]) if os.path.isdir(jobs) else 0


def test_kill_9_at_random_moments_then_resume_is_bit_identical_and_redoes_nothing(reference, meshes, tmp_path):
    rng = np.random.default_rng(20261216)
    cmd = [sys.executable, "-m", "dgn_warp.cli", "dataset", str(meshes), "--out", str(tmp_path), "--workers", "2",
           *CLI_SETTINGS]
    kills, seen = 0, {}
    for attempt in range(10):
        before = _records_written(tmp_path)
        # a new session, so that the kill takes the driver and its workers at once, as a crash would
        p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        if attempt < 2 or before == len(reference.records):  # in start-up, the first jobs, or the final writes
            time.sleep(float(rng.uniform(0.3, 4.0)))
        else:  # somewhere after this run finished a job: amid other jobs, their writes, or the index
            deadline = time.monotonic() + 300
            while p.poll() is None and _records_written(tmp_path) == before and time.monotonic() < deadline:
                time.sleep(0.02)
            time.sleep(float(rng.uniform(0.0, 0.8)))
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            kills += 1
        p.wait()
        _assert_nothing_partial(tmp_path, reference)
        now = _finished_files(tmp_path)
        for job, stamp in seen.items():
            assert now.get(job) == stamp, f"finished job {job} was redone or lost"
        seen = now
        if kills == 5:
            break
    assert kills == 5 and seen, (kills, seen)
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    for job, stamp in seen.items():
        assert _finished_files(tmp_path)[job] == stamp, f"finished job {job} was redone"
    assert not [n for n in os.listdir(os.path.join(tmp_path, "jobs")) if n.startswith(".tmp-")]
    assert_same_dataset(tmp_path, reference)
    # a re-run over a finished dataset runs nothing
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0 and "this run: 0 jobs" in again.stdout


def test_ray_tasks_give_the_same_bits_as_the_pool(reference, meshes, tmp_path):
    import ray  # installed with the test extra
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        run = build.build_dataset([str(meshes)], dataset_config.DatasetConfig(**SETTINGS), str(tmp_path),
                               dataset_config.RunnerConfig(ray_address="auto", progress=False))
    finally:
        ray.shutdown()
    assert len(run.ran) == 6
    assert_same_dataset(tmp_path, reference)


def test_ray_flag_without_ray_is_a_one_line_error(meshes, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray now raises ImportError
    rc = cli_main(["dataset", str(meshes), "--out", str(tmp_path / "d"), "--ray", "auto", *CLI_SETTINGS])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "pip install 'dgn-warp[ray]'" in err[0]
    assert not (tmp_path / "d").exists()


@pytest.mark.parametrize("case", ["no_meshes", "missing", "bad_list_entry", "not_a_mesh", "scale_word",
                                  "scale_negative", "scale_twice", "workers_zero", "workers_word", "out_is_file",
                                  "out_under_file", "hand", "same_code"])
def test_bad_input_is_one_line_exit_2_before_any_compute(case, meshes, tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    (tmp_path / "list.txt").write_text("# my meshes\nbrick.obj\nmissing.obj\n")
    (tmp_path / "brick.obj").write_bytes((meshes / "brick.obj").read_bytes())
    (tmp_path / "file").write_text("")
    other = tmp_path / "other"
    other.mkdir()
    (other / "brick.obj").write_bytes((meshes / "brick.obj").read_bytes())
    out = str(tmp_path / "out")
    inputs, extra, needle = [str(meshes)], [], None
    if case == "no_meshes":
        inputs, needle = [str(empty)], "no meshes found"
    elif case == "missing":
        inputs, needle = [str(tmp_path / "nope.obj")], "nope.obj"
    elif case == "bad_list_entry":
        inputs, needle = [str(tmp_path / "list.txt")], "list.txt:3: missing.obj"
    elif case == "not_a_mesh":
        inputs, needle = [str(meshes / "notes.md")], "notes.md"
    elif case == "scale_word":
        extra, needle = ["--scales", "0.06,big"], "--scales"
    elif case == "scale_negative":
        extra, needle = ["--scales", "0.06,-0.1"], "--scales"
    elif case == "scale_twice":
        extra, needle = ["--scales", "0.1,0.10"], "given twice"
    elif case == "workers_zero":
        extra, needle = ["--workers", "0"], "--workers"
    elif case == "workers_word":
        extra, needle = ["--workers", "many"], "--workers"
    elif case == "out_is_file":
        out, needle = str(tmp_path / "file"), "is a file"
    elif case == "out_under_file":
        out, needle = str(tmp_path / "file" / "sub"), "cannot write"
    elif case == "hand":
        extra, needle = ["--hand", "octopus"], "octopus"
    elif case == "same_code":
        inputs, needle = [str(tmp_path / "brick.obj"), str(other / "brick.obj")], "same object code 'brick'"
    rc = cli_main(["dataset", *inputs, "--out", out, *CLI_SETTINGS, *extra])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2, err
    assert len(err) == 1 and needle in err[0], err
    assert not os.path.isdir(os.path.join(out, "jobs")) or not os.listdir(os.path.join(out, "jobs"))


def test_other_settings_into_a_finished_folder_are_refused(reference, meshes, capsys):
    rc = cli_main(["dataset", str(meshes), "--out", reference.out, *CLI_SETTINGS, "--steps", "9"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "other settings" in err[0] and "steps" in err[0]


def test_gpu_workers_are_dealt_one_device_each_and_pinned_before_warp_starts(monkeypatch):
    assert workers.device_slots("cpu", 2, gpu_count=0) == ["cpu", "cpu"]
    assert workers.device_slots("cuda", 8, gpu_count=8) == [str(i) for i in range(8)]
    assert workers.device_slots("cuda", 3, gpu_count=2, visible="4,6") == ["4", "6", "4"]
    assert workers.device_slots("cuda:1", 2, gpu_count=2, visible="4,6") == ["6", "6"]
    with pytest.raises(InputError):
        workers.device_slots("cuda", 1, gpu_count=0)
    # what a worker process does with its slot: it sees only that GPU, as cuda:0
    monkeypatch.setattr(workers, "_worker_device", "cpu")
    monkeypatch.setenv("CUDA_VISIBLE_DEVICES", "0,1")
    slots = queue.Queue()
    slots.put("1")
    workers._init_worker(slots)
    assert os.environ["CUDA_VISIBLE_DEVICES"] == "1" and workers._worker_device == "cuda:0"
    assert dataset_inputs.auto_workers("cpu") == len(os.sched_getaffinity(0))


def test_a_spawned_worker_can_pin_its_gpu_because_nothing_before_the_initializer_imports_warp():
    # spawn imports the driver's main module and dgn_warp.dataset.workers before the pool initializer runs; if either
    # imported Warp, CUDA would be initialized before CUDA_VISIBLE_DEVICES is set and every worker would see all GPUs
    probe = "import sys, dgn_warp.cli, dgn_warp.dataset.workers; print(sorted(m for m in sys.modules if m.startswith('warp')))"
    p = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0 and p.stdout.strip() == "[]", p.stdout + p.stderr


def test_eval_and_convert_take_a_dataset_folder(reference, tmp_path, capsys):
    """`dgn-warp eval DIR` tables every object and writes one sheet each; `convert DIR OUT --to dexgraspnet` writes
    one DexGraspNet .npy per object; `--to` on a stage is a one-line error."""
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(reference.out, out)
    assert cli_main(["eval", str(out)]) == 0
    text = capsys.readouterr().out
    assert all(label in text for label in ("ball", "brick", "total"))
    assert sorted(os.listdir(out / "sheets")) == ["ball.png", "brick.png"]
    assert cli_main(["convert", str(out), str(tmp_path / "npy"), "--to", "dexgraspnet"]) == 0
    assert sorted(os.listdir(tmp_path / "npy")) == ["ball.npy", "brick.npy"]
    kept = {r["object"]: 0 for r in reference.records.values() if r["status"] == "finished"}
    for r in reference.records.values():
        if r["status"] == "finished":
            kept[r["object"]] += r["kept"]
    for code, n in kept.items():  # the filter-passing grasps of every scale
        path = tmp_path / "npy" / f"{code}.npy"
        assert len(np.load(path, allow_pickle=True)) == n
    stage = os.path.join(reference.out, reference.records["ball_scale0.1"]["stage"])
    rc = cli_main(["convert", stage, str(tmp_path / "g.npy"), "--to", "dexgraspnet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "--to" in err[0] and not (tmp_path / "g.npy").exists()


def _dataset_on_the_box(out, settings, flag, value, field, capsys):
    """`dgn-warp dataset box` into ``out`` with ``flag value``: its one record must carry ``field`` = value; returns
    the job's stored grasps."""
    from dgn_warp.stages import read_grasp_stage

    rc = cli_main(["dataset", "box", "--out", out, *settings, flag, str(value)])
    assert rc == 0, capsys.readouterr().err
    records = dataset_records.read_records(out)
    assert [r["settings"][field] for r in records.values()] == [value]
    return read_grasp_stage(os.path.join(out, records["box_scale0.1"]["stage"])).grasps


def test_the_closure_test_runs_in_every_job_is_recorded_and_must_match_on_resume(tmp_path, capsys):
    """`dataset --closure-friction 0.5`: each job's filter runs the closure test (its stage keeps exactly the grasps
    passing the other tests with Q1 > 0), the records carry the friction, and resuming the folder with another
    friction, or with the test off, is refused in one line naming closure_friction."""
    out = str(tmp_path / "closure")
    # the built-in box with the reference's E_fc: at 16 x 1500 steps a few grasps pass the other tests
    settings = ["--scales", "0.1", "--grasps", "16", "--steps", "1500", "--seed", "5", "--fc-friction", "off", "--quiet"]
    g = _dataset_on_the_box(out, settings, "--closure-friction", 0.5, "closure_friction", capsys)
    tested = np.isfinite(g.closure_q1)
    assert tested.any(), "no grasp passed the other tests: the closure test did not run"
    np.testing.assert_array_equal(g.passed_filter, tested & (g.closure_q1 > 0))
    for extra in (["--closure-friction", "0.6"], []):
        rc = cli_main(["dataset", "box", "--out", out, *settings, *extra])
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2 and len(err) == 1 and "other settings" in err[0] and "closure_friction" in err[0], err


def test_the_gravity_form_of_e_fc_runs_in_every_job_and_must_match_on_resume(tmp_path, capsys):
    """`dataset --fc-friction 0.7`: each job synthesizes with ForceClosure(friction=0.7) (its stage's poses equal
    the library's run with that config and the job's object code, and not the reference E_fc's), the records carry
    the friction, and resuming with the default's (0.5) or with it off is refused in one line naming
    fc_friction, the off value shown as "off"."""
    import dgn_warp as dgn
    from dgn_warp.pipeline.synthesizer import Synthesizer

    out = str(tmp_path / "gravity")
    settings = ["--scales", "0.1", "--grasps", "4", "--steps", "60", "--seed", "2", "--quiet"]
    stored = _dataset_on_the_box(out, settings, "--fc-friction", 0.7, "fc_friction", capsys)
    hand, obj = dgn.load_hand("shadow", visuals=False), dgn.load_object("box", scale=0.1)
    base = dgn.SynthesisConfig(num_grasps=4, seed=2, annealing=dgn.AnnealingConfig(steps=60))
    runs = {mu: Synthesizer(hand, obj, base if mu is None else base.with_term("E_fc", friction=mu), device="cpu",
                            code="box").run(progress=False).grasps for mu in (None, 0.7)}
    np.testing.assert_allclose(stored.joint_positions, runs[0.7].joint_positions, rtol=0, atol=1e-6)
    assert not np.allclose(stored.joint_positions, runs[None].joint_positions, atol=1e-4)
    for extra, says in (([], "this run: 0.5"), (["--fc-friction", "off"], "this run: off")):
        rc = cli_main(["dataset", "box", "--out", out, *settings, *extra])
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2 and len(err) == 1 and "other settings" in err[0] and "fc_friction = 0.7" in err[0], err
        assert says in err[0], err


@pytest.mark.parametrize("field,bad", [("closure_friction", 0.0), ("fc_friction", -0.5)])
def test_frictions_are_checked_before_any_run(field, bad):
    with pytest.raises(ValueError, match=field):
        dataset_config.DatasetConfig(**{field: bad})
