"""The voxel remesh: a closed surface for a mesh whose holes and cracks no exact repair closes (step 4 of
:mod:`dgn_warp.mesh_repair`).

On a grid of ``_REPAIR_RESOLUTION`` points across the longest side, free space is flooded from the border while
keeping ``_SEAL_VOXELS`` away from the input surface, so holes and cracks narrower than about twice that are sealed
while real openings (a cup's mouth) stay open; the flooded space is widened back to ``_OFFSET_VOXELS``, the boundary
extracted with marching tetrahedra (closed and manifold by construction), snapped back to ``_KEEP_VOXELS`` off the
input surface and validated and simplified by manifold3d.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from dgn_warp.mesh_topology import manifold_from, trimesh_from_manifold

# In voxels of the repair grid.
_REPAIR_RESOLUTION = 128  # grid points across the longest bounding-box side
_OFFSET_VOXELS = 0.9  # offset surface distance; >= sqrt(3)/2 so that a thin sheet stays a gap-free layer of voxels
_SEAL_VOXELS = 4.0  # free space narrower than about twice this is closed off (holes, cracks)
_KEEP_VOXELS = 0.2  # after snapping back, the surface stays this far out: thin sheets keep twice this thickness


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


def voxel_remesh(vertices: np.ndarray, faces: np.ndarray):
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
    manifold = manifold_from(vertices_out, faces_out, merge=False)
    if manifold is None:
        raise RuntimeError("voxel repair: the extracted surface is not a manifold")
    manifold = manifold.simplify(0.1 * pitch)  # marching tetrahedra make many slivers; keep within 0.1 voxel
    result = trimesh_from_manifold(manifold)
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
