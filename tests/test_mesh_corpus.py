"""The mesh corpus (tests/mesh_corpus.py): every real-world defect either synthesizes grasps, end to end through
the CLI, or is refused with one line that names the file, what is wrong and what to do."""

from __future__ import annotations

import os

import numpy as np
import pytest

import mesh_corpus
from dgn_warp.cli import main

SYNTHESIZES = [b.__name__ for b in mesh_corpus.BUILT] + [os.path.basename(p) for p in mesh_corpus.shipped_meshes()]
# mesh -> what the one error line must say
REFUSED = {"point_cloud": "no triangles"}


def _mesh_path(name: str, folder: str) -> str:
    for build in (*mesh_corpus.BUILT, mesh_corpus.point_cloud):
        if build.__name__ == name:
            return build(folder)
    return next(p for p in mesh_corpus.shipped_meshes() if os.path.basename(p) == name)


@pytest.mark.parametrize("name", SYNTHESIZES)
def test_mesh_synthesizes_grasps(name, tmp_path, capfd):
    from dgn_warp.stages import read_grasp_stage

    mesh = _mesh_path(name, str(tmp_path))
    out = tmp_path / "grasps.usda"
    rc = main(["synth", "--object", mesh, "--num", "2", "--steps", "5", "--scale", "0.08", "--out", str(out),
               "--quiet"])
    err = capfd.readouterr().err
    assert rc == 0, err
    assert "Traceback" not in err
    stage = read_grasp_stage(str(out))
    grasps = stage.grasps
    assert len(grasps) == 2
    assert np.all(np.isfinite(grasps.energy)) and np.all(np.isfinite(grasps.root_position))
    # normalized as promised whatever the file's units: the farthest vertex lies --scale from the origin
    assert np.linalg.norm(stage.obj.vertices, axis=1).max() == pytest.approx(0.08, rel=1e-5)


@pytest.mark.parametrize("name", sorted(REFUSED))
def test_mesh_is_refused_with_one_line(name, tmp_path, capfd):
    mesh = _mesh_path(name, str(tmp_path))
    out = tmp_path / "grasps.usda"
    rc = main(["synth", "--object", mesh, "--num", "2", "--steps", "5", "--out", str(out), "--quiet"])
    lines = [ln for ln in capfd.readouterr().err.splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1, lines
    assert os.path.basename(mesh) in lines[0] and REFUSED[name] in lines[0]
    assert not out.exists()


@pytest.mark.parametrize("build", mesh_corpus.BUILT, ids=lambda b: b.__name__)
def test_cheap_topology_agrees_with_trimesh(build, tmp_path):
    """load_object decides its repair on mesh_topology (a fraction of trimesh's memory); it must agree."""
    import trimesh

    from dgn_warp.mesh_topology import mesh_topology

    mesh = trimesh.load(build(str(tmp_path)), force="mesh", process=False)
    mesh.merge_vertices()  # as load_object's cleaning does: files store unmerged seams
    t = mesh_topology(mesh.vertices, mesh.faces)
    assert t.watertight == mesh.is_watertight
    assert t.winding_consistent == (mesh.is_watertight and mesh.is_winding_consistent)
    if t.watertight:  # an open mesh's volume depends on the reference point each library picks
        assert t.volume == pytest.approx(mesh.volume, rel=1e-9, abs=1e-12)
    assert t.bodies >= 1


@pytest.mark.parametrize("source", ["mug", "bottle", "plate", "box", "cylinder", "sphere", "several_bodies",
                                    "duplicate_vertices", "millimetres", "boolean_union"])
def test_cheap_convex_hull_is_trimeshs_hull(source, tmp_path):
    """Initialization samples palm anchors on convex_hull_mesh; it must be trimesh's hull, face for face."""
    import trimesh

    from dgn_warp.convex_parts import convex_hull_mesh
    from dgn_warp.objects import load_object

    if source not in ("mug", "bottle", "plate", "box", "cylinder", "sphere"):
        source = _mesh_path(source, str(tmp_path))
    obj = load_object(source)
    ours, theirs = convex_hull_mesh(obj.vertices), trimesh.Trimesh(obj.vertices, obj.faces, process=False).convex_hull
    np.testing.assert_array_equal(ours.faces, theirs.faces)
    np.testing.assert_allclose(ours.vertices, theirs.vertices)
    np.testing.assert_allclose(ours.face_normals, theirs.face_normals, atol=1e-12)
    assert ours.is_watertight and ours.is_winding_consistent and ours.volume > 0
