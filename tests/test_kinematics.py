"""Forward kinematics against MuJoCo's own kinematics on the same MJCF."""

import os
import shutil

import numpy as np
import warp as wp

from dgn_warp.hand_arrays import HandArrays
from dgn_warp.kernels.fk import forward_kinematics
from dgn_warp.pose import pose_vectors


def _mujoco_model(tmp_path, hand):
    import mujoco

    src = os.path.dirname(hand.source)  # .../envs/assets/hand
    work = tmp_path / "hand"
    shutil.copytree(src, work)
    shutil.copytree(os.path.join(src, "..", "stls"), tmp_path / "stls")
    xml = f"""<mujoco><compiler angle="radian" meshdir="{tmp_path}/stls/hand"/>
      <include file="shared.xml"/><asset><include file="shared_asset.xml"/></asset>
      <worldbody><include file="robot.xml"/></worldbody></mujoco>"""
    (work / "main.xml").write_text(xml)
    return mujoco.MjModel.from_xml_path(str(work / "main.xml"))


def test_fk_matches_mujoco(tmp_path, shadow, device):
    import mujoco

    model = _mujoco_model(tmp_path, shadow)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(1)
    n = 16
    q = rng.uniform(shadow.joint_lower, shadow.joint_upper, size=(n, shadow.num_joints))
    # random root poses too: the kernel's root frame is the pose's translation and 6D rotation
    from dgn_warp.hands.kinematics import quat_to_matrix

    qr = rng.normal(size=(n, 4))
    qr /= np.linalg.norm(qr, axis=1, keepdims=True)
    R0 = quat_to_matrix(qr)
    t0 = rng.normal(size=(n, 3)) * 0.1
    pose = pose_vectors(t0, R0, q)

    h = HandArrays.upload(shadow, device)
    L = shadow.num_links
    link_rot = wp.zeros((n, L), dtype=wp.mat33, device=device)
    link_pos = wp.zeros((n, L), dtype=wp.vec3, device=device)
    wp.launch(forward_kinematics, dim=(n, L), device=device,
              inputs=[h.link_chain, h.offset_rot, h.offset_pos, h.link_joint, h.joint_axis, h.joint_anchor,
                      wp.array(pose, dtype=float, device=device)], outputs=[link_rot, link_pos])
    R = link_rot.numpy()
    p = link_pos.numpy()

    body_ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, nm) for nm in shadow.link_names]
    jnt_adr = [model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, nm)] for nm in shadow.joint_names]
    assert min(body_ids) >= 0 and len(jnt_adr) == 22
    for g in range(n):
        data.qpos[:] = 0
        data.qpos[jnt_adr] = q[g]
        mujoco.mj_kinematics(model, data)
        palm_R = data.xmat[body_ids[0]].reshape(3, 3)
        palm_p = data.xpos[body_ids[0]]
        for li, b in enumerate(body_ids):
            rel_R = palm_R.T @ data.xmat[b].reshape(3, 3)
            rel_p = palm_R.T @ (data.xpos[b] - palm_p)
            want_p = R0[g] @ rel_p + t0[g]
            want_R = R0[g] @ rel_R
            assert np.abs(p[g, li] - want_p).max() < 1e-5, (g, shadow.link_names[li])
            assert np.abs(R[g, li] - want_R).max() < 1e-5, (g, shadow.link_names[li])
