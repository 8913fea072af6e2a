"""The benchmark scripts are run by users as they are, so they keep the CLI's contract for bad input: one line on
stderr naming the thing at fault, exit status 2, no traceback, and nothing printed before it."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parent.parent / "benchmarks"

CASES = [
    ("synthesis_quality.py", ["--num", "0"], "--num"),
    ("synthesis_quality.py", ["--snap-probability", "2"], "snap_probability"),
    ("synthesis_quality.py", ["--objects", "mug,no_such_object"], "no_such_object"),
    ("hands.py", ["--steps", "-1"], "--steps"),
    ("hands.py", ["--scales", "0"], "--scales"),
    ("hands.py", ["--seed", "1,1"], "--seed"),
    ("hands.py", ["--object-points", "0"], "--object-points"),
    ("hands.py", ["--seed", "0,x"], "--seed"),
    ("hands.py", ["--pen-surface-weight", "-1"], "--pen-surface-weight"),
    ("synthesis_quality.py", ["--pen-surface-weight", "-1"], "--pen-surface-weight"),
    ("hands.py", ["--fc-friction", "-0.5"], "--fc-friction"),
    ("synthesis_quality.py", ["--fc-load", "0"], "--fc-load"),
    ("synthesis_quality.py", ["--fc-friction", "0.5", "--fc-force-ratio", "0.5"], "force_ratio"),
    ("hands.py", ["--fc-weight", "x"], "--fc-weight"),
    ("hands.py", ["--closure-friction", "-1"], "--closure-friction"),
    ("end_to_end.py", ["--device", "tpu"], "--device"),
    ("end_to_end.py", ["--objects", "no_such_object"], "no_such_object"),
    ("end_to_end.py", ["--fc-friction", "-1"], "--fc-friction"),
    ("end_to_end.py", ["--fc-push-force", "0"], "--fc-push-force"),
    ("synthesis_quality.py", ["--fc-min-thickness", "-0.01"], "--fc-min-thickness"),
    ("q1_cost.py", ["--num", "0"], "--num"),
    ("q1_cost.py", ["--objects", "no_such_object"], "no_such_object"),
    ("step_vs_faces.py", ["--rounds", "0"], "--rounds"),
    ("step_profile.py", ["--steps", "0"], "--steps"),
    ("step_profile.py", ["--batch", "0"], "--batch"),
    ("synthesis_throughput.py", ["--batches", "8,0"], "--batches"),
    ("synthesis_throughput.py", ["--object", "no_such_object"], "no_such_object"),
    ("validation_throughput.py", ["--worlds", "x"], "--worlds"),
    ("validation_throughput.py", ["--stage", "/no/such/stage.usda"], "stage.usda"),
    ("dataset_throughput.py", ["--seed", "x"], "--seed"),
]


@pytest.mark.parametrize("script,args,named", CASES, ids=[f"{c[0]}{' '.join(c[1])}" for c in CASES])
def test_bad_input_is_one_line_with_exit_2(script, args, named):
    p = subprocess.run([sys.executable, str(BENCHMARKS / script), *args], capture_output=True, text=True,
                       timeout=300, env=dict(os.environ))
    assert p.returncode == 2, (p.returncode, p.stdout[-500:], p.stderr[-2000:])
    lines = [line for line in (p.stdout + p.stderr).splitlines() if line.strip()]
    assert len(lines) == 1, lines
    assert "Traceback" not in lines[0] and "error" in lines[0] and named in lines[0], lines[0]


def test_hands_benchmark_pools_its_seeds_with_an_interval():
    """`hands.py --seed 0,1 --closure-friction 0.5`: per filter, one row per seed and an "all" row whose counts are
    the seeds' sums, with the Wilson interval of its strict share of the kept grasps; the closure rows keep a
    subset of the reference rows' grasps."""
    from dgn_warp.metrics import success_interval

    p = subprocess.run([sys.executable, str(BENCHMARKS / "hands.py"), "--hands", "shadow", "--objects", "mug",
                        "--num", "8", "--steps", "1500", "--seed", "0,1", "--closure-friction", "0.5"],
                       capture_output=True, text=True, timeout=900, env=dict(os.environ))
    assert p.returncode == 0, p.stderr[-2000:]
    table = [r for r in (line.split() for line in p.stdout.splitlines()) if r[:2] == ["shadow", "mug"]]
    kept, strict = {}, {}
    for label in ("reference", "closure@0.5"):
        rows = {r[3]: r for r in table if r[4] == label}
        assert sorted(rows) == ["0", "1", "all"], p.stdout
        kept[label] = {s: int(r[6]) for s, r in rows.items()}
        strict_all = {s: float(r[9]) for s, r in rows.items()}  # % of every grasp of the row
        strict[label] = {s: round(strict_all[s] * (16 if s == "all" else 8) / 100) for s in rows}
        k, h = kept[label], strict[label]
        assert k["all"] == k["0"] + k["1"], p.stdout
        assert h["all"] == h["0"] + h["1"]
        # printed to one decimal: 31.25 prints as 31.2, 0.05 off
        assert float(rows["all"][5]) == pytest.approx(100 * k["all"] / 16, abs=0.0501)
        if k["all"]:
            assert float(rows["all"][7]) == pytest.approx(100 * h["all"] / k["all"], abs=0.0501)
            lo, hi = success_interval(h["all"], k["all"])
            assert rows["all"][8] == f"{100 * lo:.0f}-{100 * hi:.0f}"
    assert kept["reference"]["all"] > 0, p.stdout
    for s in ("0", "1"):  # the closure test only drops grasps, and never turns a lost one into a held one
        assert kept["closure@0.5"][s] <= kept["reference"][s]
        assert strict["closure@0.5"][s] <= strict["reference"][s]


def test_end_to_end_without_q1_validates_and_leaves_q1_out():
    """`end_to_end.py --no-q1`: the row validates (a strict %) but spends no time on Q1 and reports no mean Q1."""
    p = subprocess.run([sys.executable, str(BENCHMARKS / "end_to_end.py"), "--num", "16", "--steps", "3000",
                        "--no-q1"], capture_output=True, text=True, timeout=900, env=dict(os.environ))
    assert p.returncode == 0, p.stderr[-2000:]
    lines = p.stdout.splitlines()
    head = next(i for i, line in enumerate(lines) if line.split()[:1] == ["object"])
    names = ["object", "batch", "grasp-steps/s", "synth s", "filter %", "valid. s", "Q1 s", "world-steps/s",
             "validated/s", "strict %", "paper %", "Q1 strict", "peak GPU MB", "B/grasp"]
    row = dict(zip(names, lines[head + 1].split()))
    assert row["object"] == "mug" and row["batch"] == "16"
    assert float(row["Q1 s"]) == 0.0 and row["Q1 strict"] == "nan"
    # seed 0 keeps 9 of 16 (6 of 16 at the lower bounds of .ci/lower-bounds.txt, whose runs take other paths)
    assert float(row["filter %"]) > 0 and float(row["valid. s"]) > 0
    assert 0.0 <= float(row["strict %"]) <= 100.0


@pytest.mark.parametrize("flags, says", [([], "E_fc: gravity form, friction 0.5"),
                                          (["--fc-friction", "off"], "E_fc: reference"),
                                          (["--fc-push-force", "10"],
                                           "E_fc: gravity form, friction 0.5, push force 10.0 N"),
                                          (["--fc-min-thickness", "0"],
                                           "E_fc: gravity form, friction 0.5, on objects at least 0.0 m thick")])
def test_end_to_end_takes_e_fc_as_synth_does(flags, says):
    """`end_to_end.py` synthesizes with synth's E_fc (the gravity form at 0.5 by default, off with --fc-friction
    off, and the other --fc-* fields), and says which in its header."""
    p = subprocess.run([sys.executable, str(BENCHMARKS / "end_to_end.py"), "--num", "8", "--steps", "20",
                        "--no-validate", *flags], capture_output=True, text=True, timeout=600, env=dict(os.environ))
    assert p.returncode == 0, p.stderr[-2000:]
    assert p.stdout.splitlines()[0].endswith(says), p.stdout.splitlines()[0]
    lines = p.stdout.splitlines()
    head = next(i for i, line in enumerate(lines) if line.split()[:1] == ["object"])
    row = lines[head + 1].split()
    assert row[:2] == ["mug", "8"] and float(row[2]) > 0  # grasp-steps/s


def test_step_profile_times_every_kernel_of_a_cpu_step():
    """`step_profile.py --device cpu`: one row per kernel launched in a step, adjoints apart, the shares summing to
    100 %, and the synthesis step's own kernels among them."""
    p = subprocess.run([sys.executable, str(BENCHMARKS / "step_profile.py"), "--device", "cpu", "--batch", "4",
                        "--steps", "3", "--warmup", "5"], capture_output=True, text=True, timeout=600,
                       env=dict(os.environ))
    assert p.returncode == 0, p.stderr[-2000:]
    lines = p.stdout.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("activity")) + 1
    rows = {line[:48].strip(): line[48:].split() for line in lines[start:] if line.strip()}
    for name in ("self_penetration_fused", "sphere_penetration_fused", "reverse_penetration_fused",
                 "forward_kinematics", "forward_kinematics (adjoint)", "closest_faces"):
        assert name in rows, sorted(rows)
    assert sum(float(r[2].rstrip("%")) for r in rows.values()) == pytest.approx(100, abs=0.5)


def test_synthesis_throughput_times_the_reference_beside_the_default():
    """`synthesis_throughput.py --compare-reference`: each batch's row carries the reference E_fc's step time and
    the default energy's ratio to it, both positive."""
    p = subprocess.run([sys.executable, str(BENCHMARKS / "synthesis_throughput.py"), "--batches", "2,4", "--steps",
                        "3", "--warmup", "2", "--no-cold", "--compare-reference"], capture_output=True, text=True,
                       timeout=600, env=dict(os.environ))
    assert p.returncode == 0, p.stderr[-2000:]
    lines = p.stdout.splitlines()
    header = next(i for i, line in enumerate(lines) if line.split()[:1] == ["batch"])
    assert "reference ms/step" in lines[header] and "default x reference" in lines[header]
    rows = [line.split() for line in lines[header + 1:]]
    assert [r[0] for r in rows] == ["2", "4"]
    for r in rows:
        assert float(r[5]) > 0 and float(r[6].rstrip("x")) > 0, r
