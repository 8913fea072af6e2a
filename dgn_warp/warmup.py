"""Load (compile on first use, then cache) every Warp module synthesis needs, so its cost is reported apart."""

from __future__ import annotations

import warp as wp


def compile_kernels(device=None) -> None:
    from dgn_warp.kernels import annealing, energy, fk, geometry, object_sdf, penetration

    for mod in (geometry, fk, object_sdf, energy, penetration, annealing):
        wp.load_module(mod, device=device)
