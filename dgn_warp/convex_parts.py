"""Convex pieces of an object: its CoACD decomposition (validation's colliders), cached on disk, and its convex
hull (where the palms start).
"""

from __future__ import annotations

import logging
import math
import os
import zipfile

from typing import TYPE_CHECKING

import numpy as np

from dgn_warp.errors import InputError, short_reason
from dgn_warp.io_utils import atomic_path

if TYPE_CHECKING:
    from dgn_warp.objects import ObjectAsset

log = logging.getLogger(__name__)

_COACD_CACHE_VERSION = 1  # bump when the stored layout or the fixed CoACD settings change



def _default_cache_dir() -> str:
    root = os.environ.get("DGN_WARP_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "dgn-warp")
    return os.path.join(root, "coacd")


def convex_decomposition(
    obj: ObjectAsset, *, threshold: float = 0.08, max_parts: int = 16, cache_dir: str | None = None
) -> list[tuple[np.ndarray, np.ndarray]]:
    """CoACD convex parts of ``obj``: a list of (vertices (K, 3) float64 [m], faces (M, 3) int32), object frame.

    ``threshold`` is CoACD's concavity threshold (smaller: more, tighter parts), ``max_parts`` caps the number of
    parts. Results are cached as ``<cache_dir>/<content_hash>-t<threshold>-p<max_parts>.npz``; cache_dir defaults
    to ``$DGN_WARP_CACHE/coacd``, else ``~/.cache/dgn-warp/coacd``. An unreadable cache file is recomputed.
    """
    threshold = float(threshold)
    if not (math.isfinite(threshold) and 0.0 < threshold <= 1.0):
        raise InputError("--coacd-threshold", f"must be in (0, 1], got {threshold!r}")
    if isinstance(max_parts, bool) or int(max_parts) != max_parts or int(max_parts) < 1:
        raise InputError("--coacd-max-parts", f"must be a positive integer, got {max_parts!r}")
    max_parts = int(max_parts)

    folder = cache_dir if cache_dir is not None else _default_cache_dir()
    path = os.path.join(
        folder, f"{obj.content_hash}-t{threshold:.6g}-p{max_parts}-v{_COACD_CACHE_VERSION}.npz"
    )
    parts = _read_parts(path)
    if parts is not None:
        return parts

    import coacd

    set_log_level = getattr(coacd, "set_log_level", None)  # older builds have none: noisy but harmless
    if set_log_level is not None:
        set_log_level("error")  # CoACD logs every iteration at info level
    mesh = coacd.Mesh(np.ascontiguousarray(obj.vertices, dtype=np.float64), np.ascontiguousarray(obj.faces, np.int32))
    # seed fixed: the cache key assumes the same input gives the same parts
    result = coacd.run_coacd(mesh, threshold=threshold, max_convex_hull=max_parts, seed=0)
    parts = [
        (np.ascontiguousarray(v, dtype=np.float64), np.ascontiguousarray(f, dtype=np.int32)) for v, f in result
    ]
    if not parts:
        raise RuntimeError(f"CoACD returned no parts for {obj.source}")
    _write_parts(path, parts)
    return parts


def _read_parts(path: str) -> list[tuple[np.ndarray, np.ndarray]] | None:
    if not os.path.exists(path):
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            vertices, faces = data["vertices"], data["faces"]
            v_split = np.cumsum(data["vertex_counts"])[:-1]
            f_split = np.cumsum(data["face_counts"])[:-1]
        return [
            (v.astype(np.float64), f.astype(np.int32))
            for v, f in zip(np.split(vertices, v_split), np.split(faces, f_split))
        ]
    except (OSError, EOFError, KeyError, ValueError, zipfile.BadZipFile) as exc:  # truncated or foreign: recompute
        log.warning("ignoring unreadable CoACD cache %s (%s)", path, short_reason(exc))
        return None


def _write_parts(path: str, parts: list[tuple[np.ndarray, np.ndarray]]) -> None:
    try:
        with atomic_path(path, suffix=".npz") as tmp:
            with open(tmp, "wb") as fh:  # a file object: np.savez would append .npz to a bare path
                np.savez(
                    fh,
                    vertices=np.concatenate([v for v, _ in parts]),
                    faces=np.concatenate([f for _, f in parts]),
                    vertex_counts=np.array([len(v) for v, _ in parts], dtype=np.int64),
                    face_counts=np.array([len(f) for _, f in parts], dtype=np.int64),
                )
    except OSError as exc:  # a read-only cache must not stop synthesis
        log.warning("cannot write CoACD cache %s (%s)", path, short_reason(exc))



def convex_hull_mesh(vertices: np.ndarray):
    """The convex hull of ``vertices`` (V, 3) as a ``trimesh.Trimesh`` with outward faces: trimesh's ``convex_hull``
    (same Qhull options, the same faces in the same order) without its clean-up pass.

    That pass (``process=True`` and ``fix_normals``) merges vertices and walks a graph of every hull face; for a
    convex million-face object it took ~0.5 GB (benchmarks/RESULTS.md). Both are no-ops on a hull whose faces were
    each oriented away from the centroid: Qhull's vertices are distinct points, and every face of a convex polytope
    has the centroid behind it.
    """
    import trimesh
    from scipy.spatial import ConvexHull, QhullError

    points = np.asarray(vertices, dtype=np.float64)
    try:
        hull = ConvexHull(points, qhull_options="QbB Pp Qt")
    except QhullError:
        hull = ConvexHull(points, qhull_options="QJ")  # trimesh's retry: joggle degenerate input
    keep = np.sort(hull.vertices)
    remap = np.zeros(len(points), dtype=np.int64)
    remap[keep] = np.arange(len(keep))
    faces = remap[hull.simplices]
    points = points[keep]
    tri = points[faces]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    length = np.linalg.norm(cross, axis=1)
    valid = length > 1e-12  # trimesh's unitize threshold: zero-area faces have no direction
    faces, cross, length, tri = faces[valid], cross[valid], length[valid], tri[valid]
    centres = tri.mean(axis=1)
    area = 0.5 * length
    centroid = np.average(centres, weights=area, axis=0) if area.sum() > 0 else points.mean(axis=0)
    normals = cross / length[:, None]
    backwards = np.einsum("ij,ij->i", normals, centres - centroid) < 0.0
    faces[backwards] = faces[backwards][:, ::-1]
    normals[backwards] *= -1.0
    return trimesh.Trimesh(vertices=points, faces=faces, face_normals=normals, process=False)
