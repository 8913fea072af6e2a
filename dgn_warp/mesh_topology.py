"""What a mesh is, topologically: closed, consistently wound, one body, its volume, and whether manifold3d takes it.

Computed from the face array alone with a few integer arrays, where trimesh's own properties (``is_watertight``,
``body_count``, ``volume``) build and cache float arrays and a face adjacency graph that cost gigabytes on a
million faces. The object layer's checks and every repair step (:mod:`dgn_warp.mesh_repair`) decide on these.
"""

from __future__ import annotations

import dataclasses

import numpy as np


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


def is_solid(mesh) -> bool:
    """Closed, consistently wound, positive volume."""
    t = mesh_topology(mesh.vertices, mesh.faces)
    return bool(t.watertight and t.winding_consistent and t.volume > 0.0)


def manifold_from(vertices, faces, *, merge: bool):
    """A manifold3d.Manifold of the mesh, or None when manifold3d rejects it (not an oriented 2-manifold)."""
    import manifold3d

    mesh = manifold3d.Mesh64(
        vert_properties=np.ascontiguousarray(vertices, dtype=np.float64),
        tri_verts=np.ascontiguousarray(faces, dtype=np.uint64),
    )
    if merge:
        mesh.merge()
    # manifold3d >= 4 raises ManifoldError where 3.x returned a bad status() (and has no such class: catch nothing)
    try:
        result = manifold3d.Manifold(mesh)
    except getattr(manifold3d, "ManifoldError", ()):
        return None
    if result.status() != manifold3d.Error.NoError or result.is_empty() or result.volume() <= 0.0:
        return None
    return result


def trimesh_from_manifold(manifold):
    import trimesh

    out = manifold.to_mesh64()
    vertices = np.asarray(out.vert_properties, dtype=np.float64)[:, :3]
    faces = np.asarray(out.tri_verts, dtype=np.int64)
    # no merge_vertices: distinct vertices of a manifold may coincide where it touches itself
    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=False)
    mesh.remove_unreferenced_vertices()
    return mesh
