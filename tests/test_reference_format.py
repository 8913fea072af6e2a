"""DexGraspNet's grasp files: Euler conventions and round trips."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dgn_warp.errors import InputError
from dgn_warp.energy_terms import ENERGY_TERMS
from dgn_warp.grasps import GraspSet
from dgn_warp.grasp_file_fields import euler_sxyz_to_matrix, matrix_to_euler_sxyz
from dgn_warp.reference_format import (load_reference, save_reference,
                                       to_reference)


def test_euler_convention_matches_scipy_extrinsic_xyz():
    rng = np.random.default_rng(0)
    e = rng.uniform(-np.pi, np.pi, size=(50, 3)) * [1, 0.49, 1]
    np.testing.assert_allclose(euler_sxyz_to_matrix(e), Rotation.from_euler("xyz", e).as_matrix(), atol=1e-12)
    R = Rotation.random(50, random_state=1).as_matrix()
    np.testing.assert_allclose(euler_sxyz_to_matrix(matrix_to_euler_sxyz(R)), R, atol=1e-9)


def test_round_trip_through_a_reference_file(tmp_path, shadow):
    rng = np.random.default_rng(3)
    n = 5
    q = Rotation.random(n, random_state=2).as_quat()  # xyzw
    g = GraspSet(hand="shadow", joint_names=shadow.joint_names,
                 root_position=rng.normal(size=(n, 3)).astype(np.float32) * 0.1,
                 root_orientation=np.concatenate([q[:, 3:], q[:, :3]], 1).astype(np.float32),
                 joint_positions=rng.uniform(shadow.joint_lower, shadow.joint_upper, (n, 22)).astype(np.float32),
                 energy=np.zeros(n, np.float32), terms={k: np.zeros(n, np.float32) for k in ENERGY_TERMS},
                 passed_filter=np.ones(n, bool))
    entries = to_reference(g, 0.08)
    assert set(entries[0]["qpos"]) >= {"WRJTx", "WRJRz", "robot0:FFJ3", "robot0:THJ0"}
    path = save_reference(str(tmp_path / "grasps.npy"), g, 0.08)
    back, scales = load_reference(path, shadow)
    np.testing.assert_allclose(scales, 0.08)
    np.testing.assert_allclose(back.root_position, g.root_position, atol=1e-6)
    np.testing.assert_allclose(back.joint_positions, g.joint_positions, atol=1e-6)
    dots = np.abs(np.sum(back.root_orientation * g.root_orientation, axis=1))  # q and -q are the same rotation
    np.testing.assert_allclose(dots, 1.0, atol=1e-5)


def test_bad_reference_files(tmp_path, shadow):
    with pytest.raises(InputError, match="not found"):
        load_reference(str(tmp_path / "none.npy"), shadow)
    bad = tmp_path / "bad.npy"
    bad.write_bytes(b"garbage")
    with pytest.raises(InputError, match="bad.npy"):
        load_reference(str(bad), shadow)
    wrong = tmp_path / "wrong.npy"
    np.save(wrong, np.array([{"scale": 0.1, "qpos": {"WRJTx": 0.0}}], dtype=object), allow_pickle=True)
    with pytest.raises(InputError, match="entry 0"):
        load_reference(str(wrong), shadow)


def test_cli_converts_both_ways(tmp_path):
    from dgn_warp.cli import main
    from dgn_warp.stages import read_grasp_stage

    stage = tmp_path / "g.usda"
    assert main(["synth", "--object", "box", "--num", "2", "--steps", "5", "--out", str(stage), "--quiet"]) == 0
    npy = tmp_path / "g.npy"
    assert main(["convert", str(stage), str(npy)]) == 0
    back = tmp_path / "back.usda"
    assert main(["convert", str(npy), str(back), "--object", "box"]) == 0
    a = read_grasp_stage(str(stage)).grasps
    back_stage = read_grasp_stage(str(back))
    b = back_stage.grasps
    np.testing.assert_allclose(a.joint_positions, b.joint_positions, atol=1e-6)
    np.testing.assert_allclose(a.root_position, b.root_position, atol=1e-6)
    assert back_stage.obj.scale == pytest.approx(0.1)
