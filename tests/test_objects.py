"""The object layer: built-ins, file formats, user errors, repair, CoACD cache, surface sampling."""

from __future__ import annotations

import os

import numpy as np
import pytest
import trimesh

from dgn_warp.errors import InputError
from dgn_warp.convex_parts import convex_decomposition
from dgn_warp.objects import ObjectAsset, builtin_objects, load_object
from dgn_warp.sampling import sample_surface_points

FORMATS = ("obj", "stl", "ply", "off", "glb")


def _max_norm(obj: ObjectAsset) -> float:
    return float(np.linalg.norm(obj.vertices, axis=1).max())


def _open_box(n_removed: int) -> trimesh.Trimesh:
    box = trimesh.creation.box(extents=(1.0, 0.8, 0.6))
    return trimesh.Trimesh(box.vertices, box.faces[n_removed:], process=False)


# ---------------------------------------------------------------------------------------------------- built-ins


def test_builtin_names():
    names = builtin_objects()
    assert {"mug", "bottle", "plate", "box", "sphere"} <= set(names)
    assert names == sorted(names)


@pytest.mark.parametrize("name", builtin_objects())
def test_builtin_loads_watertight_and_normalized(name):
    obj = load_object(name)
    assert obj.name == name and obj.source == name
    assert obj.vertices.dtype == np.float64 and obj.vertices.shape[1] == 3
    assert obj.faces.dtype == np.int32 and obj.faces.shape[1] == 3
    mesh = obj.trimesh
    assert isinstance(mesh, trimesh.Trimesh) and len(mesh.vertices) == len(obj.vertices)
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0
    assert obj.was_watertight and obj.repair == "none"
    assert _max_norm(obj) == pytest.approx(0.1, abs=1e-6)
    centre = 0.5 * (obj.vertices.min(axis=0) + obj.vertices.max(axis=0))
    np.testing.assert_allclose(centre, 0.0, atol=1e-9)
    assert len(obj.content_hash) == 64
    # deterministic geometry: the hash keys caches
    assert load_object(name).content_hash == obj.content_hash
    with pytest.raises(ValueError):
        obj.vertices[0, 0] = 1.0  # read-only, so the hash stays valid


def test_scale_and_hash():
    small = load_object("mug", scale=0.06)
    default = load_object("mug")
    assert _max_norm(small) == pytest.approx(0.06, abs=1e-6)
    assert small.scale == 0.06 and small.content_hash != default.content_hash
    np.testing.assert_allclose(small.vertices, default.vertices * 0.6, atol=1e-12)


def test_plate_is_graspably_thin():
    plate = load_object("plate")
    extents = np.sort(plate.trimesh.extents)
    assert 0.003 <= extents[0] <= 0.015  # a few mm to 1.5 cm thick
    assert extents[2] > 0.15


def test_mug_is_hollow_with_a_handle():
    mug = load_object("mug").trimesh
    assert mug.volume < 0.5 * mug.convex_hull.volume  # the cavity
    assert mug.euler_number == 0  # genus 1: the handle's hole


# -------------------------------------------------------------------------------------------------- file formats


@pytest.mark.parametrize("fmt", FORMATS)
def test_format_round_trip(tmp_path, fmt):
    ref = load_object("bottle")
    path = tmp_path / f"bottle.{fmt}"
    ref.trimesh.export(str(path))
    got = load_object(str(path))
    assert got.name == f"bottle.{fmt}" and got.source == str(path)
    assert got.was_watertight and got.repair == "none"
    assert len(got.vertices) == len(ref.vertices) and len(got.faces) == len(ref.faces)
    assert got.trimesh.volume == pytest.approx(ref.trimesh.volume, rel=1e-4)
    assert _max_norm(got) == pytest.approx(0.1, abs=1e-6)


def test_glb_scene_with_several_meshes_is_concatenated(tmp_path):
    scene = trimesh.Scene()
    scene.add_geometry(trimesh.creation.box(extents=(1, 1, 1)), node_name="a")
    shifted = trimesh.transformations.translation_matrix((3, 0, 0))
    scene.add_geometry(trimesh.creation.box(extents=(1, 1, 1)), node_name="b", transform=shifted)
    path = tmp_path / "two.glb"
    scene.export(str(path))
    obj = load_object(str(path))
    assert len(obj.vertices) == 16 and obj.trimesh.body_count == 2
    assert obj.trimesh.extents[0] / obj.trimesh.extents[1] == pytest.approx(4.0, rel=1e-6)


# ---------------------------------------------------------------------------------------------------- user errors


def _write(path, data: bytes | str) -> str:
    mode = "wb" if isinstance(data, bytes) else "w"
    with open(path, mode) as fh:
        fh.write(data)
    return str(path)


BROKEN = {
    "empty.obj": ("", "empty mesh"),
    "empty.stl": (b"", "empty mesh"),
    "garbage.stl": (bytes(range(256)) * 3, "truncated or corrupt binary STL"),
    "garbage.glb": (b"\x00\x01garbage" * 40, "cannot read mesh"),
    "garbage.ply": (b"\x00\x01garbage" * 40, "cannot read mesh"),
    "nan.obj": ("v 0 0 0\nv 1 0 0\nv nan 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n", "NaN or infinite"),
    "inf.obj": ("v 0 0 0\nv 1 0 0\nv 0 inf 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n", "NaN or infinite"),
    "collinear.obj": ("v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n", "degenerate mesh"),
    "degenerate.obj": ("v 0 0 0\nv 1 1 1\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 1 4\nf 5 5 5\n", "degenerate mesh"),
    "flat.obj": ("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 4 3\n", "degenerate mesh"),
    "points.obj": ("v 0 0 0\nv 1 0 0\nv 0 1 0\n", "no triangles, only 3 points"),
    "badindex.obj": ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", "cannot read mesh"),
    "cloud.xyz": ("0 0 0\n1 0 0\n", "unknown mesh format"),
}


@pytest.mark.parametrize("filename", sorted(BROKEN))
def test_broken_files_raise_input_error(tmp_path, filename):
    data, reason = BROKEN[filename]
    path = _write(tmp_path / filename, data)
    with pytest.raises(InputError) as info:
        load_object(path)
    message = str(info.value)
    assert filename in message and reason in message, message
    assert "\n" not in message
    if filename.endswith(".xyz"):
        assert all(ext in message for ext in (".obj", ".stl", ".ply", ".off", ".glb"))


def test_missing_file_and_directory(tmp_path):
    with pytest.raises(InputError, match="nope.obj: no such file"):
        load_object(str(tmp_path / "nope.obj"))
    with pytest.raises(InputError, match="built-in"):
        load_object("teapot")  # neither a file nor a built-in: the message lists the built-ins
    with pytest.raises(InputError, match="directory"):
        load_object(str(tmp_path))


@pytest.mark.parametrize("scale", [0.0, -0.1, float("nan"), float("inf"), "big", True])
def test_bad_scale(scale):
    with pytest.raises(InputError, match="--scale"):
        load_object("box", scale=scale)


# ------------------------------------------------------------------------------------------------------- repair


@pytest.mark.parametrize("n_removed", [1, 2])  # one triangle, one whole side
def test_open_box_is_repaired_exactly(tmp_path, n_removed):
    path = tmp_path / "open_box.obj"
    _open_box(n_removed).export(str(path))
    obj = load_object(str(path))
    mesh = obj.trimesh
    assert not obj.was_watertight and obj.repair == "fill_holes"
    assert mesh.is_watertight and mesh.is_winding_consistent
    box = trimesh.creation.box(extents=(1.0, 0.8, 0.6))
    expected = box.volume * (0.1 / np.linalg.norm(box.extents / 2)) ** 3  # normalized: half-diagonal -> 0.1 m
    assert mesh.volume == pytest.approx(expected, rel=1e-9)


def test_inside_out_mesh_is_turned_outward(tmp_path):
    box = trimesh.creation.box(extents=(1.0, 0.8, 0.6))
    path = tmp_path / "inverted.off"
    trimesh.Trimesh(box.vertices, box.faces[:, ::-1], process=False).export(str(path))
    obj = load_object(path)  # a pathlib.Path works too
    assert obj.was_watertight and obj.repair == "none" and obj.trimesh.volume > 0


def test_open_box_kept_open_without_repair(tmp_path):
    path = tmp_path / "open_box.stl"
    _open_box(2).export(str(path))
    obj = load_object(str(path), make_watertight=False)
    assert not obj.was_watertight and obj.repair == "none" and not obj.trimesh.is_watertight


def test_touching_holes_are_repaired_by_voxel_remesh(tmp_path):
    sphere = trimesh.creation.icosphere(subdivisions=4)
    # every fifth face gone: holes that touch each other, which fill_holes would patch across wrongly
    faces = np.delete(sphere.faces, np.arange(0, len(sphere.faces), 5), axis=0)
    path = tmp_path / "holey_sphere.ply"
    trimesh.Trimesh(sphere.vertices, faces, process=False).export(str(path))
    obj = load_object(str(path))
    mesh = obj.trimesh
    assert not obj.was_watertight and obj.repair == "voxel"
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.body_count == 1
    assert _max_norm(obj) == pytest.approx(0.1, abs=1e-6)
    ref = load_object("sphere").trimesh
    assert mesh.volume == pytest.approx(ref.volume, rel=0.03)
    _, dist, _ = trimesh.proximity.closest_point(ref, mesh.vertices[::10])
    assert np.median(dist) < 0.0005 and dist.max() < 0.003  # [m], on a 0.1 m radius


def test_real_opening_stays_open_as_a_thin_closed_shell(tmp_path):
    sphere = trimesh.creation.icosphere(subdivisions=3)
    keep = sphere.triangles_center[:, 2] < 0.8  # a bowl: the opening is far wider than a crack
    path = tmp_path / "bowl.ply"
    trimesh.Trimesh(sphere.vertices, sphere.faces[keep], process=False).export(str(path))
    obj = load_object(str(path))
    mesh = obj.trimesh
    assert obj.repair == "voxel" and mesh.is_watertight and mesh.is_winding_consistent and mesh.body_count == 1
    assert 0.0 < mesh.volume < 0.05 * load_object("sphere").trimesh.volume


def test_internal_wall_is_repaired(tmp_path):
    # two boxes sharing a face: the shared square is an internal wall, its edges are non-manifold
    a = trimesh.creation.box(extents=(1, 1, 1))
    b = a.copy()
    b.apply_translation((1, 0, 0))
    path = tmp_path / "two_cells.stl"
    trimesh.util.concatenate([a, b]).export(str(path))
    obj = load_object(str(path))
    mesh = obj.trimesh
    assert not obj.was_watertight and obj.repair in ("manifold_merge", "voxel")
    assert mesh.is_watertight and mesh.is_winding_consistent
    expected = 2.0 * (0.1 / np.linalg.norm((1.0, 0.5, 0.5))) ** 3
    assert mesh.volume == pytest.approx(expected, rel=0.03)


# ---------------------------------------------------------------------------------------------------- CoACD cache


def test_convex_decomposition_and_cache(tmp_path, monkeypatch):
    import coacd

    obj = load_object("bottle")
    parts = convex_decomposition(obj, threshold=0.08, max_parts=8, cache_dir=str(tmp_path))
    files = os.listdir(tmp_path)
    assert len(files) == 1 and files[0].startswith(obj.content_hash) and files[0].endswith(".npz")
    assert 1 <= len(parts) <= 8
    surface = obj.trimesh
    lo, hi = surface.bounds
    for v, f in parts:
        assert v.dtype == np.float64 and f.dtype == np.int32
        part = trimesh.Trimesh(v, f, process=False)
        assert part.is_watertight and part.is_convex and part.volume > 0
        assert np.all(v >= lo - 2e-3) and np.all(v <= hi + 2e-3)
        _, dist, _ = trimesh.proximity.closest_point(surface, v)
        assert dist.max() < 0.005  # [m]: hull vertices sit on or near the object's surface
    total = sum(trimesh.Trimesh(v, f, process=False).volume for v, f in parts)
    assert total == pytest.approx(surface.volume, rel=0.2)

    def boom(*args, **kwargs):
        raise AssertionError("cache miss: CoACD ran again")

    monkeypatch.setattr(coacd, "run_coacd", boom)
    again = convex_decomposition(obj, threshold=0.08, max_parts=8, cache_dir=str(tmp_path))
    assert len(again) == len(parts)
    for (v1, f1), (v2, f2) in zip(parts, again):
        np.testing.assert_array_equal(v1, v2)
        np.testing.assert_array_equal(f1, f2)
    # other settings are another cache entry
    with pytest.raises(AssertionError, match="cache miss"):
        convex_decomposition(obj, threshold=0.2, max_parts=8, cache_dir=str(tmp_path))


def test_convex_decomposition_default_cache_dir_and_corrupt_file(tmp_path, monkeypatch):
    monkeypatch.setenv("DGN_WARP_CACHE", str(tmp_path))
    obj = load_object("box")
    parts = convex_decomposition(obj, threshold=0.3, max_parts=2)
    folder = tmp_path / "coacd"
    (entry,) = os.listdir(folder)
    assert len(parts) == 1
    (folder / entry).write_bytes(b"truncated")  # a broken cache file is recomputed and replaced
    again = convex_decomposition(obj, threshold=0.3, max_parts=2)
    np.testing.assert_array_equal(again[0][0], parts[0][0])
    assert np.load(folder / entry)["vertices"].shape == parts[0][0].shape
    assert not [name for name in os.listdir(folder) if name.startswith(".tmp")]


def test_convex_decomposition_bad_arguments():
    obj = load_object("box")
    with pytest.raises(InputError):
        convex_decomposition(obj, threshold=0.0)
    with pytest.raises(InputError):
        convex_decomposition(obj, max_parts=0)


# ---------------------------------------------------------------------------------------------- surface sampling


def test_sample_surface_points():
    obj = load_object("mug")
    pts = sample_surface_points(obj, 256, seed=3)
    assert pts.shape == (256, 3) and pts.dtype == np.float32
    np.testing.assert_array_equal(pts, sample_surface_points(obj, 256, seed=3))
    assert not np.array_equal(pts, sample_surface_points(obj, 256, seed=4))
    _, dist, _ = trimesh.proximity.closest_point(obj.trimesh, pts.astype(np.float64))
    assert dist.max() < 1e-6
    # farthest-point sampling spreads points out: the closest pair is far apart compared with a random subset
    def min_gap(p):
        d = np.linalg.norm(p[:, None] - p[None], axis=2)
        return d[np.triu_indices(len(p), 1)].min()

    random_subset, _ = trimesh.sample.sample_surface(obj.trimesh, 256, seed=3)
    assert min_gap(pts) > 3 * min_gap(random_subset)
    with pytest.raises(InputError):
        sample_surface_points(obj, 0)
