"""Real-world mesh defects, built in code (trimesh and manifold3d), plus a few real object meshes shipped by
gymnasium-robotics (a dependency): the mesh corpus of tests/test_mesh_corpus.py and benchmarks/mesh_memory.py."""

from __future__ import annotations

import os

import numpy as np


def _box(extents=(1.0, 0.6, 0.4), at=(0.0, 0.0, 0.0)):
    import trimesh

    return trimesh.creation.box(extents=extents, transform=trimesh.transformations.translation_matrix(at))


def _save(mesh, path: str) -> str:
    mesh.export(path)
    return path


def open_shell(folder: str) -> str:
    """A sphere with a cap of faces cut away: a hole of ~15% of the diameter (a scan that missed a side)."""
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=3)
    keep = m.triangles_center[:, 2] < 0.95
    return _save(trimesh.Trimesh(m.vertices, m.faces[keep]), os.path.join(folder, "open_shell.obj"))


def open_bowl(folder: str) -> str:
    """A hemisphere without thickness: an open sheet with one big opening (a bowl exported as a surface)."""
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=3)
    keep = m.triangles_center[:, 2] < 0.0
    return _save(trimesh.Trimesh(m.vertices, m.faces[keep]), os.path.join(folder, "open_bowl.ply"))


def non_manifold_edges(folder: str) -> str:
    """Two boxes touching along one edge (that edge has four faces) plus a fin: a lone triangle on a box edge."""
    import trimesh

    a, b = _box((1, 1, 1)), _box((1, 1, 1), at=(1, 1, 0))
    fin = trimesh.Trimesh([[0.5, 0.5, 0.5], [0.5, -0.5, 0.5], [0.9, 0.0, 1.2]], [[0, 1, 2]])
    return _save(trimesh.util.concatenate([a, b, fin]), os.path.join(folder, "non_manifold.stl"))


def several_bodies(folder: str) -> str:
    """Three separate closed bodies (a set of blocks in one file)."""
    import trimesh

    m = trimesh.util.concatenate([_box((0.4, 0.4, 0.4), at=(x, 0, 0)) for x in (-0.6, 0.0, 0.6)])
    return _save(m, os.path.join(folder, "several_bodies.off"))


def internal_faces(folder: str) -> str:
    """A box with an internal wall dividing it (CAD exports of assemblies keep the faces between parts)."""
    import trimesh

    box = _box((1, 1, 1))
    wall = trimesh.Trimesh([[0, -0.5, -0.5], [0, 0.5, -0.5], [0, 0.5, 0.5], [0, -0.5, 0.5]], [[0, 1, 2], [0, 2, 3]])
    return _save(trimesh.util.concatenate([box, wall]), os.path.join(folder, "internal_faces.obj"))


def flipped_normals(folder: str) -> str:
    """A closed cylinder with every other face wound backwards."""
    import trimesh

    m = trimesh.creation.cylinder(radius=0.3, height=1.0, sections=32)
    faces = m.faces.copy()
    faces[::2] = faces[::2, ::-1]
    return _save(trimesh.Trimesh(m.vertices, faces, process=False), os.path.join(folder, "flipped_normals.obj"))


def inside_out(folder: str) -> str:
    """A closed box wound inside out (every normal pointing in)."""
    import trimesh

    m = _box()
    return _save(trimesh.Trimesh(m.vertices, m.faces[:, ::-1], process=False), os.path.join(folder, "inside_out.stl"))


def duplicate_vertices(folder: str) -> str:
    """A triangle soup: every face has its own three vertices (unmerged STL-style export), as an OBJ."""
    import trimesh

    m = trimesh.creation.capsule(height=0.8, radius=0.3)
    v = m.vertices[m.faces].reshape(-1, 3)
    f = np.arange(len(v)).reshape(-1, 3)
    return _save(trimesh.Trimesh(v, f, process=False), os.path.join(folder, "duplicate_vertices.obj"))


def slivers_and_tiny_parts(folder: str) -> str:
    """A box whose faces are fanned into long slivers, zero-area faces, and tiny floating specks beside it."""
    import trimesh

    centre = np.array([[0.0, 0.0, 0.2]])
    ring = np.stack([np.cos(t := np.linspace(0, 2 * np.pi, 400, endpoint=False)), np.sin(t), np.zeros_like(t)], 1)
    # a disc fanned from its centre into 400 slivers on top of a cylinder made of slivers
    top = ring * 0.3 + centre
    bottom = ring * 0.3 - centre
    v = np.concatenate([top, bottom, centre, -centre])
    n = len(ring)
    i = np.arange(n)
    j = (i + 1) % n
    faces = np.concatenate([
        np.stack([np.full(n, 2 * n), i, j], 1),  # top fan
        np.stack([np.full(n, 2 * n + 1), n + j, n + i], 1),  # bottom fan
        np.stack([i, n + i, j], 1), np.stack([j, n + i, n + j], 1),  # side slivers
        [[0, 0, 1]],  # a zero-area face
    ])
    body = trimesh.Trimesh(v, faces, process=False)
    specks = [_box((0.002, 0.002, 0.002), at=(0.35 + 0.01 * k, 0.0, 0.0)) for k in range(3)]
    return _save(trimesh.util.concatenate([body, *specks]), os.path.join(folder, "slivers_and_specks.ply"))


def millimetres(folder: str) -> str:
    """A mug-sized closed body in millimetres, offset far from the origin (a CAD export)."""
    import trimesh

    m = trimesh.creation.cylinder(radius=40.0, height=95.0, sections=48)
    m.apply_translation([1500.0, -300.0, 800.0])
    return _save(m, os.path.join(folder, "millimetres.stl"))


def anisotropic(folder: str) -> str:
    """Different units per axis (a file scaled in x only): a 1 x 0.001 x 0.001 needle."""
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=2)
    m.apply_scale([1.0, 0.001, 0.001])
    return _save(m, os.path.join(folder, "needle.obj"))


def large_sphere(folder: str, faces: int = 80_000, name: str = "large.ply") -> str:
    """A closed sphere of about ``faces`` triangles (a UV sphere, so any count can be asked for)."""
    import trimesh

    count = max(int(round(np.sqrt(faces / 4.0))), 3)  # a UV sphere of count x count has about 4 count^2 faces
    m = trimesh.creation.uv_sphere(radius=1.0, count=[count, count])
    return _save(m, os.path.join(folder, name))


def boolean_union(folder: str) -> str:
    """A manifold3d union of overlapping primitives (a handle on a cup-like body) exported as one closed mesh."""
    import manifold3d
    import trimesh

    body = manifold3d.Manifold.cylinder(1.0, 0.4, 0.4, 48)
    handle = manifold3d.Manifold.cube([0.5, 0.08, 0.6], True).translate([0.45, 0.0, 0.5])
    mesh = (body + handle).to_mesh()
    return _save(trimesh.Trimesh(np.asarray(mesh.vert_properties)[:, :3], np.asarray(mesh.tri_verts)),
                 os.path.join(folder, "union.glb"))


def point_cloud(folder: str) -> str:
    """A scan saved as points only (a PLY without faces): no surface to grasp, so it must be refused."""
    import trimesh

    points = trimesh.creation.icosphere(subdivisions=3).vertices
    return _save(trimesh.PointCloud(points), os.path.join(folder, "point_cloud.ply"))


BUILT = (open_shell, open_bowl, non_manifold_edges, several_bodies, internal_faces, flipped_normals, inside_out,
         duplicate_vertices, slivers_and_tiny_parts, millimetres, anisotropic, large_sphere, boolean_union)


def shipped_meshes() -> list[str]:
    """Real object meshes that gymnasium-robotics ships (its kitchen scene's kettle and knob, a hand part)."""
    import importlib.util

    # find_spec, not import: importing gymnasium_robotics prints a notice about its environments
    root = os.path.join(list(importlib.util.find_spec("gymnasium_robotics").submodule_search_locations)[0], "envs",
                        "assets")
    names = ("kitchen_franka/kitchen_assets/meshes/kettle.stl", "kitchen_franka/kitchen_assets/meshes/knob.stl",
             "kitchen_franka/kitchen_assets/meshes/hingehandle.stl", "stls/hand/knuckle.stl")
    return [os.path.join(root, n) for n in names]
