"""The hand description: MJCF facts, generated contact candidates and spheres, canonical pose, errors."""

import json
import os

import numpy as np
import pytest

from dgn_warp.errors import InputError
from dgn_warp.hands import GeomType, load_hand
from dgn_warp.hands.generate import main as generate_main
from dgn_warp.hands.kinematics import link_transforms, quat_to_matrix

import dgn_warp.hands as hands_package  # noqa: E402

HANDS_DIR = os.path.dirname(os.path.abspath(hands_package.__file__))


def test_shadow_matches_its_mjcf(shadow):
    assert shadow.link_names[0] == "robot0:palm"
    assert shadow.num_joints == 22
    expected = ([f"robot0:{f}J{i}" for f in ("FF", "MF", "RF") for i in (3, 2, 1, 0)]
                + [f"robot0:LFJ{i}" for i in (4, 3, 2, 1, 0)] + [f"robot0:THJ{i}" for i in (4, 3, 2, 1, 0)])
    assert list(shadow.joint_names) == expected
    # limits and axes straight from the XML text
    import xml.etree.ElementTree as ET

    joints = {j.get("name"): j for j in ET.parse(shadow.source).iter("joint")}
    for i, name in enumerate(shadow.joint_names):
        lo, hi = (float(v) for v in joints[name].get("range").split())
        assert shadow.joint_lower[i] == pytest.approx(lo) and shadow.joint_upper[i] == pytest.approx(hi)
        axis = np.array([float(v) for v in joints[name].get("axis").split()])
        np.testing.assert_allclose(shadow.joint_axis[i], axis / np.linalg.norm(axis))
    assert len(shadow.visuals) > 0 and all(len(v.faces) > 0 for v in shadow.visuals)
    # the tendon couplings of the distal joints are read from the MJCF's fixed tendons
    assert len(shadow.couplings) == 4


def test_generated_data_is_up_to_date_and_deterministic(tmp_path):
    spec = os.path.join(HANDS_DIR, "shadow", "hand.json")
    assert generate_main([spec, "--check"]) == 0
    copy = tmp_path / "hand.json"
    data = json.load(open(spec))
    data["package"] = "gymnasium_robotics"
    data.pop("generated")
    copy.write_text(json.dumps(data))
    assert generate_main([str(copy)]) == 0
    assert json.load(open(copy))["generated"] == json.load(open(spec))["generated"]


def test_contact_candidates_lie_on_finger_capsules(shadow):
    assert len(shadow.contact_link) == 140
    counts = np.bincount(shadow.contact_link, minlength=shadow.num_links)
    assert sorted(set(counts[counts > 0].tolist())) == [10] and (counts > 0).sum() == 14
    assert 0 not in set(shadow.contact_link.tolist()), "no candidates on the palm"
    for k in range(len(shadow.contact_link)):
        li = shadow.contact_link[k]
        g = [i for i in range(len(shadow.geom_link)) if shadow.geom_link[i] == li and shadow.geom_type[i] == GeomType.CAPSULE][0]
        R = quat_to_matrix(shadow.geom_quat[g])
        local = R.T @ (shadow.contact_point[k] - shadow.geom_pos[g])
        r, h = shadow.geom_size[g][:2]
        z = np.clip(local[2], -h, h)
        assert abs(np.linalg.norm(local - [0, 0, z]) - r) < 2e-6
        np.testing.assert_allclose(np.linalg.norm(shadow.contact_normal[k]), 1.0, atol=1e-5)


def test_canonical_pose_is_valid(shadow):
    q = shadow.canonical_joints
    assert np.all(q >= shadow.joint_lower) and np.all(q <= shadow.joint_upper)
    for f, l, ratio, tol in shadow.couplings:
        assert abs(q[f] - ratio * q[l]) <= tol
    R, p = link_transforms(shadow, q)
    c = np.einsum("kij,kj->ki", R[shadow.sphere_link], shadow.sphere_center) + p[shadow.sphere_link]
    a, b = shadow.sphere_pairs.T
    overlap = shadow.sphere_radius[a] + shadow.sphere_radius[b] - np.linalg.norm(c[a] - c[b], axis=1)
    assert overlap.max() <= 0, "the canonical pose must be free of self-penetration"
    assert len(shadow.sphere_pairs) > 100


def test_hand_errors(tmp_path):
    with pytest.raises(InputError, match="octopus"):
        load_hand("octopus")
    with pytest.raises(InputError, match="not found"):
        load_hand(str(tmp_path / "none.json"))
    bad = tmp_path / "bad.json"
    bad.write_text("{")
    with pytest.raises(InputError, match="malformed"):
        load_hand(str(bad))
    nogen = tmp_path / "nogen.json"
    data = json.load(open(os.path.join(HANDS_DIR, "shadow",
                                       "hand.json")))
    data.pop("generated")
    nogen.write_text(json.dumps(data))
    with pytest.raises(InputError, match="generated"):
        load_hand(str(nogen))
