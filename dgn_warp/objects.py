"""The object layer: load a mesh (a built-in demo object or a file), clean it, make it watertight, normalize it.

Every object is returned as an :class:`ObjectAsset` whose vertices are in metres, centred on the bounding-box
centre and scaled so that the farthest vertex is ``scale`` from the origin (the reference's object scales are
0.06-0.15 m). On top of that: a cached CoACD convex decomposition and farthest-point surface sampling.

Reading files. OBJ, STL, PLY, OFF and GLB are read with trimesh; a file holding several meshes (a GLB scene) is
flattened into one mesh with the scene transforms applied. Every problem a user can cause (missing file, unknown
extension, unreadable or empty file, NaN coordinates, a degenerate mesh, a bad scale) raises
:class:`dgn_warp.errors.InputError` naming the file.

Cleaning. The mesh is first centred and scaled to unit radius so every tolerance below is relative to the object's
size, then: vertices merged, zero-area and duplicate faces dropped, unreferenced vertices dropped.

Repair (``make_watertight``), in order, the first that gives a closed, consistently oriented, positive-volume mesh
wins:

1. the cleaned mesh as it is (outward orientation fixed with trimesh's ``fix_normals``) when it is watertight;
2. trimesh's ``fill_holes`` + ``fix_normals``, only when the holes are separate simple loops: closes triangle and
   quad holes exactly with the input's own vertices (where holes touch, its cycle search patches across them);
3. manifold3d: merge vertices along open edges within manifold3d's tolerance and build a ``Manifold``; this
   closes cracks from vertices split a little apart (seams of exported files);
4. a voxel remesh, in the spirit of the reference's ManifoldPlus (flood the outside, keep what it cannot reach):
   on a grid of ``_REPAIR_RESOLUTION`` points across the longest side, free space is flooded from the border
   while keeping ``_SEAL_VOXELS`` away from the input surface, so holes and cracks narrower than about twice that
   (~6 % of the object's size) are sealed while real openings (a cup's mouth) stay open. The flooded space is
   widened back to ``_OFFSET_VOXELS`` from the surface (a morphological opening: concave corners are rounded, an
   open sheet becomes a closed shell), the boundary is extracted with marching tetrahedra (closed and manifold by
   construction), its vertices are snapped back to ``_KEEP_VOXELS`` off the input surface (onto the rim's plane
   over sealed holes), and manifold3d validates and simplifies it. Enclosed voids and internal faces are filled.
   Measured: the result lies ~0.3 voxel (~0.25 % of the size) outside the input on average, under 1.5 voxels
   everywhere; it takes a few seconds. Why not trimesh's ``voxelized().fill().marching_cubes``: marching cubes
   needs scikit-image (not a dependency), the surface is quantized to whole voxels and the fill leaks through
   any hole wider than a voxel; why not fan-filling every hole: fans over non-convex holes self-intersect;
5. the convex hull, as the last resort (always closed, but it loses every concavity; a warning is logged).

``was_watertight`` records whether the cleaned input was watertight before any repair.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import logging
import math
import os

import numpy as np

from dgn_warp import demo_objects
from dgn_warp.errors import InputError
from dgn_warp.io_utils import atomic_path
from dgn_warp.sampling import farthest_point_order

log = logging.getLogger(__name__)

SUPPORTED_EXTENSIONS = (".obj", ".stl", ".ply", ".off", ".glb")

# Voxel repair (step 4 of the module docstring), in voxels of the repair grid.
_REPAIR_RESOLUTION = 128  # grid points across the longest bounding-box side
_OFFSET_VOXELS = 0.9  # offset surface distance; >= sqrt(3)/2 so that a thin sheet stays a gap-free layer of voxels
_SEAL_VOXELS = 4.0  # free space narrower than about twice this is closed off (holes, cracks)
_KEEP_VOXELS = 0.2  # after snapping back, the surface stays this far out: thin sheets keep twice this thickness

# Tolerances on the unit-radius mesh.
_DEGENERATE_RELATIVE = 1e-9  # spread (singular value) below this fraction of the largest counts as zero
_AREA_EPS = 1e-12

_COACD_CACHE_VERSION = 1  # bump when the stored layout or the fixed CoACD settings change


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


# ----------------------------------------------------------------------------------------------------------------
# loading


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
        vertices, faces = _read_mesh_file(source)

    mesh = _clean(vertices, faces, what=source)
    del vertices, faces  # the raw arrays are as big as the mesh: free them before the repair's peak
    was_watertight = is_watertight(mesh.vertices, mesh.faces)
    repair = "none"
    if make_watertight:
        mesh, repair = _make_watertight(mesh, what=source)
        if repair != "none":
            log.info("%s: repaired to a watertight mesh by %s", source, repair)
    elif was_watertight:
        _orient_outward(mesh)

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


def object_from_arrays(vertices: np.ndarray, faces: np.ndarray, *, scale: float, source: str) -> ObjectAsset:
    """An ObjectAsset for a mesh that is already normalized and scaled, e.g. the object read back from a stage."""
    vertices = np.array(vertices, dtype=np.float64)
    faces = np.ascontiguousarray(faces, dtype=np.int32)
    if len(faces) == 0 or not np.all(np.isfinite(vertices)):
        raise InputError(source, "object mesh is empty or has non-finite vertices")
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


def _short_reason(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    reason = text[0].strip() if text else ""
    reason = reason or type(exc).__name__
    return reason if len(reason) <= 160 else reason[:157] + "..."


def _read_mesh_file(path: str) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) float64 and faces (F, 3) int64 exactly as in the file (no processing)."""
    import trimesh

    if not os.path.exists(path):
        hint = ""
        if os.sep not in path and not os.path.splitext(path)[1]:
            hint = f" (and not a built-in object: {', '.join(builtin_objects())})"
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
    try:
        # force="mesh" concatenates every geometry of a scene (GLB) with its transform applied
        loaded = trimesh.load(path, file_type=ext[1:], force="mesh", process=False)
        vertices = np.asarray(getattr(loaded, "vertices", np.zeros((0, 3))), dtype=np.float64).reshape(-1, 3)
        faces = np.asarray(getattr(loaded, "faces", np.zeros((0, 3))), dtype=np.int64).reshape(-1, 3)
    except Exception as exc:  # trimesh raises anything from IndexError to struct.error on broken files
        raise InputError(path, f"cannot read mesh ({_short_reason(exc)})") from exc
    if len(faces) == 0:
        points = len(vertices)
        if points == 0:  # force="mesh" turns a point cloud into an empty mesh: look at what the file really holds
            try:
                points = len(getattr(trimesh.load(path, file_type=ext[1:], process=False), "vertices", ()))
            except Exception:  # unreadable as anything: reported as empty below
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


# ----------------------------------------------------------------------------------------------------------------
# repair


@dataclasses.dataclass(frozen=True, kw_only=True)
class MeshTopology:
    """What the repair decides on, computed from the face array alone with a few integer arrays of 3F entries.

    trimesh's own properties (is_watertight, body_count, volume) build and cache F x 3 x 3 float arrays and a face
    adjacency graph: ~1.2 GB transient for a million faces. This is ~0.15 GB.
    """

    watertight: bool  # every edge is shared by exactly two faces
    winding_consistent: bool  # ... which traverse it in opposite directions
    bodies: int  # connected components over shared vertices
    volume: float  # signed, [unit^3]; positive for an outward-wound closed mesh


_VOLUME_CHUNK = 1 << 18  # faces per chunk of the signed-volume sum (bounds the float temporaries)


def mesh_topology(vertices: np.ndarray, faces: np.ndarray) -> MeshTopology:
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    faces = np.asarray(faces, dtype=np.int64)
    vertices = np.asarray(vertices, dtype=np.float64)
    n = max(len(vertices), 1)
    tail = faces.ravel()
    head = faces[:, [1, 2, 0]].ravel()
    key = np.minimum(tail, head) * n + np.maximum(tail, head)
    order = np.argsort(key)
    key = key[order]
    boundaries = np.flatnonzero(np.diff(key)) + 1
    counts = np.diff(np.concatenate([[0], boundaries, [len(key)]]))
    watertight = bool(len(counts) and np.all(counts == 2))
    # closed: the sorted edges come in pairs, which are consistently wound when they run opposite ways
    forward = (tail < head)[order]
    winding = bool(watertight and np.all(forward[0::2] != forward[1::2]))
    del key, order, boundaries, counts, forward
    used = np.unique(faces)
    graph = coo_matrix((np.ones(len(tail), np.int8), (tail, head)), shape=(len(vertices), len(vertices)))
    bodies = connected_components(graph, directed=False)[1][used]
    del graph, tail, head
    volume = 0.0
    for start in range(0, len(faces), _VOLUME_CHUNK):
        f = faces[start:start + _VOLUME_CHUNK]
        a, b, c = vertices[f[:, 0]], vertices[f[:, 1]], vertices[f[:, 2]]
        volume += float(np.einsum("ij,ij->", a, np.cross(b, c))) / 6.0
    return MeshTopology(watertight=watertight, winding_consistent=winding, bodies=len(np.unique(bodies)),
                        volume=volume)


def is_watertight(vertices: np.ndarray, faces: np.ndarray) -> bool:
    """Every edge shared by exactly two faces (trimesh's is_watertight, without its memory cost)."""
    return mesh_topology(vertices, faces).watertight


def _is_solid(mesh) -> bool:
    """Closed, consistently wound, positive volume."""
    t = mesh_topology(mesh.vertices, mesh.faces)
    return bool(t.watertight and t.winding_consistent and t.volume > 0.0)


def _holes_are_simple_loops(mesh) -> bool:
    """Whether the open edges form disjoint simple loops (every boundary vertex on exactly two open edges).

    Only then are the cycles trimesh's fill_holes finds the holes themselves; where holes touch, its cycle basis
    picks cycles across them and "fills" them with faces far from the missing surface.
    """
    from trimesh.grouping import group_rows

    open_edges = mesh.edges_sorted[group_rows(mesh.edges_sorted, require_count=1)]
    if len(open_edges) == 0:
        return False
    return bool(np.all(np.bincount(open_edges.ravel())[np.unique(open_edges)] == 2))


def _orient_outward(mesh) -> None:
    import trimesh

    trimesh.repair.fix_normals(mesh, multibody=True)


def _make_watertight(mesh, *, what: str):
    """(watertight trimesh.Trimesh, repair step name); see the module docstring for the order and the reasons."""
    import trimesh

    topology = mesh_topology(mesh.vertices, mesh.faces)
    if topology.watertight:
        # fix_normals walks a networkx graph of every face (gigabytes for a million faces): skip it where no face
        # can be wrong, one consistently wound body of positive volume
        if not (topology.winding_consistent and topology.bodies == 1 and topology.volume > 0.0):
            _orient_outward(mesh)
        if _is_solid(mesh):
            return mesh, "none"

    filled = mesh.copy()
    if _holes_are_simple_loops(filled):
        trimesh.repair.fill_holes(filled)
        _orient_outward(filled)
        if _is_solid(filled) and _manifold_from(filled.vertices, filled.faces, merge=False) is not None:
            return filled, "fill_holes"

    merged = _manifold_from(mesh.vertices, mesh.faces, merge=True)
    if merged is not None:
        result = _trimesh_from_manifold(merged)
        if _is_solid(result):
            return result, "manifold_merge"

    try:
        # voxelize the hole-filled mesh: the patches fill_holes made are part of the surface the flood must respect
        result = _voxel_remesh(np.asarray(filled.vertices), np.asarray(filled.faces))
        if _is_solid(result):
            return result, "voxel"
    except (MemoryError, RuntimeError, ValueError) as exc:  # fall through to the last resort
        log.warning("%s: voxel repair failed (%s)", what, _short_reason(exc))

    log.warning("%s: mesh could not be repaired faithfully; using its convex hull", what)
    hull = mesh.convex_hull
    _orient_outward(hull)
    return hull, "convex_hull"


def _manifold_from(vertices, faces, *, merge: bool):
    """A manifold3d.Manifold of the mesh, or None when manifold3d rejects it (not an oriented 2-manifold)."""
    import manifold3d

    mesh = manifold3d.Mesh64(
        vert_properties=np.ascontiguousarray(vertices, dtype=np.float64),
        tri_verts=np.ascontiguousarray(faces, dtype=np.uint64),
    )
    if merge:
        mesh.merge()
    try:
        result = manifold3d.Manifold(mesh)
    except Exception as exc:  # manifold3d >= 4 raises ManifoldError where 3.x returned a bad status()
        if type(exc).__name__ != "ManifoldError":
            raise
        return None
    if result.status() != manifold3d.Error.NoError or result.is_empty() or result.volume() <= 0.0:
        return None
    return result


def _trimesh_from_manifold(manifold):
    import trimesh

    out = manifold.to_mesh64()
    vertices = np.asarray(out.vert_properties, dtype=np.float64)[:, :3]
    faces = np.asarray(out.tri_verts, dtype=np.int64)
    # no merge_vertices: distinct vertices of a manifold may coincide where it touches itself
    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=False)
    mesh.remove_unreferenced_vertices()
    return mesh


def _surface_lattice(vertices: np.ndarray, faces: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Points covering every triangle with gaps below ``spacing``: (P, 3), about 2 * area / spacing**2 of them,
    and (P,) the index of the triangle each lies on.

    Each triangle is sampled on a grid aligned with its longest edge: columns across that edge, rows up to the
    triangle's outline. Unlike a barycentric lattice this costs area, not longest-edge squared, so slivers are cheap.
    """
    tri = vertices[faces]  # (F, 3, 3)
    edge_len = np.linalg.norm(tri[:, [1, 2, 0]] - tri, axis=2)  # edge i runs from corner i to corner i+1
    first = np.argmax(edge_len, axis=1)
    rows = np.arange(len(tri))
    a = tri[rows, first]
    b = tri[rows, (first + 1) % 3]
    c = tri[rows, (first + 2) % 3]
    length = edge_len[rows, first]
    along = (b - a) / length[:, None]
    foot = np.einsum("ij,ij->i", c - a, along)  # apex projection onto the longest edge, within [0, length]
    up_vec = c - a - foot[:, None] * along
    height = np.linalg.norm(up_vec, axis=1)
    up = up_vec / np.maximum(height, 1e-300)[:, None]

    n_x = np.ceil(length / spacing).astype(np.int64) + 1  # columns, both ends included
    n_y = np.ceil(height / spacing).astype(np.int64) + 1  # rows, both ends included
    counts = n_x * n_y
    tid = np.repeat(rows, counts)
    local = np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts, counts)
    i = local // n_y[tid]
    j = local % n_y[tid]
    x = length[tid] * i / (n_x[tid] - 1)
    # the outline over x: rises linearly to the apex at `foot`, then falls to b
    f, L = foot[tid], length[tid]
    rise = np.where(x <= f, x / np.maximum(f, 1e-300), (L - x) / np.maximum(L - f, 1e-300))
    y = height[tid] * np.clip(rise, 0.0, 1.0) * j / np.maximum(n_y[tid] - 1, 1)
    return a[tid] + x[:, None] * along[tid] + y[:, None] * up[tid], tid


def _face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F, 3) unit normals; zero for zero-area faces."""
    tri = vertices[faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    return n / np.maximum(np.linalg.norm(n, axis=1), 1e-300)[:, None]


def _on_open_edge(
    vertices: np.ndarray, faces: np.ndarray, points: np.ndarray, point_face: np.ndarray, tol: float
) -> np.ndarray:
    """(P,) bool: whether each point lies within ``tol`` of an open edge (one used by a single face) of its face."""
    edges = np.sort(np.stack([faces, np.roll(faces, -1, axis=1)], axis=2), axis=2)  # (F, 3, 2), edge i: i -> i+1
    _, inverse, counts = np.unique(edges.reshape(-1, 2), axis=0, return_inverse=True, return_counts=True)
    open_edge = (counts[inverse.ravel()] == 1).reshape(-1, 3)
    result = np.zeros(len(points), dtype=bool)
    for i in range(3):
        sel = np.nonzero(open_edge[point_face, i])[0]
        if len(sel) == 0:
            continue
        a = vertices[faces[point_face[sel], i]]
        b = vertices[faces[point_face[sel], (i + 1) % 3]]
        ab = b - a
        t = np.einsum("ij,ij->i", points[sel] - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
        t = np.clip(t, 0.0, 1.0)
        result[sel] |= np.linalg.norm(points[sel] - (a + ab * t[:, None]), axis=1) <= tol
    return result


def _voxel_remesh(vertices: np.ndarray, faces: np.ndarray):
    """Closed remesh of a broken mesh (step 4 of the module docstring); raises RuntimeError when it fails."""
    from scipy import ndimage
    from scipy.spatial import cKDTree

    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    pitch = float((hi - lo).max()) / _REPAIR_RESOLUTION
    offset, seal = _OFFSET_VOXELS * pitch, _SEAL_VOXELS * pitch
    pad = int(math.ceil(_SEAL_VOXELS)) + 3  # the border stays free space, so the flood can start there
    origin = lo - pad * pitch
    shape = tuple(int(n) for n in np.ceil((hi - lo) / pitch).astype(np.int64) + 2 * pad + 1)

    samples, sample_face = _surface_lattice(vertices, faces, pitch / 2.0)
    near = np.zeros(shape, dtype=bool)
    ijk = np.rint((samples - origin) / pitch).astype(np.int64)
    near[ijk[:, 0], ijk[:, 1], ijk[:, 2]] = True
    # distance to the surface: coarse everywhere (to the nearest grid point next to a sample: within 0.9 voxel),
    # exact (to the lattice) where it decides the flood's frontier
    dist = ndimage.distance_transform_edt(~near) * pitch
    shell_idx = np.nonzero(np.abs(dist - seal) <= pitch)
    tree = cKDTree(samples)
    # the upper bound matters: unbounded k-d tree queries far from a surface-like point cloud are very slow
    exact = tree.query(
        origin + np.stack(shell_idx, axis=1) * pitch, distance_upper_bound=seal + 2.0 * pitch, workers=-1
    )[0]
    dist[shell_idx] = np.where(np.isfinite(exact), exact, dist[shell_idx])

    # flood free space from the border, keeping `seal` away from the surface
    labels, _ = ndimage.label(dist > seal)
    border = np.concatenate(
        [labels[0].ravel(), labels[-1].ravel(), labels[:, 0].ravel(), labels[:, -1].ravel(),
         labels[:, :, 0].ravel(), labels[:, :, -1].ravel()]
    )
    outside = np.isin(labels, np.unique(border[border > 0]))
    if not outside.any():
        raise RuntimeError("voxel repair: no free space around the object")
    # Widen the flood back towards the surface (a morphological opening of free space): the solid is everything
    # farther than seal - offset from it. Over a surface the flood reached, its frontier lies seal to seal + ~1
    # voxel out, so this surface lies offset to offset + ~1 voxel out: a thin sheet becomes a layer at least
    # 2 * offset thick, gap-free on the grid. One term only, so no voids can open between two.
    field = ndimage.distance_transform_edt(~outside) * pitch - (seal - offset)  # positive inside

    vertices_out, faces_out = _marching_tetrahedra(field, origin, pitch)
    # Snap back onto the input, _KEEP_VOXELS short (thin sheets keep twice that): to the nearest input point, which
    # also sharpens the edges the flood rounded; but where that point is on the rim of a hole, along the rim
    # triangle's normal onto its plane instead, which flattens the seal cap into the surface around the hole.
    reach_out = seal - offset + 3.0 * pitch
    gap, nearest = tree.query(vertices_out, distance_upper_bound=reach_out, workers=-1)
    hit = np.isfinite(gap)
    gap, nearest = np.where(hit, gap, 0.0), np.where(hit, nearest, 0)
    keep = _KEEP_VOXELS * pitch
    weight = np.where(hit, np.clip((reach_out - gap) / pitch, 0.0, 1.0), 0.0)
    towards = (samples[nearest] - vertices_out) / np.maximum(gap, 1e-300)[:, None]
    step = towards * np.maximum(gap - keep, 0.0)[:, None]
    on_rim = _on_open_edge(vertices, faces, samples, sample_face, pitch / 2.0)[nearest]
    normals = _face_normals(vertices, faces)[sample_face[nearest[on_rim]]]
    height = np.einsum("ij,ij->i", vertices_out[on_rim] - samples[nearest[on_rim]], normals)
    step[on_rim] = -normals * (np.sign(height) * np.maximum(np.abs(height) - keep, 0.0))[:, None]
    vertices_out = vertices_out + step * weight[:, None]
    manifold = _manifold_from(vertices_out, faces_out, merge=False)
    if manifold is None:
        raise RuntimeError("voxel repair: the extracted surface is not a manifold")
    manifold = manifold.simplify(0.1 * pitch)  # marching tetrahedra make many slivers; keep within 0.1 voxel
    result = _trimesh_from_manifold(manifold)
    # snapping thin sheets back and simplifying can pinch off specks smaller than a voxel; real components have
    # positive volume (the solid is the complement of one connected, widened flood, so it has no voids)
    bodies = [b for b in result.split(only_watertight=False) if b.volume >= pitch**3]
    if not bodies:
        raise RuntimeError("voxel repair: nothing left")
    if len(bodies) < result.body_count:
        import trimesh

        result = trimesh.util.concatenate(bodies)
    return result


# Freudenthal (Kuhn) split of the cube into 6 tetrahedra around its 0-7 diagonal. It tiles the lattice
# consistently (neighbouring cubes split their shared face the same way), so the extracted surface is closed.
_CORNERS = np.array([[(k >> 0) & 1, (k >> 1) & 1, (k >> 2) & 1] for k in range(8)])  # corner k = x + 2y + 4z


def _parity(perm) -> int:
    return sum(1 for i in range(len(perm)) for j in range(i + 1, len(perm)) if perm[i] > perm[j]) % 2


def _kuhn_tets() -> np.ndarray:
    tets = []
    for perm in itertools.permutations(range(3)):
        corners, cur = [0], 0
        for axis in perm:
            cur |= 1 << axis
            corners.append(cur)
        p = _CORNERS[corners]
        if np.linalg.det(p[1:] - p[0]) < 0:  # make every tetrahedron positively oriented
            corners[2], corners[3] = corners[3], corners[2]
        tets.append(corners)
    return np.array(tets)


def _tet_cases() -> dict[int, list[tuple[tuple[int, int], ...]]]:
    """Inside-mask (bit i: vertex i inside) -> triangles as triples of tet edges, wound with normals pointing out.

    For a positively oriented tetrahedron (a, b, c, d) taken as an even permutation, the triangle on edges
    (ab, ac, ad) faces away from a; the quad between {a, b} and {c, d} is (ac, ad, bd, bc) facing towards c, d.
    """
    even = [p for p in itertools.permutations(range(4)) if _parity(p) == 0]
    cases = {}
    for mask in range(1, 15):
        inside = {i for i in range(4) if (mask >> i) & 1}
        if len(inside) == 1:
            a, b, c, d = next(p for p in even if p[0] in inside)
            cases[mask] = [((a, b), (a, c), (a, d))]
        elif len(inside) == 3:
            a, b, c, d = next(p for p in even if p[0] not in inside)
            cases[mask] = [((a, b), (a, d), (a, c))]
        else:
            a, b, c, d = next(p for p in even if set(p[:2]) == inside)
            cases[mask] = [((a, c), (a, d), (b, d)), ((a, c), (b, d), (b, c))]
    return cases


_TETS = _kuhn_tets()
_CASES = _tet_cases()


def _marching_tetrahedra(field: np.ndarray, origin: np.ndarray, pitch: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero level set of ``field`` (grid point (i, j, k) at origin + (i, j, k) * pitch; positive inside).

    Returns vertices (V, 3) float64 and faces (F, 3) int64, outward wound; vertices are shared per grid edge, so the
    surface is closed wherever the field's border is negative.
    """
    f = np.where(field == 0.0, 1e-12, field).astype(np.float64)  # no vertex exactly on the surface
    inside = f > 0.0
    nx, ny, nz = f.shape
    any_in = np.zeros((nx - 1, ny - 1, nz - 1), dtype=bool)
    all_in = np.ones_like(any_in)
    for dx, dy, dz in _CORNERS:
        s = inside[dx : nx - 1 + dx, dy : ny - 1 + dy, dz : nz - 1 + dz]
        any_in |= s
        all_in &= s
    ci, cj, ck = np.nonzero(any_in & ~all_in)
    if len(ci) == 0:
        raise RuntimeError("voxel repair: empty surface")
    base = (ci * ny + cj) * nz + ck
    corner_offset = (_CORNERS[:, 0] * ny + _CORNERS[:, 1]) * nz + _CORNERS[:, 2]
    tet_points = (base[:, None, None] + corner_offset[_TETS][None]).reshape(-1, 4)
    masks = inside.ravel()[tet_points] @ np.array([1, 2, 4, 8])

    edges = []  # (T, 3, 2) grid-point pairs, one row per triangle
    for mask, triangles in _CASES.items():
        sel = tet_points[masks == mask]
        if len(sel):
            for tri in triangles:
                edges.append(np.stack([sel[:, list(edge)] for edge in tri], axis=1))
    edges = np.concatenate(edges)
    n_points = f.size
    key = edges.min(axis=2) * n_points + edges.max(axis=2)
    unique, inverse = np.unique(key.ravel(), return_inverse=True)
    pa, pb = unique // n_points, unique % n_points
    fa, fb = f.ravel()[pa], f.ravel()[pb]
    t = (fa / (fa - fb))[:, None]

    def coords(p):
        return origin + np.stack([p // (ny * nz), (p // nz) % ny, p % nz], axis=1) * pitch

    xa, xb = coords(pa), coords(pb)
    return xa + (xb - xa) * t, inverse.reshape(-1, 3)


# ----------------------------------------------------------------------------------------------------------------
# convex decomposition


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

    try:
        coacd.set_log_level("error")  # CoACD logs every iteration at info level
    except Exception:  # older builds without the setter: noisy but harmless
        pass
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
    except Exception as exc:  # a truncated or foreign file: recompute and overwrite
        log.warning("ignoring unreadable CoACD cache %s (%s)", path, _short_reason(exc))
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
        log.warning("cannot write CoACD cache %s (%s)", path, _short_reason(exc))


# ----------------------------------------------------------------------------------------------------------------
# convex hull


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


# ----------------------------------------------------------------------------------------------------------------
# surface sampling


def sample_surface_points(obj: ObjectAsset, n: int, *, seed: int = 0, oversample: int = 10) -> np.ndarray:
    """(n, 3) float32 [m] surface points, spread out: farthest-point sampling of an area-uniform sample of n*oversample.

    Deterministic for a given seed. The first kept point is the first of the random sample.
    """
    import trimesh

    if isinstance(n, bool) or int(n) != n or int(n) < 1:
        raise InputError("n", f"the number of surface points must be a positive integer, got {n!r}")
    if isinstance(oversample, bool) or int(oversample) != oversample or int(oversample) < 1:
        raise InputError("oversample", f"must be a positive integer, got {oversample!r}")
    n, oversample = int(n), int(oversample)
    dense, _ = trimesh.sample.sample_surface(obj.trimesh, n * oversample, seed=seed)
    dense = np.asarray(dense, dtype=np.float64)
    return dense[farthest_point_order(dense, n)].astype(np.float32)

