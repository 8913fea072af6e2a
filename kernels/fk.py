"""Batched forward kinematics.

Each thread computes one link of one grasp by walking that link's root-to-link chain, so the work is parallel over
``(n_grasp, n_link)`` and the loop has a compile-time bound (unrolled, hence differentiable with ``wp.Tape``).
"""

import warp as wp

from dgn_warp.pose import JOINTS_START, ROTATION_COLUMN_0, ROTATION_COLUMN_1, TRANSLATION

from .geometry import axis_angle_matrix, rot6d_to_matrix

MAX_CHAIN = wp.constant(8)  # longest root-to-link chain supported (ShadowHand: 6)
# the pose layout of dgn_warp.pose, as kernel constants
POSE_TRANSLATION = wp.constant(TRANSLATION.start)
POSE_ROTATION_COLUMN_0 = wp.constant(ROTATION_COLUMN_0.start)
POSE_ROTATION_COLUMN_1 = wp.constant(ROTATION_COLUMN_1.start)
POSE_JOINTS = wp.constant(JOINTS_START)


@wp.func
def pose_vec3(pose: wp.array2d[float], g: int, start: int) -> wp.vec3:
    return wp.vec3(pose[g, start], pose[g, start + 1], pose[g, start + 2])


@wp.func
def root_frame(pose: wp.array2d[float], g: int):
    t = pose_vec3(pose, g, POSE_TRANSLATION)
    a = pose_vec3(pose, g, POSE_ROTATION_COLUMN_0)
    b = pose_vec3(pose, g, POSE_ROTATION_COLUMN_1)
    return rot6d_to_matrix(a, b), t


@wp.kernel
def forward_kinematics(
    # Model:
    link_chain: wp.array2d[int],  # (L, MAX_CHAIN) link indices from the root's first child to the link, -1 padded
    offset_rot: wp.array[wp.mat33],  # (L,) link frame in the parent frame
    offset_pos: wp.array[wp.vec3],  # (L,) [m]
    link_joint: wp.array[int],  # (L,) joint index or -1
    joint_axis: wp.array[wp.vec3],  # (J,) unit axis in the link frame
    joint_anchor: wp.array[wp.vec3],  # (J,) [m] joint position in the link frame
    # Inputs:
    pose_in: wp.array2d[float],  # (n_grasp, 9 + J): translation [m], 6D rotation, joints [rad]
    # Outputs:
    link_rot_out: wp.array2d[wp.mat33],  # (n_grasp, L) world rotation
    link_pos_out: wp.array2d[wp.vec3],  # (n_grasp, L) [m] world position
):
    g, l = wp.tid()
    R, p = root_frame(pose_in, g)
    for k in range(MAX_CHAIN):
        li = link_chain[l, k]
        if li >= 0:
            Ro = offset_rot[li]
            po = offset_pos[li]
            Rl = R @ Ro
            pl = p + R @ po
            j = link_joint[li]
            if j >= 0:
                Rj = axis_angle_matrix(joint_axis[j], pose_in[g, POSE_JOINTS + j])
                a = joint_anchor[j]
                pl = pl + Rl @ (a - Rj @ a)
                Rl = Rl @ Rj
            R = Rl
            p = pl
    link_rot_out[g, l] = R
    link_pos_out[g, l] = p


@wp.kernel
def points_on_links(
    # Model:
    point_link: wp.array[int],  # (K,)
    point_local: wp.array[wp.vec3],  # (K,) [m] in the link frame
    # Inputs:
    link_rot_in: wp.array2d[wp.mat33],  # (n_grasp, L)
    link_pos_in: wp.array2d[wp.vec3],  # (n_grasp, L) [m]
    # Outputs:
    points_out: wp.array2d[wp.vec3],  # (n_grasp, K) [m] world
):
    g, k = wp.tid()
    li = point_link[k]
    points_out[g, k] = link_rot_in[g, li] @ point_local[k] + link_pos_in[g, li]


@wp.kernel
def geom_frames(
    # Model:
    geom_link: wp.array[int],  # (G,)
    geom_rot: wp.array[wp.mat33],  # (G,) geom frame in its link frame
    geom_pos: wp.array[wp.vec3],  # (G,) [m]
    # Inputs:
    link_rot_in: wp.array2d[wp.mat33],  # (n_grasp, L)
    link_pos_in: wp.array2d[wp.vec3],  # (n_grasp, L) [m]
    # Outputs:
    world_rot_out: wp.array2d[wp.mat33],  # (n_grasp, G)
    world_pos_out: wp.array2d[wp.vec3],  # (n_grasp, G) [m]
):
    g, i = wp.tid()
    li = geom_link[i]
    R = link_rot_in[g, li]
    world_rot_out[g, i] = R @ geom_rot[i]
    world_pos_out[g, i] = link_pos_in[g, li] + R @ geom_pos[i]
