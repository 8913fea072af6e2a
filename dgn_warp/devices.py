"""Device selection with a clear error for devices this machine lacks."""

from __future__ import annotations

from dgn_warp.errors import InputError


def resolve_device(name: str | None):
    """A ``warp.context.Device`` for "cpu", "cuda", "cuda:N" or None (Warp's preferred device)."""
    import warp as wp

    wp.init()
    if name is None:
        return wp.get_preferred_device()
    name = str(name)
    if name.startswith("cuda"):
        if not wp.is_cuda_available():
            raise InputError(f"--device {name}", "no CUDA device is available on this machine (use --device cpu)")
    elif name != "cpu":
        raise InputError(f"--device {name}", "unknown device; use cpu, cuda or cuda:N")
    try:
        return wp.get_device(name)
    except Exception as e:  # warp raises RuntimeError/ValueError for bad ordinals
        raise InputError(f"--device {name}", str(e)) from None
