"""Reading mesh files: OBJ, STL, PLY, OFF and GLB through trimesh, with every way a file can be broken reported
as one :class:`~dgn_warp.errors.InputError` naming the file.

A file holding several meshes (a GLB scene) is flattened into one mesh with the scene transforms applied.
"""

from __future__ import annotations

import os

import numpy as np

from dgn_warp import demo_objects
from dgn_warp.errors import InputError, short_reason

SUPPORTED_EXTENSIONS = (".obj", ".stl", ".ply", ".off", ".glb")


def load_trimesh(path: str, *, what: str = "mesh", **options):
    """``trimesh.load(path, **options)``, its failure one InputError naming the file ("cannot read <what> (...)").

    Every mesh file the project reads is parsed here. trimesh and the loaders behind it raise whatever their parser
    meets in a broken file (IndexError, ValueError, struct.error, zipfile.BadZipFile, pycollada's DaeError, ...), so
    this is the one except that takes any Exception: whatever the parse raises means the file cannot be read.
    """
    import trimesh

    try:
        return trimesh.load(path, **options)
    except Exception as exc:  # see the docstring: a parse failure of any type
        raise InputError(path, f"cannot read {what} ({short_reason(exc)})") from exc


def read_mesh_file(path: str) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) float64 and faces (F, 3) int64 exactly as in the file (no processing)."""
    if not os.path.exists(path):
        hint = ""
        if os.sep not in path and not os.path.splitext(path)[1]:
            hint = f" (and not a built-in object: {', '.join(sorted(demo_objects.BUILDERS))})"
        raise InputError(path, "no such file" + hint)
    if os.path.isdir(path):
        raise InputError(path, "is a directory, not a mesh file")
    ext = os.path.splitext(path)[1].lower()
    if ext not in SUPPORTED_EXTENSIONS:
        raise InputError(
            path, f"unknown mesh format {ext or '(no extension)'!r}; supported: {', '.join(SUPPORTED_EXTENSIONS)}"
        )
    if os.path.getsize(path) == 0:
        raise InputError(path, "empty mesh (the file is empty)")
    if ext == ".stl":
        _check_stl(path)
    # force="mesh" concatenates every geometry of a scene (GLB) with its transform applied
    loaded = load_trimesh(path, file_type=ext[1:], force="mesh", process=False)
    try:
        vertices = np.asarray(getattr(loaded, "vertices", np.zeros((0, 3))), dtype=np.float64).reshape(-1, 3)
        faces = np.asarray(getattr(loaded, "faces", np.zeros((0, 3))), dtype=np.int64).reshape(-1, 3)
    except (TypeError, ValueError) as exc:  # arrays of the wrong shape or type
        raise InputError(path, f"cannot read mesh ({short_reason(exc)})") from exc
    if len(faces) == 0:
        points = len(vertices)
        if points == 0:  # force="mesh" turns a point cloud into an empty mesh: look at what the file really holds
            try:
                points = len(getattr(load_trimesh(path, file_type=ext[1:], process=False), "vertices", ()))
            except InputError:  # unreadable as anything: reported as empty below
                points = 0
        if points:
            raise InputError(path, f"no triangles, only {points} points (a point cloud?); dgn-warp needs a "
                                   "triangle mesh: reconstruct a surface from the points first")
    if len(vertices) == 0 or len(faces) == 0:
        raise InputError(path, f"empty mesh ({len(vertices)} vertices, {len(faces)} triangles could be read)")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise InputError(path, "cannot read mesh (a face refers to a vertex that does not exist)")
    return vertices, faces


def _check_stl(path: str) -> None:
    """InputError for a truncated or corrupt STL, which trimesh reads as an empty mesh without a word.

    A binary STL is an 80-byte header, a uint32 triangle count and 50 bytes per triangle, so its size is known
    from the count. An ASCII one starts with "solid" and ends with "endsolid" (binary headers may start with
    "solid" too, so the size test comes first).
    """
    size = os.path.getsize(path)
    with open(path, "rb") as f:
        head = f.read(84)
        count = int(np.frombuffer(head[80:84], dtype="<u4")[0]) if len(head) == 84 else None
        if count is not None and 84 + 50 * count == size:
            return
        if head.lstrip().lower().startswith(b"solid"):
            f.seek(max(0, size - 4096))
            if b"endsolid" in f.read().lower():
                return
            raise InputError(path, "truncated or corrupt ASCII STL (no 'endsolid' at the end); re-export the mesh")
    if count is None:
        raise InputError(path, f"truncated or corrupt binary STL ({size} bytes, shorter than the 84-byte header)")
    raise InputError(path, f"truncated or corrupt binary STL (its header promises {count} triangles, "
                           f"{84 + 50 * count} bytes, the file has {size}); re-export the mesh")
