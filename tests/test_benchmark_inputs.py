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
    ("hands.py", ["--pen-surface-weight", "-1"], "--pen-surface-weight"),
    ("synthesis_quality.py", ["--pen-surface-weight", "-1"], "--pen-surface-weight"),
    ("hands.py", ["--fc-friction", "-0.5"], "--fc-friction"),
    ("synthesis_quality.py", ["--fc-load", "0"], "--fc-load"),
    ("synthesis_quality.py", ["--fc-friction", "0.5", "--fc-force-ratio", "0.5"], "force_ratio"),
    ("hands.py", ["--fc-weight", "x"], "--fc-weight"),
    ("end_to_end.py", ["--device", "tpu"], "--device"),
    ("end_to_end.py", ["--objects", "no_such_object"], "no_such_object"),
    ("step_vs_faces.py", ["--rounds", "0"], "--rounds"),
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
