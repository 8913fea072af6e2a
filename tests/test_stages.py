"""The USD grasp stage: round trip, contract checks, viewer transforms, atomic writes, validation updates."""

from __future__ import annotations

import dataclasses
import os

import numpy as np
import pytest

from dgn_warp.errors import InputError
from dgn_warp.energy_terms import ENERGY_TERMS
from dgn_warp.grasps import GraspSet
from dgn_warp.stages import check_grasp_stage, read_grasp_stage, write_grasp_stage, write_validation



N = 7


@pytest.fixture(scope="module")
def hand():
    from dgn_warp.hands import load_hand

    return load_hand("shadow")


def random_grasps(hand, n=N, seed=0) -> GraspSet:
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    f32 = lambda a: np.asarray(a, dtype=np.float32)  # noqa: E731
    disp = f32(rng.random(n) * 0.01)
    disp[[1, 4]] = np.nan  # not validated
    return GraspSet(
        hand="shadow", joint_names=hand.joint_names,
        root_position=f32(rng.normal(size=(n, 3)) * 0.1), root_orientation=f32(q),
        joint_positions=f32(rng.uniform(hand.joint_lower, hand.joint_upper, size=(n, hand.num_joints))),
        energy=f32(rng.random(n)), terms={t: f32(rng.random(n)) for t in ENERGY_TERMS},
        passed_filter=np.arange(n) % 3 != 0,
        sim_success=rng.random(n) < 0.5, sim_success_strict=np.zeros(n, bool),
        object_displacement=disp, object_rotation=f32(np.where(np.isnan(disp), np.nan, rng.random(n) * 10)),
        max_penetration=f32(np.full(n, np.nan)), q1=f32(rng.random(n)),
        contact_distance_max=f32(rng.random(n) * 1e-3),
        closure_q1=f32(np.where(np.arange(n) % 3 != 0, rng.random(n) * 0.1, np.nan)))


def box_mesh():
    import trimesh

    m = trimesh.creation.box((0.1, 0.05, 0.08))
    return np.asarray(m.vertices, np.float32), np.asarray(m.faces, np.int32)


def box_object():
    from dgn_warp.objects import object_from_arrays

    v, f = box_mesh()
    return object_from_arrays(v, f, scale=0.08, source="box.obj")


def write(path, grasps, hand, **kw):
    return write_grasp_stage(str(path), grasps, hand=hand, obj=box_object(), **kw)


def assert_same(a: GraspSet, b: GraspSet):
    assert a.hand == b.hand and tuple(a.joint_names) == tuple(b.joint_names)
    for f in dataclasses.fields(GraspSet):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if f.name == "terms":
            assert set(x) == set(y)
            for k in x:
                assert x[k].dtype == y[k].dtype
                np.testing.assert_array_equal(x[k], y[k])
        elif isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and x.shape == y.shape, f.name
            np.testing.assert_array_equal(x, y, err_msg=f.name)  # NaN == NaN here: exact float32 round trip


@pytest.mark.parametrize("ext", ["usda", "usdc", "usd"])
def test_round_trip(tmp_path, hand, ext):
    g = random_grasps(hand)
    path = write(tmp_path / f"g.{ext}", g, hand)
    assert path == os.path.abspath(tmp_path / f"g.{ext}")
    with open(path, "rb") as fh:
        magic = fh.read(8)
    assert (magic == b"PXR-USDC") == (ext != "usda")
    stage = read_grasp_stage(path)
    assert_same(g, stage.grasps)
    v, f = box_mesh()
    obj = stage.obj
    np.testing.assert_array_equal(obj.vertices, v)  # float32 on disk, widened without change
    np.testing.assert_array_equal(obj.faces, f)
    assert obj.vertices.dtype == np.float64 and obj.faces.dtype == np.int32 and not obj.vertices.flags.writeable
    assert obj.scale == pytest.approx(0.08) and obj.source == "box.obj" and obj.name == "box.obj"
    assert obj.was_watertight
    assert stage.validation_protocol is None
    assert check_grasp_stage(path) == []
    assert oct(os.stat(path).st_mode & 0o077) != "0o0"  # not the temp file's private 0600


def test_stage_metadata_and_layout(tmp_path, hand):
    from pxr import Usd, UsdGeom

    path = write(tmp_path / "g.usda", random_grasps(hand), hand)
    stage = Usd.Stage.Open(path)
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert stage.GetDefaultPrim().GetPath() == "/World"
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0, N - 1)
    assert stage.GetPrimAtPath("/World/Object").IsA(UsdGeom.Mesh)
    links = [p for p in stage.GetPrimAtPath("/World/Hand").GetChildren()]
    assert [p.GetAttribute("dgn:linkName").Get() for p in links] == list(hand.link_names)
    meshes = [m for p in links for m in p.GetChildren() if m.IsA(UsdGeom.Mesh)]
    assert len(meshes) == len(hand.visuals)
    assert all(UsdGeom.Mesh(m).GetDisplayColorAttr().Get() for m in meshes)
    assert UsdGeom.Mesh(stage.GetPrimAtPath("/World/Object")).GetDisplayColorAttr().Get()


def test_link_xforms_follow_fk(tmp_path, hand):
    from pxr import Usd, UsdGeom

    from dgn_warp.hands.kinematics import link_transforms, quat_to_matrix

    g = random_grasps(hand)
    stage = Usd.Stage.Open(write(tmp_path / "g.usdc", g, hand))
    prims = {p.GetAttribute("dgn:linkName").Get(): p for p in stage.GetPrimAtPath("/World/Hand").GetChildren()}
    vis = hand.visuals[5]
    mesh_prim = [m for m in prims[hand.link_names[vis.link]].GetChildren()][0]
    local = np.asarray(UsdGeom.Mesh(mesh_prim).GetPointsAttr().Get())
    for i in range(N):
        q = np.asarray(g.root_orientation[i], np.float64)
        R, p = link_transforms(hand, g.joint_positions[i].astype(np.float64),
                               quat_to_matrix(q[[1, 2, 3, 0]] / np.linalg.norm(q)), g.root_position[i])
        for li, name in enumerate(hand.link_names):
            M = np.array(UsdGeom.Xformable(prims[name]).ComputeLocalToWorldTransform(Usd.TimeCode(i)))
            np.testing.assert_allclose(M[3, :3], p[li], atol=1e-5)
            np.testing.assert_allclose(M[:3, :3].T, R[li], atol=1e-5)
        # A visual vertex lands where the FK puts it.
        M = np.array(UsdGeom.Xformable(mesh_prim).ComputeLocalToWorldTransform(Usd.TimeCode(i)))
        world = local @ M[:3, :3] + M[3, :3]
        np.testing.assert_allclose(world, vis.vertices @ R[vis.link].T + p[vis.link], atol=1e-5)
    # The default (non-time-sampled) transform shows grasp 0.
    M0 = np.array(UsdGeom.Xformable(prims[hand.link_names[4]]).ComputeLocalToWorldTransform(Usd.TimeCode.Default()))
    M1 = np.array(UsdGeom.Xformable(prims[hand.link_names[4]]).ComputeLocalToWorldTransform(Usd.TimeCode(0)))
    np.testing.assert_allclose(M0, M1, atol=1e-12)


def test_keep_passed(tmp_path, hand):
    g = random_grasps(hand)
    back = read_grasp_stage(write(tmp_path / "p.usda", g, hand, keep="passed")).grasps
    assert len(back) == int(g.passed_filter.sum())
    assert_same(g.subset(g.passed_filter), back)
    assert check_grasp_stage(str(tmp_path / "p.usda")) == []
    with pytest.raises(InputError):
        write(tmp_path / "x.usda", g, hand, keep="some")


def test_no_grasps_passed(tmp_path, hand):
    g = random_grasps(hand)
    g.passed_filter[:] = False
    path = write(tmp_path / "empty.usdc", g, hand, keep="passed")
    back = read_grasp_stage(path).grasps
    assert len(back) == 0 and back.joint_positions.shape == (0, hand.num_joints)
    assert check_grasp_stage(path) == []


def _edit(path, name, value):
    """Overwrite one /World/Grasps attribute in place (to make broken stages)."""
    from pxr import Sdf

    layer = Sdf.Layer.FindOrOpen(path)
    layer.GetAttributeAtPath(f"/World/Grasps.{name}").default = value
    layer.Save()


def test_check_and_read_report_wrong_length(tmp_path, hand):
    from pxr import Vt

    path = write(tmp_path / "bad.usda", random_grasps(hand), hand)
    _edit(path, "dgn:energy", Vt.FloatArray([1.0, 2.0]))
    problems = check_grasp_stage(path)
    assert problems and any("dgn:energy" in p for p in problems)
    with pytest.raises(InputError, match="bad.usda.*dgn:energy"):
        read_grasp_stage(path)


def test_read_errors(tmp_path, hand):
    from pxr import Usd, Vt

    with pytest.raises(InputError, match="no such file"):
        read_grasp_stage(str(tmp_path / "missing.usda"))
    junk = tmp_path / "junk.usda"
    junk.write_text("this is not USD\n")
    with pytest.raises(InputError, match="junk.usda.*not a USD"):
        read_grasp_stage(str(junk))
    assert check_grasp_stage(str(junk))
    bare = str(tmp_path / "bare.usda")
    bare_stage = Usd.Stage.CreateNew(bare)
    bare_stage.DefinePrim("/World")
    bare_stage.Save()
    with pytest.raises(InputError, match="/World/Grasps"):
        read_grasp_stage(bare)
    path = write(tmp_path / "nan.usda", random_grasps(hand), hand)
    jp = np.zeros(N * hand.num_joints, np.float32)
    jp[3] = np.nan
    _edit(path, "dgn:jointPositions", Vt.FloatArray.FromNumpy(jp))
    with pytest.raises(InputError, match="joint_positions holds NaN"):
        read_grasp_stage(path)
    with pytest.raises(InputError, match=r"\.usda"):
        write(tmp_path / "g.obj", random_grasps(hand), hand)


def _boom(*args, **kwargs):
    raise RuntimeError("boom")


def test_failed_write_leaves_no_file(tmp_path, hand, monkeypatch):
    g = random_grasps(hand)
    # A failure after the temporary file was fully exported, just before the rename (setting its mode).
    monkeypatch.setattr(os, "chmod", _boom)
    with pytest.raises(RuntimeError, match="boom"):
        write(tmp_path / "g.usdc", g, hand)
    assert os.listdir(tmp_path) == []
    monkeypatch.undo()
    # A failing write leaves an existing stage untouched.
    path = write(tmp_path / "g.usdc", g, hand)
    before = open(path, "rb").read()
    monkeypatch.setattr(os, "chmod", _boom)
    with pytest.raises(RuntimeError):
        write(tmp_path / "g.usdc", random_grasps(hand, seed=1), hand)
    assert open(path, "rb").read() == before and os.listdir(tmp_path) == ["g.usdc"]


def test_unwritable_folder_leaves_no_file(tmp_path, hand):
    g = random_grasps(hand)
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(InputError, match="cannot write"):
        write(blocker / "g.usda", g, hand)  # the "folder" is a file


def test_read_only_folder_leaves_no_file(tmp_path, hand, monkeypatch):
    import tempfile

    g = random_grasps(hand)
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        if os.access(ro, os.W_OK):
            # Root ignores permission bits: make creating the temporary fail the way a read-only folder does.
            def denied(*a, **k):
                raise PermissionError(13, "Permission denied")

            monkeypatch.setattr(tempfile, "mkstemp", denied)
        with pytest.raises(InputError, match="ro/g.usda: cannot write.*Permission denied"):
            write(ro / "g.usda", g, hand)
        assert os.listdir(ro) == []
    finally:
        ro.chmod(0o755)


@pytest.mark.parametrize("ext", ["usda", "usd"])
def test_write_validation(tmp_path, hand, ext):
    g = random_grasps(hand)
    g.sim_success[:] = False
    g.q1[:] = np.nan
    path = write(tmp_path / f"v.{ext}", g, hand)
    magic = open(path, "rb").read(8)
    v = g.subset(np.arange(N))
    v.sim_success[:] = np.arange(N) % 2 == 0
    v.sim_success_strict[:] = np.arange(N) == 2
    v.object_displacement[:] = np.linspace(0, 0.01, N, dtype=np.float32)
    v.object_rotation[:] = 3.5
    v.max_penetration[:] = 1e-3
    v.q1[:] = np.float32(0.25)
    v.contact_distance_max[:] = np.nan  # not a validation field: must stay as written
    write_validation(path, v)
    back = read_grasp_stage(path).grasps
    for f in ("sim_success", "sim_success_strict", "object_displacement", "object_rotation", "max_penetration",
              "q1"):
        np.testing.assert_array_equal(getattr(back, f), getattr(v, f), err_msg=f)
    np.testing.assert_array_equal(back.contact_distance_max, g.contact_distance_max)
    np.testing.assert_array_equal(back.joint_positions, g.joint_positions)
    assert open(path, "rb").read(8) == magic
    assert check_grasp_stage(path) == []
    assert [p for p in os.listdir(tmp_path)] == [f"v.{ext}"]
    with pytest.raises(InputError, match="grasps"):
        write_validation(path, g.subset(np.arange(3)))
