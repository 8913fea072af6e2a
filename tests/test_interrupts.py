"""Ctrl-C, SIGTERM and SIGKILL at any point leave no partial output and no modified input stage.

Outputs are written to a temporary file beside the target and renamed over it; Ctrl-C and SIGTERM unwind through
the ``finally`` that removes the temporary file, and an orphan of a SIGKILL is removed by the next write of the same
target. These tests run the CLI in a child process and signal it mid-run, as a user or a batch scheduler would.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import threading
import time

import pytest

from dgn_warp.cli import main


def _start(args, marker: str, timeout: float = 300.0):
    """Start the CLI; return (process, captured stderr list) once ``marker`` has appeared on its stderr."""
    p = subprocess.Popen([sys.executable, "-m", "dgn_warp.cli", *map(str, args)], stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, env=dict(os.environ))
    seen: list[str] = []

    def pump():
        for chunk in iter(lambda: p.stderr.read1(4096), b""):
            seen.append(chunk.decode(errors="replace"))

    threading.Thread(target=pump, daemon=True).start()
    t = time.monotonic()
    while marker not in "".join(seen):
        if p.poll() is not None:
            pytest.fail(f"the run ended (rc {p.returncode}) before {marker!r}: {''.join(seen)}")
        if time.monotonic() - t > timeout:
            p.kill()
            pytest.fail(f"no {marker!r} within {timeout} s: {''.join(seen)}")
        time.sleep(0.1)
    return p, seen


def _leftovers(folder):
    return sorted(n for n in os.listdir(folder) if n.startswith(".tmp-"))


@pytest.mark.parametrize("sig, rc", [(signal.SIGINT, 130), (signal.SIGTERM, 143), (signal.SIGKILL, -9)])
def test_signal_during_synthesis_leaves_no_file(tmp_path, sig, rc):
    out = tmp_path / "g.usda"
    # the progress bar's first refresh ("synth") means optimization has started
    p, seen = _start(["synth", "--object", "box", "--num", "2", "--steps", "1000000", "--out", out], "synth")
    time.sleep(0.5)
    p.send_signal(sig)
    assert p.wait(timeout=120) == rc, "".join(seen)
    assert "Traceback" not in "".join(seen)
    assert not out.exists() and _leftovers(tmp_path) == []


@pytest.fixture(scope="module")
def stage(tmp_path_factory):
    path = tmp_path_factory.mktemp("interrupts") / "box.usda"
    assert main(["synth", "--object", "box", "--scale", "0.05", "--num", "4", "--steps", "50", "--out", str(path),
                 "--quiet"]) == 0
    return path


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL])
def test_signal_during_validation_leaves_the_stage_as_it_was(stage, sig):
    before = (stage.read_bytes(), os.stat(stage).st_mtime_ns)
    # "validate" is the progress bar over grasps: the Newton model is built and simulation has begun
    p, seen = _start(["validate", stage, "--all"], "validate")
    p.send_signal(sig)
    p.wait(timeout=120)
    assert "Traceback" not in "".join(seen)
    assert (stage.read_bytes(), os.stat(stage).st_mtime_ns) == before
    assert _leftovers(stage.parent) == []


def test_a_writer_killed_mid_write_leaves_no_target_and_its_orphan_is_cleared(tmp_path):
    from dgn_warp.io_utils import atomic_write_text

    target = tmp_path / "out.usda"
    child = textwrap.dedent(f"""
        import os, signal
        from dgn_warp.io_utils import atomic_path
        with atomic_path({str(target)!r}) as tmp:
            with open(tmp, "w") as f:
                f.write("#usda 1.0\\n(half a stage")
                f.flush()
            os.kill(os.getpid(), signal.SIGKILL)
    """)
    assert subprocess.run([sys.executable, "-c", child]).returncode == -9
    assert not target.exists()
    assert len(_leftovers(tmp_path)) == 1  # what SIGKILL leaves: a hidden temporary file, never the target
    atomic_write_text(str(target), "#usda 1.0\n")
    assert target.read_text() == "#usda 1.0\n"
    assert _leftovers(tmp_path) == []


def test_an_interrupt_inside_a_destructor_is_raised_again_outside_it():
    """Ctrl-C that lands in a Warp array's __del__ must neither print "Exception ignored" nor be lost."""
    child = textwrap.dedent("""
        import sys, time
        from dgn_warp import cli
        sys.unraisablehook = cli._interrupt_in_destructor(sys.unraisablehook)

        class Buffer:
            def __del__(self):
                raise KeyboardInterrupt  # what the default SIGINT handler does when the signal lands here

        try:
            Buffer()
            time.sleep(5)  # the re-raised signal interrupts this
            print("lost")
        except KeyboardInterrupt:
            print("interrupted")
    """)
    p = subprocess.run([sys.executable, "-c", child], capture_output=True, text=True, timeout=60)
    assert p.stdout.strip() == "interrupted", p.stdout + p.stderr
    assert "Exception ignored" not in p.stderr and "Traceback" not in p.stderr
