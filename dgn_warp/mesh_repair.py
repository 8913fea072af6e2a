"""Mesh repair: make a cleaned, unit-radius mesh watertight, trying the most faithful repair first.

In order, the first that gives a closed, consistently oriented, positive-volume mesh wins:

1. the cleaned mesh as it is (outward orientation fixed with trimesh's ``fix_normals``) when it is watertight;
2. trimesh's ``fill_holes`` + ``fix_normals``, only when the holes are separate simple loops: closes triangle and
   quad holes exactly with the input's own vertices (where holes touch, its cycle search patches across them);
3. manifold3d: merge vertices along open edges within manifold3d's tolerance and build a ``Manifold``; this
   closes cracks from vertices split a little apart (seams of exported files);
4. a voxel remesh (:mod:`dgn_warp.voxel_remesh`), in the spirit of the reference's ManifoldPlus (flood the outside,
   keep what it cannot reach): on a grid of ``_REPAIR_RESOLUTION`` points across the longest side, free space is
   flooded from the border while keeping ``_SEAL_VOXELS`` away from the input surface, so holes and cracks narrower
   than about twice that (~6 % of the object's size) are sealed while real openings (a cup's mouth) stay open. The
   flooded space is widened back to ``_OFFSET_VOXELS`` from the surface (a morphological opening: concave corners
   are rounded, an open sheet becomes a closed shell), the boundary is extracted with marching tetrahedra (closed
   and manifold by construction), its vertices are snapped back to ``_KEEP_VOXELS`` off the input surface (onto the
   rim's plane over sealed holes), and manifold3d validates and simplifies it. Enclosed voids and internal faces are
   filled. Measured: the result lies ~0.3 voxel (~0.25 % of the size) outside the input on average, under 1.5 voxels
   everywhere; it takes a few seconds. Why not trimesh's ``voxelized().fill().marching_cubes``: marching cubes needs
   scikit-image (not a dependency), the surface is quantized to whole voxels and the fill leaks through any hole
   wider than a voxel; why not fan-filling every hole: fans over non-convex holes self-intersect;
5. the convex hull, as the last resort (always closed, but it loses every concavity; a warning is logged).
"""

from __future__ import annotations

import logging

import numpy as np

from dgn_warp.errors import short_reason
from dgn_warp.mesh_topology import is_solid, manifold_from, mesh_topology, trimesh_from_manifold
from dgn_warp.voxel_remesh import voxel_remesh

log = logging.getLogger(__name__)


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


def orient_outward(mesh) -> None:
    import trimesh

    trimesh.repair.fix_normals(mesh, multibody=True)


def make_watertight(mesh, *, what: str):
    """(watertight trimesh.Trimesh, repair step name); see the module docstring for the order and the reasons."""
    import trimesh

    topology = mesh_topology(mesh.vertices, mesh.faces)
    if topology.watertight:
        # fix_normals walks a networkx graph of every face (gigabytes for a million faces): skip it where no face
        # can be wrong, one consistently wound body of positive volume
        if not (topology.winding_consistent and topology.bodies == 1 and topology.volume > 0.0):
            orient_outward(mesh)
        if is_solid(mesh):
            return mesh, "none"

    filled = mesh.copy()
    if _holes_are_simple_loops(filled):
        trimesh.repair.fill_holes(filled)
        orient_outward(filled)
        if is_solid(filled) and manifold_from(filled.vertices, filled.faces, merge=False) is not None:
            return filled, "fill_holes"

    merged = manifold_from(mesh.vertices, mesh.faces, merge=True)
    if merged is not None:
        result = trimesh_from_manifold(merged)
        if is_solid(result):
            return result, "manifold_merge"

    try:
        # voxelize the hole-filled mesh: the patches fill_holes made are part of the surface the flood must respect
        result = voxel_remesh(np.asarray(filled.vertices), np.asarray(filled.faces))
        if is_solid(result):
            return result, "voxel"
    except (MemoryError, RuntimeError, ValueError) as exc:  # fall through to the last resort
        log.warning("%s: voxel repair failed (%s)", what, short_reason(exc))

    log.warning("%s: mesh could not be repaired faithfully; using its convex hull", what)
    hull = mesh.convex_hull
    orient_outward(hull)
    return hull, "convex_hull"
