"""`dgn-warp hand add` on a three-finger box hand written here: what it derives from the URDF (fixed links merged,
primitives fitted to meshes, palm frame, open pose, couplings, candidates, spheres), checked against the URDF's
own numbers and yourdfpy, then synth and validate on the spec it wrote, with no edits in between."""

import json
import os

import numpy as np
import pytest

from dgn_warp.cli import main
from dgn_warp.errors import InputError
from dgn_warp.hands import GeomType, load_hand
from dgn_warp.hands.kinematics import link_transforms, quat_to_matrix
from dgn_warp.hands.onboard import FitShape, closing_sides, fit_primitive, onboard
from dgn_warp.hands.spec_kinematics import collapse_fixed
from dgn_warp.hands.urdf import read_urdf

# Palm: a box whose front faces -y. Fingers f1 (with an abduction knuckle) and f2 stand along +z and curl toward -y
# (positive angles about +x); f2_dist mimics f2_prox. The thumb stands out of the palm's front (-y) and curls up
# toward the fingers. f1_tip hangs on a fixed joint; f2_dist's collision is a mesh (a box is fitted) and th_dist
# has only a visual mesh (a capsule is fitted).
BOX_HAND = """<?xml version="1.0"?>
<robot name="boxhand">
  <link name="palm"><collision><geometry><box size="0.08 0.02 0.09"/></geometry></collision></link>
  <link name="f1_knuckle">
    <collision><origin xyz="0 0 0.004"/><geometry><box size="0.016 0.016 0.008"/></geometry></collision>
  </link>
  <link name="f1_prox">
    <collision><origin xyz="0 0 0.02"/><geometry><box size="0.018 0.018 0.04"/></geometry></collision>
  </link>
  <link name="f1_dist">
    <collision><origin xyz="0 0 0.015"/><geometry><box size="0.016 0.016 0.03"/></geometry></collision>
  </link>
  <link name="f1_tip"><collision><geometry><sphere radius="0.008"/></geometry></collision></link>
  <link name="f2_prox">
    <collision><origin xyz="0 0 0.02"/><geometry><box size="0.018 0.018 0.04"/></geometry></collision>
  </link>
  <link name="f2_dist">
    <collision><geometry><mesh filename="meshes/f2_dist.stl"/></geometry></collision>
  </link>
  <link name="th_prox">
    <collision><origin xyz="0 0 0.02"/><geometry><box size="0.018 0.018 0.04"/></geometry></collision>
  </link>
  <link name="th_dist">
    <visual><geometry><mesh filename="meshes/th_dist.stl"/></geometry></visual>
  </link>
  <joint name="f1_abd" type="revolute">
    <parent link="palm"/><child link="f1_knuckle"/><origin xyz="-0.025 0 0.045"/><axis xyz="0 1 0"/>
    <limit lower="-0.3" upper="0.3" effort="1" velocity="1"/>
  </joint>
  <joint name="f1_j1" type="revolute">
    <parent link="f1_knuckle"/><child link="f1_prox"/><origin xyz="0 0 0.008"/><axis xyz="1 0 0"/>
    <limit lower="-0.1" upper="1.5" effort="1" velocity="1"/>
  </joint>
  <joint name="f1_j2" type="revolute">
    <parent link="f1_prox"/><child link="f1_dist"/><origin xyz="0 0 0.04"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="1.6" effort="1" velocity="1"/>
  </joint>
  <joint name="f1_tip_joint" type="fixed">
    <parent link="f1_dist"/><child link="f1_tip"/><origin xyz="0 0 0.03" rpy="0 0 0.4"/>
  </joint>
  <joint name="f2_j1" type="revolute">
    <parent link="palm"/><child link="f2_prox"/><origin xyz="0.025 0 0.045"/><axis xyz="1 0 0"/>
    <limit lower="-0.1" upper="1.5" effort="1" velocity="1"/>
  </joint>
  <joint name="f2_j2" type="revolute">
    <parent link="f2_prox"/><child link="f2_dist"/><origin xyz="0 0 0.04"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="1.6" effort="1" velocity="1"/>
    <mimic joint="f2_j1" multiplier="1.0" offset="0"/>
  </joint>
  <joint name="th_j1" type="revolute">
    <parent link="palm"/><child link="th_prox"/><origin xyz="0 -0.01 -0.045" rpy="1.5708 0 0"/>
    <axis xyz="-1 0 0"/><limit lower="-0.2" upper="1.2" effort="1" velocity="1"/>
  </joint>
  <joint name="th_j2" type="revolute">
    <parent link="th_prox"/><child link="th_dist"/><origin xyz="0 0 0.04"/><axis xyz="-1 0 0"/>
    <limit lower="0" upper="1.4" effort="1" velocity="1"/>
  </joint>
</robot>
"""


def _write_box_hand(folder):
    import trimesh

    folder.mkdir(parents=True, exist_ok=True)
    (folder / "meshes").mkdir(exist_ok=True)
    box = trimesh.creation.box(extents=(0.014, 0.018, 0.03))
    box.apply_translation([0, 0, 0.015])
    box.export(folder / "meshes" / "f2_dist.stl")
    cyl = trimesh.creation.cylinder(radius=0.008, height=0.03, sections=32)
    cyl.apply_translation([0, 0, 0.015])
    cyl.export(folder / "meshes" / "th_dist.stl")
    urdf = folder / "boxhand.urdf"
    urdf.write_text(BOX_HAND)
    return urdf


@pytest.fixture(scope="module")
def added(tmp_path_factory):
    folder = tmp_path_factory.mktemp("boxhand")
    urdf = _write_box_hand(folder)
    spec = folder / "boxhand.json"
    assert main(["hand", "add", str(urdf), "--name", "boxhand", "--out", str(spec)]) == 0
    return urdf, spec, json.loads(spec.read_text()), load_hand(str(spec))


def test_fixed_links_are_merged_and_fk_matches_yourdfpy(added):
    import yourdfpy
    urdf, _, _, hand = added
    assert "f1_tip" not in hand.link_names and hand.link_names[0] == "palm"
    assert len(hand.link_names) == 8 and np.all(hand.link_joint[1:] >= 0)
    robot = yourdfpy.URDF.load(str(urdf), load_meshes=False, build_collision_scene_graph=False,
                               load_collision_meshes=False)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.uniform(hand.joint_lower, hand.joint_upper)
        q[hand.joint_names.index("f2_j2")] = q[hand.joint_names.index("f2_j1")]  # the mimic relation
        robot.update_cfg({n: v for n, v in zip(hand.joint_names, q) if n != "f2_j2"})
        R, p = link_transforms(hand, q)
        for i, name in enumerate(hand.link_names):
            T = robot.get_transform(frame_to=name, frame_from="palm")
            np.testing.assert_allclose(T[:3, :3], R[i], atol=1e-9, err_msg=name)
            np.testing.assert_allclose(T[:3, 3], p[i], atol=1e-9, err_msg=name)
        # the merged fingertip sphere sits where the URDF's fixed joint puts the f1_tip frame
        g = [k for k in range(len(hand.geom_names)) if hand.geom_type[k] == GeomType.SPHERE][0]
        li = hand.geom_link[g]
        assert hand.link_names[li] == "f1_dist"
        T = robot.get_transform(frame_to="f1_tip", frame_from="palm")
        np.testing.assert_allclose(R[li] @ hand.geom_pos[g] + p[li], T[:3, 3], atol=1e-9)


def test_primitives_are_fitted_to_meshes_where_the_file_has_none(added):
    import trimesh

    urdf, _, spec, hand = added
    fitted = {e["link"]: e for e in spec["fitted_collision"]}
    assert set(fitted) == {"f2_dist", "th_dist"}
    assert "collision mesh" in fitted["f2_dist"]["fitted_to"] and "visual meshes" in fitted["th_dist"]["fitted_to"]
    # f2_dist: a box mesh gets a box of the same half extents around the same centre
    g = hand.geom_names.index("f2_dist_fitted")
    assert hand.geom_type[g] == GeomType.BOX
    np.testing.assert_allclose(sorted(hand.geom_size[g]), sorted([0.007, 0.009, 0.015]), atol=1e-6)
    np.testing.assert_allclose(hand.geom_pos[g], [0, 0, 0.015], atol=1e-6)
    verts = trimesh.load(urdf.parent / "meshes" / "f2_dist.stl").vertices
    local = (verts - hand.geom_pos[g]) @ quat_to_matrix(hand.geom_quat[g])
    assert np.all(np.abs(local) <= hand.geom_size[g] + 1e-6)
    # th_dist: a cylinder is rounder as a capsule (smaller volume than its box) with the cylinder's radius, along z
    g = hand.geom_names.index("th_dist_fitted")
    assert hand.geom_type[g] == GeomType.CAPSULE
    assert hand.geom_size[g][0] == pytest.approx(0.008, abs=2e-4)
    assert abs(quat_to_matrix(hand.geom_quat[g])[:, 2] @ [0, 0, 1]) == pytest.approx(1.0, abs=1e-6)
    # forcing boxes everywhere is a recorded choice
    t, *_ = fit_primitive(trimesh.load(urdf.parent / "meshes" / "th_dist.stl").vertices, FitShape.BOX)
    assert t == GeomType.BOX


def test_palm_frame_open_pose_and_couplings_from_the_file(added):
    _, _, spec, hand = added
    np.testing.assert_allclose(hand.palm_normal, [0, -1, 0], atol=1e-9)  # the fingers curl toward -y
    np.testing.assert_allclose(hand.palm_center, [0, -0.01, 0], atol=1e-9)  # the palm box's front face
    sides = spec["onboarding"]["derived"]["closing_side"]
    assert sides == {"f1_abd": "abduction", "f1_j1": "upper", "f1_j2": "upper", "f2_j1": "upper",
                     "f2_j2": "upper", "th_j1": "upper", "th_j2": "upper"}
    q = dict(zip(hand.joint_names, hand.canonical_joints))
    assert q["f1_abd"] == pytest.approx(0.0)
    assert q["f1_j1"] == pytest.approx(0.25 * 1.5) and q["th_j2"] == pytest.approx(0.25 * 1.4)
    (f, l, ratio, tol), = hand.couplings
    assert (hand.joint_names[f], hand.joint_names[l], ratio) == ("f2_j2", "f2_j1", 1.0)
    assert abs(q["f2_j2"] - q["f2_j1"]) <= tol
    assert spec["onboarding"]["config"]["fit_shape"] == "auto" and spec["collapse_fixed"] is True


def test_palm_normal_leaves_out_the_chain_that_disagrees():
    from dgn_warp.hands.onboard import _consensus_chains

    # root 0; five chains of two links each (1-2, 3-4, ..., 9-10); chain 9-10 (a thumb) has three geometries per
    # link and moves across the palm, the other four move along -x
    parent = np.array([-1] + [0, 1] * 5)
    for i in range(2, 11, 2):
        parent[i] = i - 1
    geom_link = [0] + [1, 2, 3, 4, 5, 6, 7, 8] + [9, 9, 9, 10, 10, 10]
    kin = {"link_parent": parent, "geom_link": np.array(geom_link),
           "link_names": ["palm"] + [f"l{i}" for i in range(1, 11)]}
    moved = np.array([[0, 0, 0]] + [[-1.0, 0.05, 0]] * 8 + [[-0.5, -0.6, 0.6]] * 6)
    fingers = np.array(geom_link) != 0
    keep, out = _consensus_chains(kin, moved, fingers)
    assert out == ["l9"]
    assert keep.tolist() == [False] + [True] * 8 + [False] * 6
    mean = moved[keep].mean(axis=0)
    assert mean / np.linalg.norm(mean) @ [-1, 0, 0] > 0.99  # the plain mean is 24 deg off
    # with fewer than three chains there is no majority: nothing is left out
    two = {**kin, "geom_link": np.array([0, 1, 2, 9, 10])}
    keep, out = _consensus_chains(two, moved[[0, 1, 2, 9, 12]], np.array([False, True, True, True, True]))
    assert out == [] and keep.all() == False and keep[1:].all()  # noqa: E712


def _distance_to_link_surface(hand, link, point):
    best = np.inf
    for g in np.flatnonzero(hand.geom_link == link):
        local = quat_to_matrix(hand.geom_quat[g]).T @ (point - hand.geom_pos[g])
        s = hand.geom_size[g]
        if hand.geom_type[g] == GeomType.BOX:
            d = np.abs(local) - s
            dist = np.linalg.norm(np.maximum(d, 0)) + min(d.max(), 0)
        else:
            h = s[1] if hand.geom_type[g] == GeomType.CAPSULE else 0.0
            dist = np.linalg.norm(local - [0, 0, np.clip(local[2], -h, h)]) - s[0]
        best = min(best, abs(dist))
    return best


def test_candidates_lie_on_the_inner_surfaces_and_the_pose_is_free(added):
    _, _, spec, hand = added
    names = {hand.link_names[i] for i in hand.contact_link}
    assert names == {"palm", "f1_prox", "f1_dist", "f2_prox", "f2_dist", "th_prox", "th_dist"}  # no knuckle
    R, p = link_transforms(hand, hand.canonical_joints)
    centre = hand.palm_center + 0.05 * hand.palm_normal
    for k in range(len(hand.contact_link)):
        li = hand.contact_link[k]
        assert _distance_to_link_surface(hand, li, hand.contact_point[k]) < 1e-5
        x = R[li] @ hand.contact_point[k] + p[li]
        n = R[li] @ hand.contact_normal[k]
        assert n @ (centre - x) / np.linalg.norm(centre - x) > 0.3 - 1e-9  # faces the grasp centre
    c = np.einsum("kij,kj->ki", R[hand.sphere_link], hand.sphere_center) + p[hand.sphere_link]
    a, b = hand.sphere_pairs.T
    assert len(a) > 20
    assert (hand.sphere_radius[a] + hand.sphere_radius[b] - np.linalg.norm(c[a] - c[b], axis=1)).max() <= 0


def test_synth_then_validate_on_the_added_hand(added, tmp_path, capsys):
    from dgn_warp.stages import read_grasp_stage

    _, spec, _, hand = added
    stage = tmp_path / "boxhand.usda"
    assert main(["synth", "--hand", str(spec), "--object", "box", "--scale", "0.035", "--num", "4", "--steps",
                 "300", "--out", str(stage), "--quiet"]) == 0
    g = read_grasp_stage(str(stage)).grasps
    assert g.hand == "boxhand" and tuple(g.joint_names) == hand.joint_names and len(g) == 4
    assert main(["validate", str(stage), "--hand", str(spec), "--all", "--quiet"]) == 0
    assert "strict criterion" in capsys.readouterr().out
    g = read_grasp_stage(str(stage)).grasps
    assert np.all(np.isfinite(g.max_penetration)) and np.isfinite(g.object_displacement).any()


def test_collapse_keeps_world_geometry(tmp_path):
    urdf = _write_box_hand(tmp_path)
    kin = read_urdf(str(urdf))
    merged = collapse_fixed(kin)
    assert merged["merged_into"] == {"f1_tip": "f1_dist"}

    class V:
        def __init__(self, k):
            for key in ("link_parent", "link_offset_pos", "link_offset_quat", "link_joint", "joint_axis",
                        "joint_pos"):
                setattr(self, key, k[key])
            self.num_links = len(k["link_names"])

    q = np.linspace(0.1, 0.5, len(kin["joint_names"]))
    for k in (kin, merged):
        R, p = link_transforms(V(k), q)
        k["_world"] = np.einsum("gij,gj->gi", R[k["geom_link"]], k["geom_pos"]) + p[k["geom_link"]]
    np.testing.assert_allclose(merged["_world"], kin["_world"], atol=1e-12)


def test_closing_sides_rule():
    lo = np.array([-0.47, -0.196, -1.745, 0.263, -1.0])
    hi = np.array([0.47, 1.61, 0.314, 1.396, -0.2])
    q, s = closing_sides(lo, hi, 0.25)
    np.testing.assert_allclose(s, [0, 1, -1, 1, -1])
    np.testing.assert_allclose(q, [0, 0, 0, 0.263, -0.2])


def test_pose_override_is_applied_and_recorded(tmp_path, capsys):
    urdf = _write_box_hand(tmp_path)
    spec = tmp_path / "b.json"
    assert main(["hand", "add", str(urdf), "--name", "b", "--out", str(spec), "--pose", "th_j1=1.0"]) == 0
    data = json.loads(spec.read_text())
    assert data["canonical_pose"]["th_j1"] == 1.0 and data["onboarding"]["config"]["pose_overrides"] == {"th_j1": 1.0}
    assert load_hand(str(spec)).canonical_joints[load_hand(str(spec)).joint_names.index("th_j1")] == 1.0
    for bad, why in (("th_j1=9", "outside the joint's range"), ("nope=0.1", "no such joint"), ("th_j1", "JOINT=")):
        assert main(["hand", "add", str(urdf), "--name", "b", "--out", str(tmp_path / "c.json"), "--pose", bad]) == 2
        err = capsys.readouterr().err
        assert why in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "c.json").exists()


def test_fit_split_settings_are_passed_and_recorded(tmp_path):
    urdf = _write_box_hand(tmp_path)
    spec = tmp_path / "b.json"
    assert main(["hand", "add", str(urdf), "--name", "b", "--out", str(spec), "--max-fit-parts", "3",
                 "--fit-overlap-tolerance", "0.001"]) == 0
    cfg = json.loads(spec.read_text())["onboarding"]["config"]
    assert cfg["max_fit_parts"] == 3 and cfg["fit_overlap_tolerance"] == 0.001


def test_object_scale_defaults_to_dexgraspnets_and_is_recorded(tmp_path):
    urdf = _write_box_hand(tmp_path)
    spec = tmp_path / "b.json"
    assert main(["hand", "add", str(urdf), "--name", "b", "--out", str(spec)]) == 0
    data = json.loads(spec.read_text())
    assert data["object_scale"] == 0.1 and "DexGraspNet" in data["onboarding"]["derived"]["object_scale"]
    assert main(["hand", "add", str(urdf), "--name", "b", "--out", str(spec), "--object-scale", "0.05"]) == 0
    data = json.loads(spec.read_text())
    assert data["object_scale"] == 0.05 and data["onboarding"]["config"]["object_scale"] == 0.05
    assert load_hand(str(spec)).object_scale == 0.05


@pytest.mark.parametrize("case", ["missing", "not_xml", "not_a_hand", "no_joints", "bad_fraction", "bad_out",
                                  "bad_parts", "bad_tolerance", "bad_object_scale"])
def test_hand_add_bad_input_is_one_line(tmp_path, capsys, case):
    f = tmp_path / "h.urdf"
    args = ["hand", "add", str(f), "--name", "h", "--out", str(tmp_path / "h.json")]
    if case == "not_xml":
        f.write_text("<robot")
    elif case == "not_a_hand":
        f.write_text("<svg/>")
    elif case == "no_joints":
        f.write_text('<robot name="r"><link name="a"><collision><geometry><box size="1 1 1"/></geometry>'
                     '</collision></link></robot>')
    elif case in ("bad_fraction", "bad_out", "bad_parts", "bad_tolerance", "bad_object_scale"):
        _write_box_hand(tmp_path)
        f = tmp_path / "boxhand.urdf"
        args[2] = str(f)
        if case == "bad_fraction":
            args += ["--open-fraction", "1.5"]
        elif case == "bad_parts":
            args += ["--max-fit-parts", "0"]
        elif case == "bad_tolerance":
            args += ["--fit-overlap-tolerance", "-1"]
        elif case == "bad_object_scale":
            args += ["--object-scale", "0"]
        else:
            args[-1] = str(tmp_path / "nofolder" / "h.json")
    try:
        rc = main(args)
    except SystemExit as exit_:  # argparse's own checks (a non-positive --max-fit-parts) exit at parse time
        rc = exit_.code
    assert rc == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert {"missing": "not found", "not_xml": "malformed", "not_a_hand": "<svg>", "no_joints": "no revolute",
            "bad_fraction": "--open-fraction", "bad_out": "does not exist", "bad_parts": "--max-fit-parts",
            "bad_tolerance": "--fit-overlap-tolerance", "bad_object_scale": "--object-scale"}[case] in err
    assert not os.path.exists(tmp_path / "h.json")


def test_onboard_needs_moving_fingers(tmp_path):
    urdf = tmp_path / "stub.urdf"
    urdf.write_text('<robot name="r"><link name="a"><collision><geometry><box size="0.1 0.1 0.1"/></geometry>'
                    '</collision></link><link name="b"/><joint name="j" type="revolute"><parent link="a"/>'
                    '<child link="b"/><limit lower="-1" upper="1"/></joint></robot>')
    with pytest.raises(InputError, match="palm normal"):
        onboard(str(urdf), name="stub", spec_path=str(tmp_path / "stub.json"))


def test_builtin_hand_without_its_extra_names_the_pip_command(tmp_path, capsys):
    import dgn_warp.hands as hands_package

    data = json.load(open(os.path.join(os.path.dirname(hands_package.__file__), "allegro", "hand.json")))
    assert data["source"]["license"] == "BSD-3-Clause" and data["extra"] == "allegro"
    data["distribution"] = "dgn-warp-test-no-such-distribution"
    spec = tmp_path / "allegro_missing.json"
    spec.write_text(json.dumps(data))
    with pytest.raises(InputError, match=r"pip install 'dgn-warp\[allegro\]'"):
        load_hand(str(spec))
    assert main(["synth", "--hand", str(spec), "--num", "2", "--steps", "2", "--out",
                 str(tmp_path / "x.usda"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "dgn-warp[allegro]" in err and "Traceback" not in err


def test_info_lists_every_builtin_hand_with_its_extra(capsys):
    from dgn_warp.hands.builtin import BUILTIN, extra_status

    assert main(["info"]) == 0
    line = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("hands:")][0]
    for name, b in BUILTIN.items():
        need, ok = extra_status(name)
        assert need == (b.install or f"dgn-warp[{b.extra}]")
        scale = "0.07" if name in ("ability", "schunk_svh", "inspire", "inspire_left") else "0.1"
        assert f"{name} ({'installed' if ok else f'needs {need}'}, objects {scale} m)" in line
    assert "shadow (objects 0.1 m)" in line


def test_inspire_without_robosuite_names_the_no_deps_pip_command(tmp_path, capsys):
    """robosuite cannot be an extra (its mink==0.0.5 needs numpy<2): the error names its --no-deps install."""
    import dgn_warp.hands as hands_package
    from dgn_warp.hands.builtin import BUILTIN

    data = json.load(open(os.path.join(os.path.dirname(hands_package.__file__), "inspire", "hand.json")))
    assert data["extra"] is None and data["install"] == "pip install --no-deps 'robosuite>=1.5,<2'"
    data["distribution"] = "dgn-warp-test-no-such-distribution"
    spec = tmp_path / "inspire_missing.json"
    spec.write_text(json.dumps(data))
    with pytest.raises(InputError, match=r"pip install --no-deps 'robosuite>=1\.5,<2'"):
        load_hand(str(spec))
    assert main(["hand", "check", str(spec)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "--no-deps 'robosuite" in err and "Traceback" not in err
    # the hand is read from robosuite's files alone: loading it never imports robosuite (whose imports need mink
    # and numpy<2)
    import sys

    hand = load_hand("inspire")
    assert hand.source.endswith("robosuite/models/assets/grippers/inspire_right_hand.xml") and hand.visuals
    assert "robosuite" not in sys.modules and BUILTIN["inspire"].distribution == "robosuite"


# An MJCF hand: no <compiler>, so angles are degrees (MJCF's default); a mount body without joints above the palm;
# a fixed tendon couples f1's two joints; the thumb's base joint is symmetric (an abduction joint); th_dist's
# collision is a mesh (a primitive is fitted) and the palm carries a visual-only mesh geom (contype = conaffinity
# = 0).
MJCF_HAND = """<mujoco model="mjhand">
  <asset><mesh name="dist" file="dist.stl"/></asset>
  <worldbody>
    <body name="mount">
      <body name="palm" pos="0 0 0.02" euler="0 0 90">
        <geom name="palm_box" type="box" size="0.04 0.01 0.045"/>
        <geom name="palm_vis" type="mesh" mesh="dist" contype="0" conaffinity="0"/>
        <body name="f1_prox" pos="0 0 0.045">
          <joint name="f1_j1" axis="1 0 0" range="-5 90"/>
          <geom type="capsule" size="0.009 0.012" pos="0 0 0.021"/>
          <body name="f1_dist" pos="0 0 0.042">
            <joint name="f1_j2" axis="1 0 0" range="0 90"/>
            <geom type="capsule" size="0.008 0.008" pos="0 0 0.016"/>
          </body>
        </body>
        <body name="th_prox" pos="0 -0.01 -0.04" euler="90 0 0">
          <joint name="th_j1" axis="-1 0 0" pos="0 0 0" range="-40 40"/>
          <geom type="box" size="0.009 0.009 0.02" pos="0 0 0.02"/>
          <body name="th_dist" pos="0 0 0.04">
            <joint name="th_j2" axis="-1 0 0" range="0 80"/>
            <geom type="mesh" mesh="dist"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <tendon><fixed name="couple" range="-0.001 0.001"><joint joint="f1_j2" coef="1"/><joint joint="f1_j1" coef="-1"/></fixed></tendon>
</mujoco>
"""


def test_hand_add_on_an_mjcf_matches_mujoco(tmp_path):
    import mujoco
    import trimesh

    box = trimesh.creation.box(extents=(0.014, 0.016, 0.03))
    box.apply_translation([0, 0, 0.015])
    box.export(tmp_path / "dist.stl")
    xml = tmp_path / "mjhand.xml"
    xml.write_text(MJCF_HAND)
    spec = tmp_path / "mjhand.json"
    assert main(["hand", "add", str(xml), "--name", "mjhand", "--out", str(spec)]) == 0
    data = json.loads(spec.read_text())
    assert data["mjcf"]["angle"] == "degree" and data["mjcf"]["root_body"] == "mount"
    hand = load_hand(str(spec))
    assert hand.link_names == ("mount", "f1_prox", "f1_dist", "th_prox", "th_dist")  # palm merged into the root
    np.testing.assert_allclose(hand.joint_upper, np.radians([90, 90, 40, 80]))
    (f, l, ratio, tol), = hand.couplings
    assert (hand.joint_names[f], hand.joint_names[l], ratio) == ("f1_j2", "f1_j1", 1.0) and tol == pytest.approx(0.001)
    assert [e["link"] for e in data["fitted_collision"]] == ["th_dist"] and len(hand.visuals) == 1
    model = mujoco.MjModel.from_xml_path(str(xml))
    d = mujoco.MjData(model)
    q = np.radians([40.0, 40.0, 30.0, 50.0])
    for n, v in zip(hand.joint_names, q):
        d.qpos[model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)]] = v
    mujoco.mj_kinematics(model, d)
    R, p = link_transforms(hand, q)
    for i, name in enumerate(hand.link_names):
        b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
        np.testing.assert_allclose(d.xmat[b].reshape(3, 3), R[i], atol=1e-9, err_msg=name)
        np.testing.assert_allclose(d.xpos[b], p[i], atol=1e-9, err_msg=name)
    # the palm (the merged palm body's box, rotated 90 degrees about z) faces where the fingers curl
    Rz = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]])
    np.testing.assert_allclose(hand.palm_normal, Rz @ [0, -1, 0], atol=1e-9)
    for k in range(len(hand.contact_link)):
        assert _distance_to_link_surface(hand, hand.contact_link[k], hand.contact_point[k]) < 1e-5


@pytest.mark.parametrize("field, value", [
    ("fit_overlap_tolerance", 0.02), ("fit_overlap_tolerance", -1e-4), ("max_fit_parts", 0), ("open_fraction", 1.5),
    ("num_contacts", 2.5), ("facing_cos", 2.0), ("min_sphere_radius", 0.0), ("fit_shape", "box"),
    ("object_scale", 0.0), ("object_scale", 1.5),
])
def test_onboard_config_rejects_out_of_range_fields(field, value):
    # a library caller gets the same check as the CLI's flags, naming the field
    from dgn_warp.hands.onboard import OnboardConfig

    with pytest.raises(ValueError, match=f"OnboardConfig.{field} "):
        OnboardConfig(**{field: value})
    OnboardConfig(**{field: getattr(OnboardConfig(), field)})  # the default itself is accepted
