"""A dataset run's inputs, checked before any compute: meshes (files, folders, lists, built-in names), scales,
worker counts and the output folder."""

from __future__ import annotations

import os
import math

from dgn_warp.dataset.config import Job
from dgn_warp.errors import InputError

MESH_EXTENSIONS = (".obj", ".stl", ".ply", ".off", ".glb")  # those dgn_warp.mesh_files reads
LIST_EXTENSIONS = (".txt", ".lst")  # a text file listing meshes, one a line


def parse_scales(text: str) -> tuple[float, ...]:
    """'0.06,0.08' -> (0.06, 0.08) [m]; every scale positive and finite, no two the same."""
    scales = []
    for item in str(text).split(","):
        try:
            s = float(item)
        except ValueError:
            raise InputError("--scales", f"'{item.strip()}' is not a number (give metres, e.g. 0.06,0.08)") from None
        if not (math.isfinite(s) and s > 0):
            raise InputError("--scales", f"{item.strip()} must be a positive finite number of metres")
        scales.append(s)
    names = [f"{s:g}" for s in scales]
    dup = next((n for n in names if names.count(n) > 1), None)
    if dup is not None:
        raise InputError("--scales", f"scale {dup} is given twice")
    return tuple(scales)


def parse_workers(text: str) -> int | None:
    """'auto' -> None (decided by :func:`auto_workers`), else a positive integer."""
    if str(text) == "auto":
        return None
    try:
        n = int(text)
    except ValueError:
        raise InputError("--workers", f"'{text}' is neither a positive integer nor 'auto'") from None
    if n < 1:
        raise InputError("--workers", f"{n} must be at least 1")
    return n


def auto_workers(device: str) -> int:
    """One worker per visible GPU with ``cuda``, one for ``cuda:N``; on the CPU one per core this process may use."""
    if device == "cuda":
        import warp as wp

        return max(1, wp.get_cuda_device_count())
    if device.startswith("cuda:"):
        return 1
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def find_meshes(inputs) -> list[tuple[str, str]]:
    """(object code, mesh) for every input: mesh files, folders (searched recursively for mesh files), text files
    listing meshes or folders (one a line, relative to the list's folder, ``#`` comments), built-in object names.

    Raises InputError for a missing path, a file that is neither a mesh nor a list, no mesh at all, or two meshes
    that would share an object code (codes name the stages and key the random streams)."""
    from dgn_warp.objects import builtin_objects

    found: list[tuple[str, str]] = []

    def add(path: str, what: str):
        if path in builtin_objects() and not os.path.exists(path):
            found.append((path, path))
            return
        if os.path.isdir(path):
            for root, dirs, files in os.walk(path):
                dirs.sort()
                for name in sorted(files):
                    if name.lower().endswith(MESH_EXTENSIONS) and not name.startswith("."):
                        full = os.path.abspath(os.path.join(root, name))
                        found.append((os.path.splitext(name)[0], full))
            return
        if not os.path.exists(path):
            raise InputError(what, "no such file, folder or built-in object")
        lower = path.lower()
        if lower.endswith(MESH_EXTENSIONS):
            found.append((os.path.splitext(os.path.basename(path))[0], os.path.abspath(path)))
        elif lower.endswith(LIST_EXTENSIONS):
            try:
                with open(path) as f:
                    lines = f.read().splitlines()
            except (OSError, UnicodeDecodeError) as e:
                raise InputError(path, f"cannot read the list ({getattr(e, 'strerror', None) or e})") from None
            base = os.path.dirname(os.path.abspath(path))
            for number, line in enumerate(lines, 1):
                line = line.split("#", 1)[0].strip()
                if line:
                    entry = line if line in builtin_objects() else os.path.join(base, line)
                    add(entry, f"{path}:{number}: {line}")
        else:
            raise InputError(path, f"not a mesh ({', '.join(MESH_EXTENSIONS)}), a folder, or a list "
                                   f"({', '.join(LIST_EXTENSIONS)})")

    for item in inputs:
        add(os.fspath(item), os.fspath(item))
    if not found:
        raise InputError(" ".join(map(str, inputs)) or "MESH_OR_DIR", "no meshes found "
                         f"(looked for {', '.join(MESH_EXTENSIONS)})")
    by_code: dict[str, str] = {}
    unique = []
    for code, mesh in found:
        if code in by_code:
            if by_code[code] == mesh:
                continue  # the same mesh named twice
            raise InputError(mesh, f"has the same object code '{code}' as {by_code[code]}; rename one")
        by_code[code] = mesh
        unique.append((code, mesh))
    return unique


def plan_jobs(meshes: list[tuple[str, str]], scales: tuple[float, ...]) -> list[Job]:
    return [Job(object_code=code, mesh=mesh, scale=s) for code, mesh in meshes for s in scales]


def check_output_folder(out: str) -> str:
    """Create ``out`` if needed and check a file can be written there; returns its absolute path."""
    out = os.path.abspath(out)
    if os.path.exists(out) and not os.path.isdir(out):
        raise InputError(out, "--out must be a folder, and this is a file")
    try:
        os.makedirs(os.path.join(out, "jobs"), exist_ok=True)
        os.makedirs(os.path.join(out, "stages"), exist_ok=True)
        probe = os.path.join(out, "jobs", f".tmp-probe-{os.getpid()}")
        with open(probe, "w"):
            pass
        os.remove(probe)
    except OSError as e:
        raise InputError(out, f"cannot write into the output folder ({e.strerror or e})") from None
    return out
