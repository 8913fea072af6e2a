"""The .npy layouts of other hands' tools: the reference's allegro branch (qpos dicts with the Allegro URDF's joint
names, the root at its base link = our palm_link) and Get a Grip's config dicts (batched trans, rot,
joint_angles and the evaled keys)."""

import numpy as np
import pytest

from dgn_warp.cli import main
from dgn_warp.errors import InputError
from dgn_warp.energy_terms import ENERGY_TERMS
from dgn_warp.grasps import GraspSet
from dgn_warp.hands import load_hand
from dgn_warp.hands.kinematics import link_transforms, matrix_to_wxyz, wxyz_to_matrix
from dgn_warp.grasp_file_fields import euler_sxyz_to_matrix
from dgn_warp.reference_format import (ReferenceLayout, load_reference, save_reference,
                                       to_reference)

# the allegro branch's grasp_generation/main.py: translation_names, rot_names and joint_names of its qpos dicts
ALLEGRO_BRANCH_KEYS = ({"WRJTx", "WRJTy", "WRJTz", "WRJRx", "WRJRy", "WRJRz"}
                       | {f"joint_{i}.0" for i in range(16)})


def _grasps(hand, n=5, seed=0, validated=False):
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    g = GraspSet(hand=hand.name, joint_names=hand.joint_names,
                 root_position=rng.uniform(-0.2, 0.2, (n, 3)).astype(np.float32),
                 root_orientation=matrix_to_wxyz(wxyz_to_matrix(q)).astype(np.float32),
                 joint_positions=rng.uniform(hand.joint_lower, hand.joint_upper, (n, hand.num_joints)).astype(
                     np.float32),
                 energy=rng.uniform(0, 1, n).astype(np.float32),
                 terms={k: rng.uniform(0, 1, n).astype(np.float32) for k in ENERGY_TERMS},
                 passed_filter=np.ones(n, bool))
    if validated:
        g.object_displacement[:] = rng.uniform(0, 0.05, n)
        g.sim_success_strict[:] = [True, False, True, True, False][:n]
        g.max_penetration[:] = [0.0005, 0.0002, 0.003, 0.0, 0.0001][:n]
    return g


@pytest.fixture(scope="module")
def allegro():
    return load_hand("allegro", visuals=False)


def test_allegro_npy_has_the_allegro_branch_keys_and_its_root_frame(allegro):
    import yourdfpy

    g = _grasps(allegro)
    entries = to_reference(g, 0.1)
    assert all(set(e["qpos"]) == ALLEGRO_BRANCH_KEYS for e in entries)
    # read as the branch does: R from the sxyz Euler angles, T, and the URDF's FK below its root link
    robot = yourdfpy.URDF.load(allegro.source, load_meshes=False, build_collision_scene_graph=False,
                               load_collision_meshes=False)
    assert robot.base_link == "palm_link" == allegro.link_names[0]
    for i, e in enumerate(entries):
        qpos = e["qpos"]
        R = euler_sxyz_to_matrix([qpos["WRJRx"], qpos["WRJRy"], qpos["WRJRz"]])[0]
        t = np.array([qpos["WRJTx"], qpos["WRJTy"], qpos["WRJTz"]])
        robot.update_cfg({k: v for k, v in qpos.items() if k.startswith("joint_")})
        Rl, pl = link_transforms(allegro, g.joint_positions[i], wxyz_to_matrix(g.root_orientation[i]),
                                 g.root_position[i])
        for li, link in enumerate(allegro.link_names):
            T = robot.get_transform(frame_to=link, frame_from="palm_link")
            np.testing.assert_allclose(R @ T[:3, 3] + t, pl[li], atol=2e-6, err_msg=link)


def test_config_dict_round_trip_keeps_every_number(allegro, tmp_path):
    g = _grasps(allegro, validated=True)
    path = save_reference(str(tmp_path / "mug_0_1000.npy"), g, 0.1, layout=ReferenceLayout.CONFIG_DICT)
    d = np.load(path, allow_pickle=True).item()
    assert d["trans"].shape == (5, 3) and d["rot"].shape == (5, 3, 3) and d["joint_angles"].shape == (5, 16)
    np.testing.assert_allclose(d["rot"] @ d["rot"].transpose(0, 2, 1), np.broadcast_to(np.eye(3), (5, 3, 3)),
                               atol=1e-6)
    assert list(d["joint_names"]) == [f"joint_{i}.0" for i in range(16)]
    np.testing.assert_array_equal(d["passed_simulation"], [1, 0, 1, 1, 0])
    np.testing.assert_array_equal(d["passed_penetration_threshold"], [1, 1, 0, 1, 1])
    np.testing.assert_array_equal(d["passed_eval"], [1, 0, 0, 1, 0])
    back, scales = load_reference(path, allegro)
    np.testing.assert_allclose(scales, 0.1)
    np.testing.assert_allclose(back.root_position, g.root_position, atol=1e-7)
    np.testing.assert_allclose(wxyz_to_matrix(back.root_orientation), wxyz_to_matrix(g.root_orientation), atol=1e-6)
    np.testing.assert_allclose(back.joint_positions, g.joint_positions, atol=1e-7)
    np.testing.assert_array_equal(back.sim_success_strict, g.sim_success_strict)
    np.testing.assert_allclose(back.max_penetration, g.max_penetration)
    np.testing.assert_allclose(back.terms["E_fc"], g.terms["E_fc"])


def test_get_a_grip_file_without_our_keys_reads_in_the_hands_joint_order(allegro, tmp_path):
    g = _grasps(allegro, n=3)
    d = {"trans": np.asarray(g.root_position, np.float64), "rot": wxyz_to_matrix(g.root_orientation),
         "joint_angles": np.asarray(g.joint_positions, np.float64), "passed_simulation": np.array([1.0, 0.0, 1.0]),
         "penetration": np.array([0.0, 0.002, 0.0005])}
    path = tmp_path / "theirs.npy"
    np.save(path, d, allow_pickle=True)
    back, scales = load_reference(str(path), allegro)
    np.testing.assert_allclose(back.joint_positions, g.joint_positions, atol=1e-7)
    np.testing.assert_array_equal(back.sim_success_strict, [True, False, True])
    np.testing.assert_allclose(back.max_penetration, [0.0, 0.002, 0.0005])
    assert np.isnan(scales).all()  # Get a Grip keeps the scale in the file name
    with pytest.raises(InputError, match="16 joints, the hand has 22"):
        load_reference(str(path), load_hand("shadow", visuals=False))


def test_cli_converts_a_stage_to_a_config_dict_and_back(allegro, tmp_path):
    from dgn_warp.objects import load_object
    from dgn_warp.stages import read_grasp_stage, write_grasp_stage

    obj = load_object("sphere", scale=0.05)
    g = _grasps(allegro, n=3)
    stage = tmp_path / "a.usda"
    write_grasp_stage(str(stage), g, hand=allegro, obj=obj)
    npy = tmp_path / "a.npy"
    assert main(["convert", str(stage), str(npy), "--layout", "config-dict"]) == 0
    assert set(np.load(npy, allow_pickle=True).item()) >= {"trans", "rot", "joint_angles"}
    back = tmp_path / "b.usda"
    assert main(["convert", str(npy), str(back), "--hand", "allegro", "--object", "sphere"]) == 0
    h = read_grasp_stage(str(back)).grasps
    np.testing.assert_allclose(h.joint_positions, g.joint_positions, atol=1e-6)
