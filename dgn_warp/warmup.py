"""Load (compile on first use, then cache) every Warp module synthesis needs, so its cost is reported apart; and
tell whether that load, or Newton's, will be a cold compile, so the CLI can say so before a long silence."""

from __future__ import annotations

import os

import warp as wp


def _synthesis_modules():
    # every kernel module of synthesis, its options' included (contact_forces: ForceClosure.friction / force_ratio);
    # kernels/validation.py is validation's, which Newton's compile dwarfs
    from dgn_warp.kernels import (annealing, contact_forces, contact_queries, energy, energy_sum, fk, geometry,
                                  object_sdf, penetration, self_penetration)

    return (geometry, fk, object_sdf, contact_queries, energy, penetration, self_penetration, contact_forces,
            energy_sum, annealing)


def compile_kernels(device=None) -> None:
    for mod in _synthesis_modules():
        wp.load_module(mod, device=device)


def kernels_cached(device) -> bool:
    """Whether every synthesis module has an entry in Warp's kernel cache for ``device``'s kind (after wp.init)."""
    device = wp.get_device(device)
    # Warp runs CPU kernels with blocks of one thread and names the cache entry after that variant.
    block_dim = 1 if device.is_cpu else None
    try:
        folders = [wp.get_module(m.__name__).get_module_identifier(block_dim) for m in _synthesis_modules()]
    except AttributeError:  # a Warp without these methods: we cannot tell, so say nothing rather than something false
        return True
    return all(os.path.isdir(os.path.join(wp.config.kernel_cache_dir, f)) for f in folders)


def packages_cached(prefixes: tuple[str, ...]) -> bool:
    """Whether Warp's kernel cache holds modules of every package in ``prefixes`` (e.g. ``("newton",)``).

    Newton compiles its modules lazily, on first launch, so they cannot be listed in advance; a cache without any
    of a package's modules means its first use compiles them all.
    """
    folder = wp.config.kernel_cache_dir
    try:
        names = os.listdir(folder) if folder else []
    except OSError:
        names = []
    return all(any(n.startswith(f"wp_{p}") for n in names) for p in prefixes)
