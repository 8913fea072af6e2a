"""The built-in hands whose files come from optional pip packages (allegro, allegro_left, leap, ability, schunk_svh,
inspire, inspire_left).

Each test needs its hand's package, so nothing here is skipped: a missing package fails the test. The test extra
installs them all (``pip install -e '.[test]'`` pulls in ``dgn-warp[hands]``) but robosuite (the Inspire hands),
which cannot be an extra (its mink==0.0.5 needs numpy<2); the README's test command, which CI runs, installs it
with ``pip install --no-deps 'robosuite>=1.5,<2'``.
"""

import importlib.metadata
import json
import os

import numpy as np
import pytest

from dgn_warp.hands import GeomType, load_hand
from dgn_warp.hands.builtin import BUILTIN, main as builtin_main
from dgn_warp.hands.kinematics import link_transforms, quat_to_matrix

import dgn_warp.hands as hands_package  # noqa: E402

HANDS_DIR = os.path.dirname(os.path.abspath(hands_package.__file__))


HANDS = list(BUILTIN)


@pytest.mark.parametrize("name", HANDS)
def test_spec_is_up_to_date_and_records_its_source(name):
    b = BUILTIN[name]
    spec = json.load(open(os.path.join(HANDS_DIR, name, "hand.json")))
    assert builtin_main([name, "--check"]) == 0  # the stored spec equals a fresh spec_for(name)
    src = spec["source"]
    dist = importlib.metadata.distribution(b.distribution)
    assert src["distribution"] == b.distribution and src["version"] == dist.version and src["path"] == b.file
    meta = dist.metadata
    declared = " ".join([meta.get("License-Expression") or "", *(meta.get_all("Classifier") or [])])
    for f in dist.files or []:  # robosuite declares its license only in its LICENSE file
        if ".dist-info" in str(f) and os.path.basename(str(f)).startswith("LICENSE"):
            declared += " " + f.read_text().splitlines()[0]
    assert src["license"] in declared or src["license"].split("-")[0] in declared, declared
    assert os.path.isfile(dist.locate_file(b.file))


URDF_HANDS = [p for p in HANDS if BUILTIN[p].file.endswith(".urdf")]
MJCF_HANDS = [p for p in HANDS if BUILTIN[p].file.endswith(".xml")]


@pytest.mark.parametrize("name", MJCF_HANDS)
def test_fk_matches_mujoco_on_random_poses(name):
    import mujoco

    hand = load_hand(name, visuals=False)
    model = mujoco.MjModel.from_xml_path(hand.source)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    root = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, hand.link_names[0])
    for _ in range(3):
        q = rng.uniform(hand.joint_lower, hand.joint_upper)
        for name_j, v in zip(hand.joint_names, q):
            data.qpos[model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name_j)]] = v
        mujoco.mj_kinematics(model, data)
        R0, p0 = data.xmat[root].reshape(3, 3), data.xpos[root]
        R, p = link_transforms(hand, q)
        for i, link in enumerate(hand.link_names):
            b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, link)
            np.testing.assert_allclose(R0.T @ data.xmat[b].reshape(3, 3), R[i], atol=1e-6, err_msg=link)
            np.testing.assert_allclose(R0.T @ (data.xpos[b] - p0), p[i], atol=1e-6, err_msg=link)


@pytest.mark.parametrize("name", URDF_HANDS)
def test_fk_matches_yourdfpy_on_random_poses(name):
    import yourdfpy
    hand = load_hand(name, visuals=False)
    robot = yourdfpy.URDF.load(hand.source, load_meshes=False, build_collision_scene_graph=False,
                               load_collision_meshes=False)
    rng = np.random.default_rng(0)
    root = hand.link_names[0]
    for _ in range(3):
        q = rng.uniform(hand.joint_lower, hand.joint_upper)
        robot.update_cfg(dict(zip(hand.joint_names, q)))
        R, p = link_transforms(hand, q)
        for i, link in enumerate(hand.link_names):
            T = robot.get_transform(frame_to=link, frame_from=root)
            np.testing.assert_allclose(T[:3, :3], R[i], atol=1e-8, err_msg=link)
            np.testing.assert_allclose(T[:3, 3], p[i], atol=1e-8, err_msg=link)


def _surface_distance(hand, k):
    best = np.inf
    for g in np.flatnonzero(hand.geom_link == hand.contact_link[k]):
        local = quat_to_matrix(hand.geom_quat[g]).T @ (hand.contact_point[k] - hand.geom_pos[g])
        s = hand.geom_size[g]
        if hand.geom_type[g] == GeomType.BOX:
            d = np.abs(local) - s
            dist = np.linalg.norm(np.maximum(d, 0)) + min(d.max(), 0)
        else:
            h = s[1] if hand.geom_type[g] == GeomType.CAPSULE else 0.0
            dist = np.linalg.norm(local - [0, 0, np.clip(local[2], -h, h)]) - s[0]
        best = min(best, abs(dist))
    return best


@pytest.mark.parametrize("name", HANDS)
def test_candidates_on_the_surface_and_canonical_pose_free(name):
    hand = load_hand(name, visuals=False)
    assert len(hand.contact_link) == 100 and 0 in set(hand.contact_link.tolist())  # the palm carries some
    assert max(_surface_distance(hand, k) for k in range(len(hand.contact_link))) < 1e-5
    R, p = link_transforms(hand, hand.canonical_joints)
    c = np.einsum("kij,kj->ki", R[hand.sphere_link], hand.sphere_center) + p[hand.sphere_link]
    a, b = hand.sphere_pairs.T
    assert (hand.sphere_radius[a] + hand.sphere_radius[b] - np.linalg.norm(c[a] - c[b], axis=1)).max() <= 0
    assert np.all(hand.canonical_joints >= hand.joint_lower) and np.all(hand.canonical_joints <= hand.joint_upper)


def test_allegro_facts_from_its_urdf():
    hand = load_hand("allegro", visuals=False)
    assert hand.num_joints == 16 and hand.link_names[0] == "palm_link" and len(hand.link_names) == 17
    i = hand.joint_names.index("joint_1.0")
    assert (hand.joint_lower[i], hand.joint_upper[i]) == (-0.196, 1.61)
    np.testing.assert_allclose(hand.palm_normal, [1, 0, 0], atol=1e-9)
    # the fingertip spheres (r = 12 mm on fixed tip links) are merged into the distal links, 26.7 mm out
    g = [k for k in range(len(hand.geom_link)) if hand.geom_type[k] == GeomType.SPHERE
         and hand.link_names[hand.geom_link[k]] == "link_3.0"][0]
    np.testing.assert_allclose(hand.geom_pos[g], [0, 0, 0.0267], atol=1e-12)
    assert hand.geom_size[g][0] == 0.012
    assert len(load_hand("allegro").visuals) == 21  # every link's STL, the merged tips' included


def test_schunk_svh_facts_from_its_mjcf():
    hand = load_hand("schunk_svh", visuals=False)
    # right_gripper, hand_mount, base_link, e1 and the tip bodies (sites only) merge: 31 bodies, 21 links
    assert hand.num_joints == 20 and len(hand.link_names) == 21 and hand.link_names[0] == "right_gripper"
    assert hand.couplings == ()  # robosuite-models drives all 20 joints on their own
    i = hand.joint_names.index("right_hand_Thumb_Opposition")
    assert (hand.joint_lower[i], hand.joint_upper[i]) == (0.0, 0.9879)
    kept = [n for n in hand.geom_names if "_fitted" not in n]  # the file's boxes and spheres, the rest fitted
    assert len(kept) == 13 and "right_hand_base_link_collision" in kept
    g = hand.geom_names.index("right_hand_virtual_l_collision")
    assert hand.geom_type[g] == GeomType.SPHERE and hand.geom_size[g][0] == 0.01


def test_leap_collapses_the_onshape_tree():
    hand = load_hand("leap")
    assert hand.num_joints == 16 and len(hand.link_names) == 17  # 108 links, 91 fixed joints merged
    # one primitive per link fitted to its visual meshes, some cut into parts (the palm's among them) where one
    # reached into a non-adjacent link in the canonical pose
    assert set(hand.geom_link.tolist()) == set(range(17)) and all("_fitted" in n for n in hand.geom_names)
    assert any(n.startswith("root_fitted_part") for n in hand.geom_names) and len(hand.geom_names) > 17
    assert len(hand.visuals) == 103
    # every visual mesh vertex lies inside (or within 1 mm of) the bounding box of one of its link's primitives
    for v in hand.visuals[::10]:
        excess = np.full(len(v.vertices), np.inf)
        for g in np.flatnonzero(hand.geom_link == v.link):
            local = (v.vertices - hand.geom_pos[g]) @ quat_to_matrix(hand.geom_quat[g])
            s = hand.geom_size[g]
            half = s if hand.geom_type[g] == GeomType.BOX else np.array([s[0], s[0], s[0] + s[1]])
            excess = np.minimum(excess, (np.abs(local) - half).max(axis=1))
        assert np.all(excess <= 1e-3), v.name


@pytest.mark.parametrize("name", ["inspire", "inspire_left"])
def test_inspire_facts_from_its_mjcf(name):
    hand = load_hand(name, visuals=False)
    side = "r" if name == "inspire" else "l"
    # the worldbody's hand body, its eef site body and the palm body merge into the root: 13 links, 12 hinges
    assert hand.num_joints == 12 and len(hand.link_names) == 13
    assert hand.link_names[0] == ("right_hand" if side == "r" else "left_hand") and hand.couplings == ()
    i = hand.joint_names.index(f"joint_{side}_index_distal")
    assert (hand.joint_lower[i], hand.joint_upper[i]) == (0.0, 1.82)
    assert all("_fitted" in n for n in hand.geom_names)  # every collision geom of the file is a mesh
    spec = json.load(open(os.path.join(HANDS_DIR, name, "hand.json")))
    assert spec["source"]["license"] == "MIT" and spec["install"].startswith("pip install --no-deps")


@pytest.mark.parametrize("name", ["inspire", "inspire_left"])
def test_inspire_palm_normal_is_the_fingers_closing_direction(name):
    # The Inspire's thumb has 4 of its 12 joints and turns across the palm as it closes: in a plain mean over the
    # finger geometry's closing motion it tilted the palm normal 34 deg toward itself. The four fingers' tips move
    # along the normal when their proximal joints close from the open pose.
    side = "r" if name == "inspire" else "l"
    hand = load_hand(name, visuals=False)
    q0 = np.clip(np.zeros(hand.num_joints), hand.joint_lower, hand.joint_upper)
    q1 = q0.copy()
    fingers = ("index", "middle", "ring", "pinky")
    for f in fingers:
        q1[hand.joint_names.index(f"joint_{side}_{f}_proximal")] += 0.1
    (_, p0), (_, p1) = link_transforms(hand, q0), link_transforms(hand, q1)
    for f in fingers:
        li = hand.link_names.index(f"{side}_{f}_distal")
        m = (p1[li] - p0[li]) / np.linalg.norm(p1[li] - p0[li])
        assert m @ hand.palm_normal > np.cos(np.radians(10)), (f, m, hand.palm_normal)
    spec = json.load(open(os.path.join(HANDS_DIR, name, "hand.json")))
    assert f"left out: {side}_thumb_proximal_1" in spec["onboarding"]["derived"]["palm_normal"]


# Hands whose filter pass rate on the mug is known to be near zero at 3000 steps (0-2 of 16, depending on the seed,
# and for the Inspire hands on the Warp version: inspire_left kept 1 of 16 at the newest versions and 0 at the lower
# bounds): experimental (README, "The hand").
LOW_PASS_RATE = {"ability", "schunk_svh", "inspire", "inspire_left"}


@pytest.mark.parametrize("name", HANDS)
def test_short_synthesis_passes_some_grasps_and_validation_runs(name):
    from dgn_warp.annealing import AnnealingConfig
    from dgn_warp.config import SynthesisConfig
    from dgn_warp.objects import load_object
    from dgn_warp.pipeline.synthesizer import synthesize
    from dgn_warp.pipeline.validator import validate_grasps
    from dgn_warp.validation import ValidationConfig

    hand = load_hand(name, visuals=False)
    obj = load_object("mug", scale=0.1)
    # 32 grasps: LEAP keeps 10-20 % at 3000 steps, so 16 kept none at some seeds (0 of 16 at seed 0 once E_pen's
    # points came from their own stream); 32 keep none at 15 % with probability 0.006
    res = synthesize(hand, obj, SynthesisConfig(num_grasps=32, seed=0, annealing=AnnealingConfig(steps=3000)),
                     device="cpu", progress=False)
    g = res.grasps
    assert np.isfinite(g.energy).all()
    if name in LOW_PASS_RATE:  # known shortfall (README, "The hand"): check the pipeline runs, on the best grasps
        candidates = np.arange(len(g))
    else:
        assert g.passed_filter.sum() >= 1, f"{name}: no grasp of 32 passed the filter in 3000 steps"
        candidates = np.flatnonzero(g.passed_filter)
    # the 4 lowest-energy candidates: the penetration gate may turn one away (a grasp off the filter can be 2 mm
    # deep), and then it is not simulated and keeps NaN displacements, as Validator.validate documents
    best = candidates[np.argsort(g.energy[candidates])[:4]]
    mask = np.zeros(len(g), bool)
    mask[best] = True
    out = validate_grasps(hand, obj, g, device="cpu", progress=False, mask=mask)
    assert np.isfinite(out.max_penetration[best]).all()
    gate = out.max_penetration[best] <= ValidationConfig().max_penetration
    assert gate.any(), f"{name}: the penetration gate turned away all of {len(best)} grasps"
    assert np.isfinite(out.object_displacement[best[gate]]).all()
    assert np.isnan(out.object_displacement[best[~gate]]).all()
