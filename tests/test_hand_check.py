"""`dgn-warp hand check`: the built-in hands pass (the Inspire's one known 2 mm overlap excepted), and specs broken on purpose
fail the check that looks at what was broken, with exit code 1; bad input exits 2."""

import dataclasses
import json

import numpy as np
import pytest

from dgn_warp.cli import main
from dgn_warp.hands import builtin_hands, load_hand, read_spec
from dgn_warp.hands.check import check_hand, primitive_penetration
from dgn_warp.hands.check_config import CheckConfig
from dgn_warp.hands.check_fk import check_fk
from dgn_warp.hands.kinematics import link_transforms
from test_hand_add import _write_box_hand


@pytest.mark.parametrize("name", builtin_hands())
def test_builtin_hands_pass(name):
    hand, results = check_hand(name)
    assert [r.name for r in results] == ["FK vs yourdfpy" if name in ("allegro", "allegro_left", "leap")
                                         else "FK vs MuJoCo", "candidates on surface", "canonical pose: primitives",
                                         "canonical pose: E_spen", "joint limits", "couplings"]
    failed = {r.name: r.detail for r in results if not r.passed}
    if name == "inspire":
        # known: the palm's fitted boxes, cut into parts where one box reached 16 mm into the thumb's second link,
        # still reach 2 mm into it (the cuts stop where no single cut makes the overlap shallower)
        detail = failed.get("canonical pose: primitives", "")
        assert list(failed) == ["canonical pose: primitives"] and "r_thumb_proximal_2" in detail, failed
        assert float(detail.split("deepest ")[1].split(" mm")[0]) < 2.5
    else:
        assert failed == {}
    assert "couplings" in results[-1].name and (name != "shadow" or results[-1].detail.startswith("4 couplings"))


@pytest.fixture()
def box_spec(tmp_path):
    urdf = _write_box_hand(tmp_path / "boxhand")
    spec = tmp_path / "boxhand.json"
    assert main(["hand", "add", str(urdf), "--name", "boxhand", "--out", str(spec)]) == 0
    return spec


def _broken(spec_path, tmp_path, edit):
    spec = json.loads(spec_path.read_text())
    edit(spec)
    out = tmp_path / "broken.json"
    out.write_text(json.dumps(spec))
    return out


def _run_check(path, capsys):
    rc = main(["hand", "check", str(path)])
    captured = capsys.readouterr()
    rows = {line[:28].strip(): line[28:32] for line in captured.out.splitlines()[1:]}
    return rc, rows, captured


def test_added_hand_passes(box_spec, capsys):
    rc, rows, _ = _run_check(box_spec, capsys)
    assert rc == 0 and set(rows.values()) == {"pass"} and len(rows) == 6


def test_candidate_moved_off_the_surface_fails(box_spec, tmp_path, capsys):
    def edit(spec):
        spec["generated"]["contact_points"][3][1] -= 0.002  # 2 mm off its primitive

    rc, rows, out = _run_check(_broken(box_spec, tmp_path, edit), capsys)
    assert rc == 1 and rows["candidates on surface"] == "FAIL" and rows["FK vs yourdfpy"] == "pass"
    assert "first #3" in out.out and "candidates on surface" in out.err


def test_candidate_with_an_inward_normal_fails(box_spec, tmp_path, capsys):
    def edit(spec):
        spec["generated"]["contact_normals"][0] = [-v for v in spec["generated"]["contact_normals"][0]]

    rc, rows, _ = _run_check(_broken(box_spec, tmp_path, edit), capsys)
    assert rc == 1 and rows["candidates on surface"] == "FAIL"


def test_primitive_reaching_into_the_palm_fails(box_spec, tmp_path, capsys):
    hand = load_hand(str(box_spec), visuals=False)
    R, p = link_transforms(hand, hand.canonical_joints)
    li = hand.link_names.index("th_dist")  # not adjacent to the palm: th_prox lies between
    inside_palm = R[li].T @ (np.array([0.0, 0.0, 0.01]) - p[li])  # a point in the palm box, in th_dist's frame

    def edit(spec):
        spec["fitted_collision"].append({"link": "th_dist", "name": "stray", "type": "sphere",
                                         "pos": inside_palm.tolist(), "quat": [0, 0, 0, 1], "size": [0.004, 0, 0]})

    rc, rows, out = _run_check(_broken(box_spec, tmp_path, edit), capsys)
    assert rc == 1 and rows["canonical pose: primitives"] == "FAIL" and rows["candidates on surface"] == "pass"
    assert "stray into palm" in out.out or "into stray" in out.out


def test_overlapping_sphere_pair_fails(box_spec, tmp_path, capsys):
    hand = load_hand(str(box_spec), visuals=False)
    a, b = hand.sphere_pairs[0]

    def edit(spec):  # sphere a grows to reach sphere b in the canonical pose
        spec["generated"]["sphere_radii"][int(a)] = 0.2

    rc, rows, _ = _run_check(_broken(box_spec, tmp_path, edit), capsys)
    assert rc == 1 and rows["canonical pose: E_spen"] == "FAIL"


def test_canonical_pose_breaking_a_coupling_fails(box_spec, tmp_path, capsys):
    def edit(spec):  # f2_j2 mimics f2_j1 (tolerance 0.01 rad)
        spec["canonical_pose"]["f2_j2"] = spec["canonical_pose"]["f2_j1"] + 0.3

    rc, rows, out = _run_check(_broken(box_spec, tmp_path, edit), capsys)
    assert rc == 1 and rows["couplings"] == "FAIL" and "0.3 rad off" in out.out


def test_fk_disagreeing_with_the_reference_fails(box_spec):
    spec, path = read_spec(str(box_spec))
    hand = load_hand(str(box_spec), visuals=False)
    assert check_fk(hand, spec, path).passed
    off = np.array(hand.link_offset_pos)
    off[2] += [0, 0, 1e-4]  # f1_prox 0.1 mm out of place
    bad = check_fk(dataclasses.replace(hand, link_offset_pos=off), spec, path, CheckConfig(fk_poses=2))
    assert not bad.passed and "at f1_prox" in bad.detail  # its error is largest where it is put wrong


def test_penetration_is_measured_to_the_sample_spacing():
    hand = load_hand("allegro", visuals=False)
    q = np.array(hand.canonical_joints)
    q[hand.joint_names.index("joint_0.0")] = hand.joint_upper[hand.joint_names.index("joint_0.0")]
    q[hand.joint_names.index("joint_4.0")] = hand.joint_lower[hand.joint_names.index("joint_4.0")]
    depth, pair = primitive_penetration(hand, q, 0.0005)  # index and middle fingers spread into each other
    assert depth > 0.001 and {hand.geom_names[g][:6] for g in pair} <= {"link_1", "link_2", "link_3", "link_5",
                                                                        "link_6", "link_7"}


def test_bad_input_exits_2(tmp_path, capsys):
    assert main(["hand", "check", "nosuch"]) == 2
    assert "unknown hand" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    bad.write_text("[1, 2]")
    assert main(["hand", "check", str(bad)]) == 2
    assert "must be a JSON object" in capsys.readouterr().err
