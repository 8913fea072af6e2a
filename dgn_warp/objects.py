"""The object layer: load a mesh (a built-in demo object or a file), clean it, make it watertight, normalize it.

Every object is returned as an :class:`ObjectAsset` whose vertices are in metres, centred on the bounding-box
centre and scaled so that the farthest vertex is ``scale`` from the origin (the reference's object scales are
0.06-0.15 m). Reading files is :mod:`dgn_warp.mesh_files`, the repair :mod:`dgn_warp.mesh_repair` (its steps, in
order, and why), the convex parts :mod:`dgn_warp.convex_parts`, surface samples :mod:`dgn_warp.sampling`.

Every problem a user can cause (missing file, unknown extension, unreadable or empty file, NaN coordinates, a
degenerate mesh, a bad scale) raises :class:`dgn_warp.errors.InputError` naming the file.

Cleaning. The mesh is first centred and scaled to unit radius so every tolerance below is relative to the object's
size, then: vertices merged, zero-area and duplicate faces dropped, unreferenced vertices dropped.

Repair: the first of fill_holes, a manifold merge, a voxel remesh and (last resort) the convex hull that gives a
closed, consistently oriented, positive-volume mesh; ``repair`` records which, ``was_watertight`` whether the
cleaned input was watertight before any repair.
"""

from __future__ import annotations

import dataclasses
import hashlib
import logging
import math
import os

import numpy as np

from dgn_warp import demo_objects
from dgn_warp.errors import InputError
from dgn_warp.mesh_files import read_mesh_file
from dgn_warp.mesh_repair import make_watertight as repair_to_watertight  # load_object's flag has the name
from dgn_warp.mesh_repair import orient_outward
from dgn_warp.mesh_topology import is_watertight

log = logging.getLogger(__name__)

# Tolerances on the unit-radius mesh.
_DEGENERATE_RELATIVE = 1e-9  # spread (singular value) below this fraction of the largest counts as zero
_AREA_EPS = 1e-12


@dataclasses.dataclass(frozen=True, kw_only=True)
class ObjectAsset:
    """One object mesh, ready for synthesis. The arrays are read-only (the content hash must stay valid)."""

    name: str  # built-in name (e.g. "mug") or the input file's basename
    source: str  # the input path as given, or the built-in name
    vertices: np.ndarray  # (V, 3) float64 [m], centred on the bounding-box centre, max vertex norm == scale
    faces: np.ndarray  # (F, 3) int32, outward (counter-clockwise) winding when watertight
    scale: float  # [m], radius of the normalized object (max vertex norm)
    was_watertight: bool  # whether the cleaned input mesh was watertight before repair
    content_hash: str  # sha256 hex of the final vertices, faces and scale (cache key)
    repair: str = "none"  # which repair step produced the mesh: none|fill_holes|manifold_merge|voxel|convex_hull

    @property
    def trimesh(self):
        """A new ``trimesh.Trimesh`` of vertices/faces (``process=False``: indices stay those of this asset)."""
        import trimesh

        return trimesh.Trimesh(vertices=self.vertices.copy(), faces=self.faces.copy(), process=False)


def builtin_objects() -> list[str]:
    """Names of the built-in demo objects, sorted."""
    return sorted(demo_objects.BUILDERS)


def load_object(source: str, *, scale: float = 0.1, make_watertight: bool = True) -> ObjectAsset:
    """Load a built-in object by name or a mesh file (OBJ/STL/PLY/OFF/GLB), clean, repair and normalize it.

    A built-in name wins over a file of the same name in the working directory (built-in names have no extension,
    so such a file could not be read anyway). ``scale`` [m] is the radius of the normalized object.
    Raises InputError for every user mistake.
    """
    scale = _check_scale(scale)
    source = os.fspath(source)
    if source in demo_objects.BUILDERS:
        name = source
        vertices, faces = demo_objects.build(source)
    else:
        name = os.path.basename(source)
        vertices, faces = read_mesh_file(source)

    mesh = _clean(vertices, faces, what=source)
    del vertices, faces  # the raw arrays are as big as the mesh: free them before the repair's peak
    was_watertight = is_watertight(mesh.vertices, mesh.faces)
    repair = "none"
    if make_watertight:
        mesh, repair = repair_to_watertight(mesh, what=source)
        if repair != "none":
            log.info("%s: repaired to a watertight mesh by %s", source, repair)
    elif was_watertight:
        orient_outward(mesh)

    vertices = _normalize(np.asarray(mesh.vertices, dtype=np.float64), scale)
    faces = np.ascontiguousarray(mesh.faces, dtype=np.int32)
    vertices.setflags(write=False)
    faces.setflags(write=False)
    return ObjectAsset(
        name=name,
        source=source,
        vertices=vertices,
        faces=faces,
        scale=scale,
        was_watertight=was_watertight,
        content_hash=_content_hash(vertices, faces, scale),
        repair=repair,
    )


def object_from_arrays(vertices: np.ndarray, faces: np.ndarray, *, scale: float, source: str,
                       what: str | None = None) -> ObjectAsset:
    """An ObjectAsset for a mesh that is already normalized and scaled, e.g. the object read back from a stage.

    vertices: (V, 3) [m] in the object frame; faces: (F, 3) triangles; scale [m]: the radius it was normalized to;
    source: where the mesh came from. ``what`` names the input in errors (default ``source``)."""
    vertices = np.array(vertices, dtype=np.float64)
    faces = np.ascontiguousarray(faces, dtype=np.int32)
    if len(faces) == 0 or not np.all(np.isfinite(vertices)):
        raise InputError(what or source, "object mesh is empty or has non-finite vertices")
    watertight = is_watertight(vertices, faces)
    vertices.setflags(write=False)
    faces.setflags(write=False)
    return ObjectAsset(name=os.path.basename(source) or source, source=source, vertices=vertices, faces=faces,
                       scale=float(scale), was_watertight=watertight,
                       content_hash=_content_hash(vertices, faces, float(scale)))


def _check_scale(scale) -> float:
    try:
        value = float(scale)
    except (TypeError, ValueError):
        raise InputError("--scale", f"must be a positive number of metres, got {scale!r}") from None
    if isinstance(scale, bool) or not math.isfinite(value) or value <= 0.0:
        raise InputError("--scale", f"must be a positive finite number of metres, got {scale!r}")
    return value


def _clean(vertices: np.ndarray, faces: np.ndarray, *, what: str):
    """A cleaned, unit-radius trimesh.Trimesh; InputError for non-finite or degenerate input."""
    import trimesh

    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    if len(vertices) == 0 or len(faces) == 0:
        raise InputError(what, "empty mesh")
    if not np.isfinite(vertices).all():
        raise InputError(what, "mesh has NaN or infinite vertex coordinates")

    used = np.unique(faces)
    _check_spread(vertices[used], what)
    # unit radius first, so that the merge and area tolerances are relative to the object
    vertices = _normalize(vertices, 1.0, reference=vertices[used])

    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=False)
    mesh.merge_vertices(merge_tex=True, merge_norm=True)
    mesh.update_faces(mesh.nondegenerate_faces(height=1e-9))
    mesh.update_faces(mesh.unique_faces())
    mesh.remove_unreferenced_vertices()
    if len(mesh.faces) == 0 or float(mesh.area) <= _AREA_EPS:
        raise InputError(what, "degenerate mesh: every face has zero area")
    _check_spread(np.asarray(mesh.vertices), what)
    return mesh


def _check_spread(points: np.ndarray, what: str) -> None:
    """Reject point sets without volume: coincident, collinear or coplanar (in any direction, not only per axis)."""
    centred = points - points.mean(axis=0)
    sv = np.linalg.svd(centred, compute_uv=False) if len(points) >= 3 else np.zeros(3)
    sv = np.pad(sv, (0, 3 - len(sv)))
    if sv[0] <= 0.0:
        raise InputError(what, "degenerate mesh: all vertices coincide")
    if sv[1] <= _DEGENERATE_RELATIVE * sv[0]:
        raise InputError(what, "degenerate mesh: all vertices are collinear")
    if sv[2] <= _DEGENERATE_RELATIVE * sv[0]:
        raise InputError(what, "degenerate mesh: all vertices are coplanar (zero volume)")


def _normalize(vertices: np.ndarray, scale: float, reference: np.ndarray | None = None) -> np.ndarray:
    """Centre on the bounding-box centre (of ``reference``, default the vertices) and scale the max norm to scale."""
    ref = vertices if reference is None else reference
    centre = 0.5 * (ref.min(axis=0) + ref.max(axis=0))
    radius = float(np.linalg.norm(ref - centre, axis=1).max())
    return np.ascontiguousarray((vertices - centre) * (scale / radius), dtype=np.float64)


def _content_hash(vertices: np.ndarray, faces: np.ndarray, scale: float) -> str:
    h = hashlib.sha256()
    # the shapes go in too, so that different splits of the same bytes cannot collide
    h.update(np.asarray(vertices.shape + faces.shape, dtype="<i8").tobytes())
    h.update(np.ascontiguousarray(vertices, dtype="<f8").tobytes())
    h.update(np.ascontiguousarray(faces, dtype="<i4").tobytes())
    h.update(repr(float(scale)).encode())
    return h.hexdigest()
