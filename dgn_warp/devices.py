"""Device selection with a clear error for devices this machine lacks, and a quiet Warp start on CPU-only machines."""

from __future__ import annotations

import os
import sys
import tempfile

from dgn_warp.errors import InputError

# Warp's native library prints this to the process's stderr (from C, so Python cannot catch it) on every start on
# a machine without the NVIDIA driver. On such a machine it says nothing a CPU run needs; a CUDA request gets our
# own error, which mentions it.
_NO_DRIVER_MESSAGE = "Warp CUDA warning: Could not find or load the NVIDIA CUDA driver"

_driver_missing = False
_started = False  # wp.init() is idempotent, but later calls must not swap stderr under a running progress bar


def init_warp() -> None:
    """``wp.init()`` with Warp's missing-driver warning held back; every other line it prints is passed on."""
    global _driver_missing, _started
    import warp as wp

    if _started:
        return
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as captured:
        os.dup2(captured.fileno(), 2)
        try:
            wp.init()
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
        _started = True
        captured.seek(0)
        text = captured.read().decode("utf-8", errors="replace")
    for line in text.splitlines(keepends=True):
        if line.startswith(_NO_DRIVER_MESSAGE):
            _driver_missing = True
        else:
            sys.stderr.write(line)
    sys.stderr.flush()


def resolve_device(name: str | None):
    """A ``warp.context.Device`` for "cpu", "cuda", "cuda:N" or None (Warp's preferred device)."""
    import warp as wp

    init_warp()
    if name is None:
        return wp.get_preferred_device()
    name = str(name)
    if name.startswith("cuda"):
        if not wp.is_cuda_available():
            why = " (Warp could not load the NVIDIA CUDA driver)" if _driver_missing else ""
            raise InputError(f"--device {name}", f"no CUDA device is available on this machine{why}; use --device cpu")
    elif name != "cpu":
        raise InputError(f"--device {name}", "unknown device; use cpu, cuda or cuda:N")
    try:
        return wp.get_device(name)
    except (RuntimeError, ValueError) as e:  # what Warp raises for a bad ordinal
        raise InputError(f"--device {name}", str(e)) from None
