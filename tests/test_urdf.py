"""A user's own hand as a URDF: parsing, the generator, FK against the URDF's joint origins, a short synthesis, and
clean errors for malformed files."""

import json
import logging
import math
import os

import numpy as np
import pytest

from dgn_warp.errors import InputError
from dgn_warp.hands import GeomType, load_hand
from dgn_warp.hands.generate import main as generate_main
from dgn_warp.hands.kinematics import link_transforms, quat_to_matrix
from dgn_warp.hands.urdf import DEFAULT_MIMIC_TOLERANCE, read_urdf

# A three-finger toy hand: a palm box facing -y, two fingers along +z that curl toward -y about x, and a thumb
# tilted out of the palm. f1_j2 mimics f1_j1; f2 ends in a fixed tip link; th_j2 is continuous with an
# unnormalised axis; th_dist's collision is a mesh (a capsule is fitted) and its visual a package:// mesh.
TOY_URDF = """<?xml version="1.0"?>
<robot name="toy">
  <link name="palm">
    <visual><geometry><mesh filename="package://toyhand/meshes/missing_palm.stl"/></geometry></visual>
    <collision name="palm_box"><geometry><box size="0.08 0.02 0.08"/></geometry></collision>
  </link>
  <link name="f1_prox">
    <collision><origin xyz="0 0 0.02"/><geometry><cylinder radius="0.01" length="0.04"/></geometry></collision>
  </link>
  <link name="f1_dist">
    <collision><origin xyz="0 0 0.015"/><geometry><cylinder radius="0.009" length="0.03"/></geometry></collision>
  </link>
  <link name="f2_prox">
    <collision><origin xyz="0 0 0.02"/><geometry><cylinder radius="0.01" length="0.04"/></geometry></collision>
  </link>
  <link name="f2_dist">
    <collision><origin xyz="0 0 0.015"/><geometry><cylinder radius="0.009" length="0.03"/></geometry></collision>
  </link>
  <link name="f2_tip">
    <collision><geometry><sphere radius="0.009"/></geometry></collision>
  </link>
  <link name="th_prox">
    <collision><origin xyz="0 0 0.0175"/><geometry><cylinder radius="0.011" length="0.035"/></geometry></collision>
  </link>
  <link name="th_dist">
    <visual><origin xyz="0 0 0.015"/>
      <geometry><mesh filename="package://toyhand/meshes/th_dist.stl" scale="1 1 1"/></geometry></visual>
    <collision><origin xyz="0 0 0.015"/>
      <geometry><mesh filename="package://toyhand/meshes/th_dist.stl"/></geometry></collision>
  </link>

  <joint name="f1_j1" type="revolute">
    <parent link="palm"/><child link="f1_prox"/>
    <origin xyz="-0.025 0 0.04" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="1.5" effort="1" velocity="1"/>
  </joint>
  <joint name="f1_j2" type="revolute">
    <parent link="f1_prox"/><child link="f1_dist"/>
    <origin xyz="0 0 0.04"/><axis xyz="1 0 0"/><limit lower="0" upper="1.4" effort="1" velocity="1"/>
    <mimic joint="f1_j1" multiplier="0.9" offset="0"/>
  </joint>
  <joint name="f2_j1" type="revolute">
    <parent link="palm"/><child link="f2_prox"/>
    <origin xyz="0.025 0 0.04"/><axis xyz="1 0 0"/><limit lower="-0.1" upper="1.5" effort="1" velocity="1"/>
  </joint>
  <joint name="f2_j2" type="revolute">
    <parent link="f2_prox"/><child link="f2_dist"/>
    <origin xyz="0 0 0.04" rpy="0 0 0.3"/><axis xyz="1 0 0"/><limit lower="0" upper="1.6" effort="1" velocity="1"/>
  </joint>
  <joint name="f2_tip_joint" type="fixed">
    <parent link="f2_dist"/><child link="f2_tip"/><origin xyz="0 0 0.03"/>
  </joint>
  <joint name="th_j1" type="revolute">
    <parent link="palm"/><child link="th_prox"/>
    <origin xyz="0 -0.01 -0.03" rpy="-1.2 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-1.0" upper="0.5" effort="1" velocity="1"/>
  </joint>
  <joint name="th_j2" type="continuous">
    <parent link="th_prox"/><child link="th_dist"/>
    <origin xyz="0 0 0.035"/><axis xyz="2 0 0"/>
  </joint>
</robot>
"""

CANONICAL = {"f1_j1": 0.2, "f1_j2": 0.18, "f2_j1": 0.2, "f2_j2": 0.2, "th_j1": -0.3, "th_j2": 0.0}
FINGER_LINKS = ["f1_prox", "f1_dist", "f2_prox", "f2_dist", "th_prox", "th_dist"]


def _write_hand(folder, urdf_text=TOY_URDF, name="toy.urdf", with_mesh=True):
    folder.mkdir(parents=True, exist_ok=True)
    (folder / name).write_text(urdf_text)
    if with_mesh:
        import trimesh

        (folder / "meshes").mkdir(exist_ok=True)
        trimesh.creation.cylinder(radius=0.008, height=0.03, sections=24).export(folder / "meshes" / "th_dist.stl")
    spec = {
        "name": "toy",
        "urdf": {"file": name, "root_link": "palm", "mesh_dir": "."},
        "canonical_pose": CANONICAL,
        "palm_normal": [0.0, -1.0, 0.0],
        "palm_center": [0.0, -0.01, 0.0],
        "generator": {"num_contacts": 36, "seed": 0, "grasp_center_offset": 0.05, "contact_links": FINGER_LINKS},
    }
    path = folder / "toy.json"
    path.write_text(json.dumps(spec))
    return path


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    folder = tmp_path_factory.mktemp("toyhand")
    spec = _write_hand(folder)
    assert generate_main([str(spec)]) == 0
    return spec, load_hand(str(spec))


def _rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def test_links_joints_and_limits_as_written(toy):
    _, hand = toy
    assert hand.link_names == ("palm", "f1_prox", "f1_dist", "f2_prox", "f2_dist", "f2_tip", "th_prox", "th_dist")
    assert all(hand.link_parent[i] < i for i in range(1, hand.num_links)) and hand.link_parent[0] == -1
    assert hand.joint_names == ("f1_j1", "f1_j2", "f2_j1", "f2_j2", "th_j1", "th_j2")
    assert hand.link_joint[hand.link_names.index("f2_tip")] == -1  # fixed joint: rigid link
    np.testing.assert_allclose(hand.joint_lower, [0, 0, -0.1, 0, -1.0, -math.pi])
    np.testing.assert_allclose(hand.joint_upper, [1.5, 1.4, 1.5, 1.6, 0.5, math.pi])
    np.testing.assert_allclose(hand.joint_axis, np.tile([1.0, 0, 0], (6, 1)))  # "2 0 0" normalised
    np.testing.assert_allclose(hand.joint_pos, 0.0)
    # the mimic joint stays a joint and becomes a coupling q_f1_j2 ~ 0.9 q_f1_j1
    assert hand.couplings == ((1, 0, 0.9, DEFAULT_MIMIC_TOLERANCE),)
    assert hand.source.endswith("toy.urdf")


def test_fk_puts_the_fingertip_where_the_joint_origins_say(toy):
    _, hand = toy
    q = np.array([0.3, 0.27, 0.5, 0.7, -0.4, 1.0])
    R, p = link_transforms(hand, q)
    tip = hand.link_names.index("f2_tip")
    # palm -> f2_prox: origin (0.025, 0, 0.04), then Rx(q_f2_j1); -> f2_dist: (0, 0, 0.04), rpy yaw 0.3, then
    # Rx(q_f2_j2); -> f2_tip: (0, 0, 0.03), fixed
    R1 = _rx(0.5)
    R2 = R1 @ _rz(0.3) @ _rx(0.7)
    expected = np.array([0.025, 0, 0.04]) + R1 @ [0, 0, 0.04] + R2 @ [0, 0, 0.03]
    np.testing.assert_allclose(p[tip], expected, atol=1e-12)
    np.testing.assert_allclose(R[tip], R2, atol=1e-12)
    # thumb: origin (0, -0.01, -0.03) rpy (-1.2, 0, 0), Rx(q); -> th_dist (0, 0, 0.035), Rx(q) about axis "2 0 0"
    th = hand.link_names.index("th_dist")
    np.testing.assert_allclose(p[th], np.array([0, -0.01, -0.03]) + _rx(-1.2) @ _rx(-0.4) @ [0, 0, 0.035],
                               atol=1e-12)
    np.testing.assert_allclose(R[th], _rx(-1.2 - 0.4 + 1.0), atol=1e-12)


def test_fk_matches_yourdfpy(toy):
    import yourdfpy
    spec, hand = toy
    robot = yourdfpy.URDF.load(str(spec.parent / "toy.urdf"), load_meshes=False, build_collision_scene_graph=False,
                               load_collision_meshes=False)
    q = np.array([0.3, 0.27, 0.5, 0.7, -0.4, 1.0])
    robot.update_cfg({n: v for n, v in zip(hand.joint_names, q) if n != "f1_j2"})  # f1_j2 follows its mimic
    R, p = link_transforms(hand, q)
    for i, name in enumerate(hand.link_names):
        T = robot.get_transform(frame_to=name, frame_from="palm")
        np.testing.assert_allclose(T[:3, :3], R[i], atol=1e-9, err_msg=name)
        np.testing.assert_allclose(T[:3, 3], p[i], atol=1e-9, err_msg=name)


def test_collision_primitives_and_fitted_mesh_capsule(toy):
    _, hand = toy
    by_link = {hand.link_names[hand.geom_link[g]]: g for g in range(len(hand.geom_link))}
    g = by_link["palm"]
    assert hand.geom_type[g] == GeomType.BOX and hand.geom_names[g] == "palm_box"
    np.testing.assert_allclose(hand.geom_size[g], [0.04, 0.01, 0.04])
    # cylinders -> capsules of the same radius whose caps end at the cylinder's end faces
    for link, r, length in (("f1_prox", 0.01, 0.04), ("f2_dist", 0.009, 0.03), ("th_prox", 0.011, 0.035)):
        g = by_link[link]
        assert hand.geom_type[g] == GeomType.CAPSULE
        np.testing.assert_allclose(hand.geom_size[g], [r, length / 2 - r, 0.0])
        np.testing.assert_allclose(hand.geom_pos[g], [0, 0, length / 2])
        np.testing.assert_allclose(hand.geom_quat[g], [0, 0, 0, 1])
    g = by_link["f2_tip"]
    assert hand.geom_type[g] == GeomType.SPHERE
    np.testing.assert_allclose(hand.geom_size[g], [0.009, 0, 0])
    # the mesh (a cylinder r=0.008, h=0.03 centred at z=0.015) gets a capsule along z around it
    g = by_link["th_dist"]
    assert hand.geom_type[g] == GeomType.CAPSULE
    r, half, _ = hand.geom_size[g]
    assert r == pytest.approx(0.008, abs=1e-6) and half == pytest.approx(0.015 - 0.008, abs=1e-6)
    np.testing.assert_allclose(hand.geom_pos[g], [0, 0, 0.015], atol=1e-6)
    assert abs(quat_to_matrix(hand.geom_quat[g])[:, 2] @ [0, 0, 1]) == pytest.approx(1.0)
    # visuals: the package:// mesh found below mesh_dir; the missing one skipped
    assert [v.name for v in hand.visuals] == ["th_dist_visual0"]
    assert hand.visuals[0].link == hand.link_names.index("th_dist") and len(hand.visuals[0].faces) > 0


def test_contact_candidates_on_the_finger_links(toy):
    spec, hand = toy
    assert len(hand.contact_link) == 36
    assert {hand.link_names[i] for i in hand.contact_link} == set(FINGER_LINKS)
    assert np.bincount(hand.contact_link).max() == 6
    # on the capsule surface of their link
    for k in range(len(hand.contact_link)):
        g = [i for i in range(len(hand.geom_link)) if hand.geom_link[i] == hand.contact_link[k]][0]
        r, h, _ = hand.geom_size[g]
        local = quat_to_matrix(hand.geom_quat[g]).T @ (hand.contact_point[k] - hand.geom_pos[g])
        d = np.linalg.norm(local - [0, 0, np.clip(local[2], -h, h)])
        assert d == pytest.approx(r, abs=1e-5)
    assert len(hand.sphere_radius) > 0 and len(hand.sphere_pairs) > 0
    assert generate_main([str(spec), "--check"]) == 0


def test_short_synthesis_on_the_urdf_hand(toy):
    from dgn_warp.annealing import AnnealingConfig
    from dgn_warp.config import SynthesisConfig
    from dgn_warp.objects import load_object
    from dgn_warp.pipeline.synthesizer import synthesize

    _, hand = toy
    res = synthesize(hand, load_object("box", scale=0.05), SynthesisConfig(num_grasps=4, annealing=AnnealingConfig(
        steps=30)), device="cpu", progress=False)
    assert len(res.grasps.energy) == 4 and np.all(np.isfinite(res.grasps.energy))
    assert res.grasps.joint_names == hand.joint_names


def test_missing_mesh_files_are_skipped_with_a_warning(tmp_path, caplog):
    spec = _write_hand(tmp_path, with_mesh=False)
    with caplog.at_level(logging.WARNING, logger="dgn_warp.hands.urdf"):
        kin = read_urdf(str(tmp_path / "toy.urdf"))
    assert "th_dist_collision0" not in kin["geom_names"] and kin["visual_refs"] == []
    assert any("skipping collision mesh" in r.getMessage() for r in caplog.records)
    assert len(kin["link_names"]) == 8 and os.path.isfile(spec)


def test_capsule_tag_root_link_and_couplings(tmp_path):
    urdf = tmp_path / "arm.urdf"
    urdf.write_text("""<robot name="a">
      <link name="world"/><link name="palm"><collision><geometry><capsule radius="0.01" length="0.05"/></geometry>
      </collision></link><link name="finger"/>
      <joint name="slide" type="prismatic"><parent link="world"/><child link="palm"/>
        <limit lower="0" upper="1"/></joint>
      <joint name="j" type="continuous"><parent link="palm"/><child link="finger"/></joint>
    </robot>""")
    kin = read_urdf(str(urdf), root_link="palm")  # the arm's prismatic joint lies above the hand's root
    assert kin["link_names"] == ("palm", "finger") and kin["joint_names"] == ("j",)
    np.testing.assert_allclose(kin["geom_size"], [[0.01, 0.025, 0.0]])
    np.testing.assert_allclose(kin["joint_axis"], [[1.0, 0, 0]])  # URDF's default axis
    with pytest.raises(InputError, match="unsupported joint type 'prismatic'"):
        read_urdf(str(urdf), root_link="world")


BAD_URDFS = {
    "garbage": ("<robot><link name='palm'>", "malformed URDF XML"),
    "not_robot": ("<mujoco/>", "not a URDF"),
    "no_links": ("<robot name='x'/>", "no links"),
    "unknown_parent": (('<parent link="f2_prox"/>', '<parent link="f2_proxx"/>'), "unknown parent link 'f2_proxx'"),
    "prismatic": (('name="th_j2" type="continuous"', 'name="th_j2" type="prismatic"'),
                  "joint 'th_j2': unsupported joint type 'prismatic'"),
    "no_limit": (('<limit lower="-0.1" upper="1.5" effort="1" velocity="1"/>', ""),
                 "joint 'f2_j1': revolute joint has no <limit>"),
    "cycle": (('<parent link="palm"/><child link="f2_prox"/>', '<parent link="f2_tip"/><child link="f2_prox"/>'),
              "cycle"),
    "two_parents": (('<child link="f2_tip"/>', '<child link="th_dist"/>'), "already the child"),
    "mimic_offset": (('multiplier="0.9" offset="0"', 'multiplier="0.9" offset="0.1"'), "mimic offset"),
    "bad_number": (('<box size="0.08 0.02 0.08"/>', '<box size="0.08 zero 0.08"/>'), "cannot parse numbers"),
}


@pytest.mark.parametrize("case", sorted(BAD_URDFS))
def test_malformed_urdfs_are_clean_input_errors(tmp_path, case):
    edit, needle = BAD_URDFS[case]
    text = TOY_URDF.replace(*edit) if isinstance(edit, tuple) else edit
    assert text != TOY_URDF
    path = tmp_path / f"{case}.urdf"
    path.write_text(text)
    with pytest.raises(InputError) as e:
        read_urdf(str(path), root_link="palm")
    msg = str(e.value)
    assert f"{case}.urdf" in msg and "\n" not in msg, msg
    assert needle in msg, msg


def test_several_roots_need_root_link(tmp_path):
    start = TOY_URDF.index('<joint name="th_j1"')
    text = TOY_URDF[:start] + TOY_URDF[TOY_URDF.index("</joint>", start) + len("</joint>"):]  # th_prox: a 2nd root
    path = tmp_path / "two_roots.urdf"
    path.write_text(text)
    with pytest.raises(InputError, match=r"two_roots.urdf: URDF has several root links \('palm', 'th_prox'\)"):
        read_urdf(str(path))
    assert read_urdf(str(path), root_link="palm")["link_names"][-1] == "f2_tip"


def test_missing_urdf_file(tmp_path):
    with pytest.raises(InputError, match="URDF file not found"):
        read_urdf(str(tmp_path / "nope.urdf"))


def test_cli_reports_a_bad_urdf_in_one_line(tmp_path, capsys):
    from dgn_warp.cli import main

    spec = _write_hand(tmp_path, TOY_URDF.replace('name="th_j2" type="continuous"', 'name="th_j2" type="prismatic"'),
                       name="broken_hand.urdf", with_mesh=False)
    out = tmp_path / "o.usda"
    rc = main(["synth", "--hand", str(spec), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert rc == 2, err
    assert len(lines) == 1 and "broken_hand.urdf" in lines[0] and "prismatic" in lines[0], err
    assert "Traceback" not in err and not out.exists()
