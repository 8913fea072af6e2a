"""The Newton scene for grasp validation: the hand (built from a :class:`~dgn_warp.hands.HandModel`, not from its
MJCF), the object (its convex parts) and the host-side geometry the protocol needs (the pre-squeeze; the hand surface
samples are :func:`dgn_warp.sampling.hand_surface_samples`).

Scene frame. Every world is laid out in the **palm frame**: the palm (link 0) is welded to the world at the
identity, and the object is placed at the inverse of the grasp's root pose. The world has *no* gravity; gravity acts
as an external force ``m g`` on the object's centre of mass, along the test direction expressed in the palm frame.
This makes the hand identical in every world (no gravity on it, nothing about it changes between grasps), so one
model serves every grasp and every gravity direction: a grasp and a direction only set the *state* (object pose,
joint angles, the object's external force) and the *control* (PD targets). It works the same for every solver,
single- or many-world, and distances and angles measured in the palm frame are the ones relative to the palm.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import warp as wp

from dgn_warp.hands import GeomType, HandModel
from dgn_warp.hands.kinematics import link_transforms, quat_to_matrix


# ------------------------------------------------------------------------------------------------ pre-squeeze


def point_jacobian(hand: HandModel, joints: np.ndarray, link: int, point: np.ndarray) -> np.ndarray:
    """(3, J) derivative of a link-frame point's position (palm frame) w.r.t. the joint angles, analytic.

    Every joint on the chain from the root to ``link`` contributes ``axis_world x (x - anchor_world)``.
    """
    R, p = link_transforms(hand, np.asarray(joints, np.float64)[None])
    return _point_jacobians(hand, R, p, link, np.asarray(point, np.float64)[None])[0]


def _point_jacobians(hand: HandModel, R: np.ndarray, p: np.ndarray, link: int, points: np.ndarray) -> np.ndarray:
    """(N, 3, J) point Jacobians of ``points`` (N, 3) on ``link``, given link transforms R (N, L, 3, 3), p (N, L, 3)."""
    x = np.einsum("gij,gj->gi", R[:, link], points) + p[:, link]
    J = np.zeros((len(points), 3, hand.num_joints))
    i = link
    while i > 0:
        j = hand.link_joint[i]
        if j >= 0:
            axis_w = R[:, i] @ np.asarray(hand.joint_axis[j], np.float64)
            anchor_w = R[:, i] @ np.asarray(hand.joint_pos[j], np.float64) + p[:, i]
            J[:, :, j] = np.cross(axis_w, x - anchor_w)
        i = hand.link_parent[i]
    return J


def presqueeze_targets(hand: HandModel, joints: np.ndarray, contact_links: np.ndarray, contact_points: np.ndarray,
                       contact_normals: np.ndarray, depth: float) -> np.ndarray:
    """PD targets (J,) [rad] for one grasp: see :func:`presqueeze_targets_batched`.

    ``contact_links`` (C,), ``contact_points`` (C, 3) [m] in the link frames, ``contact_normals`` (C, 3) the object's
    outward unit normals in the palm frame.
    """
    C = len(contact_links)
    return presqueeze_targets_batched(hand, np.asarray(joints, np.float64)[None], np.ones((1, C), bool),
                                      np.asarray(contact_links, np.int64).reshape(C),
                                      np.asarray(contact_points, np.float64).reshape(1, C, 3),
                                      np.asarray(contact_normals, np.float64).reshape(1, C, 3), depth)[0]


def presqueeze_targets_batched(hand: HandModel, joints: np.ndarray, contact_mask: np.ndarray,
                               contact_links: np.ndarray, contact_points: np.ndarray, contact_normals: np.ndarray,
                               depth: float) -> np.ndarray:
    """PD targets (N, J) [rad]: per grasp, one least-squares Jacobian step that moves each contacting link's contact
    point ``depth`` [m] further into the object along the object's outward normal.

    ``joints`` (N, J) [rad]; ``contact_links`` (C,) candidate links; ``contact_mask`` (N, C) which of them touch in
    each grasp; ``contact_points`` (N, C, 3) [m] in the link frames; ``contact_normals`` (N, C, 3) the object's
    outward unit normals in the palm frame. Row c of grasp g's system is ``n_c . (J_c dq) = -depth``; the minimum-norm
    solution only moves joints on the contacting chains. Rows of links without joints (such as the palm) and of
    links not touching are zero, which leaves the minimum-norm solution unchanged. The result is clipped to the
    joint limits. Vectorized over grasps: the per-grasp solve is one batched pseudo-inverse.
    """
    q = np.asarray(joints, dtype=np.float64)
    N, C = q.shape[0], len(contact_links)
    if C == 0:
        return np.clip(q, hand.joint_lower, hand.joint_upper)
    R, p = link_transforms(hand, q)
    A = np.zeros((N, C, hand.num_joints))
    for c, link in enumerate(contact_links):
        Jc = _point_jacobians(hand, R, p, int(link), contact_points[:, c])
        A[:, c] = np.einsum("gi,gij->gj", contact_normals[:, c], Jc)
    live = contact_mask & (np.linalg.norm(A, axis=2) > 1e-9)
    A = np.where(live[:, :, None], A, 0.0)
    b = np.where(live, -depth, 0.0)
    dq = np.einsum("gjc,gc->gj", np.linalg.pinv(A), b)
    return np.clip(q + dq, hand.joint_lower, hand.joint_upper)


# ------------------------------------------------------------------------------------------------ Newton model


@dataclasses.dataclass(frozen=True, kw_only=True)
class SceneParams:
    """Physical parameters of the scene (the public knobs live on ``ValidationConfig``)."""

    kp: float  # joint PD stiffness [N m/rad]
    kd: float  # joint PD damping [N m s/rad]
    armature: float  # joint armature [kg m^2]
    effort_limit: float  # [N m] the most torque a joint drive can apply
    hand_density: float  # [kg/m^3] of the hand's collision primitives (mass only; the palm is fixed)
    min_link_mass: float  # [kg] given to links without collision geometry
    object_density: float  # [kg/m^3]
    friction: float  # Coulomb coefficient of every shape (MuJoCo takes the max of a pair)
    contact_gap: float  # [m] contact detection distance beyond the surface (no force until touching)
    contact_ke: float  # [N/m] Newton's normal contact stiffness (XPBD ignores it; MuJoCo maps it to solref)
    contact_kd: float  # [N s/m]
    object_mass: float | None = None  # [kg] when set, the object's density is chosen to give it this mass
    torsional_friction: float = 0.0  # torsional friction coefficient [m]; > 0: MuJoCo contacts get condim 4


@dataclasses.dataclass
class SceneLayout:
    """Where things are in the per-world template (indices local to one world)."""

    bodies_per_world: int
    joints_per_world: int
    coords_per_world: int
    dofs_per_world: int
    hand_link_body: np.ndarray  # (L,) body index of each hand link
    hand_joint_coord: np.ndarray  # (J,) joint_q index of each hand joint
    hand_joint_dof: np.ndarray  # (J,) joint_qd / target index of each hand joint
    object_body: int
    object_coord: int  # first joint_q index of the object's free joint (7 coords: p, quat xyzw)
    object_dof: int  # first joint_qd index (6)
    object_mass: float  # [kg]


def _quat_xyzw(R: np.ndarray) -> np.ndarray:
    from dgn_warp.hands.kinematics import matrix_to_quat
    return matrix_to_quat(R)


def _builder(params: SceneParams):
    """An empty gravity-free builder; with the MuJoCo attributes declared where a shape needs one (condim)."""
    import newton

    b = newton.ModelBuilder(up_axis=newton.Axis.Z, gravity=(0.0, 0.0, 0.0))
    b.rigid_gap = params.contact_gap
    if params.torsional_friction > 0:
        newton.solvers.SolverMuJoCo.register_custom_attributes(b)
    return b


def _convex_volume(vertices) -> float:
    """[m^3] volume of the convex hull of ``vertices`` (K, 3)."""
    from scipy.spatial import ConvexHull

    return float(ConvexHull(np.asarray(vertices, np.float64)).volume)


def build_world(hand: HandModel, parts: list[tuple[np.ndarray, np.ndarray]], params: SceneParams):
    """One world's ``ModelBuilder`` (hand welded at the identity, object free at the origin) and its layout."""
    import newton

    b = _builder(params)
    extra = {}
    if params.torsional_friction > 0:  # MuJoCo applies torsional friction only to condim >= 4 contacts
        extra = {"mu_torsional": params.torsional_friction}
    shape_attrs = {"mujoco:condim": 4} if extra else None
    density = params.object_density
    if params.object_mass is not None:
        volume = sum(_convex_volume(V) for V, _ in parts)
        density = params.object_mass / volume
    hand_cfg = newton.ModelBuilder.ShapeConfig(
        density=params.hand_density, mu=params.friction, ke=params.contact_ke, kd=params.contact_kd, margin=0.0,
        gap=params.contact_gap, collision_group=-1, **extra)  # -1: hand shapes never collide with each other
    obj_cfg = newton.ModelBuilder.ShapeConfig(
        density=density, mu=params.friction, ke=params.contact_ke, kd=params.contact_kd, margin=0.0,
        gap=params.contact_gap, collision_group=1, **extra)

    L = hand.num_links
    geoms_of = [[] for _ in range(L)]
    for g in range(len(hand.geom_names)):
        geoms_of[int(hand.geom_link[g])].append(g)

    R, p = link_transforms(hand, np.zeros(hand.num_joints))
    link_body = np.zeros(L, dtype=np.int32)
    joint_ids = []
    for i in range(L):
        inertia = None
        mass = 0.0
        if not geoms_of[i]:
            mass = params.min_link_mass
            inertia = np.eye(3) * mass * 1e-4  # a 1 cm radius of gyration
        body = b.add_link(xform=wp.transform(wp.vec3(*p[i]), wp.quat(*_quat_xyzw(R[i]))), mass=mass,
                          inertia=inertia, label=hand.link_names[i])
        link_body[i] = body
        for g in geoms_of[i]:
            xf = wp.transform(wp.vec3(*hand.geom_pos[g]), wp.quat(*hand.geom_quat[g]))
            s = hand.geom_size[g]
            t = int(hand.geom_type[g])
            if t == GeomType.CAPSULE:
                b.add_shape_capsule(body, xform=xf, radius=float(s[0]), half_height=float(s[1]), cfg=hand_cfg,
                                    label=hand.geom_names[g], custom_attributes=shape_attrs)
            elif t == GeomType.BOX:
                b.add_shape_box(body, xform=xf, hx=float(s[0]), hy=float(s[1]), hz=float(s[2]), cfg=hand_cfg,
                                label=hand.geom_names[g], custom_attributes=shape_attrs)
            elif t == GeomType.SPHERE:
                b.add_shape_sphere(body, xform=xf, radius=float(s[0]), cfg=hand_cfg, label=hand.geom_names[g],
                                   custom_attributes=shape_attrs)
        par = int(hand.link_parent[i])
        if par < 0:
            joint_ids.append(b.add_joint_fixed(-1, body, label=f"{hand.link_names[i]}_weld"))
            continue
        off = wp.transform(wp.vec3(*hand.link_offset_pos[i]), wp.quat(*hand.link_offset_quat[i]))
        j = int(hand.link_joint[i])
        if j < 0:
            joint_ids.append(b.add_joint_fixed(link_body[par], body, parent_xform=off))
            continue
        a = np.asarray(hand.joint_pos[j], dtype=np.float64)
        Ro = quat_to_matrix(hand.link_offset_quat[i])
        parent_xf = wp.transform(wp.vec3(*(hand.link_offset_pos[i] + Ro @ a)), wp.quat(*hand.link_offset_quat[i]))
        joint_ids.append(b.add_joint_revolute(
            link_body[par], body, parent_xform=parent_xf, child_xform=wp.transform(wp.vec3(*a), wp.quat_identity()),
            axis=wp.vec3(*hand.joint_axis[j]), limit_lower=float(hand.joint_lower[j]),
            limit_upper=float(hand.joint_upper[j]), target_ke=params.kp, target_kd=params.kd,
            armature=params.armature, effort_limit=params.effort_limit, actuator_mode=newton.JointTargetMode.POSITION, label=hand.joint_names[j],
            collision_filter_parent=True))
    b.add_articulation(joint_ids, label=hand.name)

    obj = b.add_body(xform=wp.transform_identity(), label="object")
    for k, (V, F) in enumerate(parts):
        mesh = newton.Mesh(np.asarray(V, np.float32), np.asarray(F, np.int32).reshape(-1))
        b.add_shape_convex_hull(obj, mesh=mesh, cfg=obj_cfg, label=f"object_part{k}", custom_attributes=shape_attrs)

    jq, jqd = b.joint_q_start, b.joint_qd_start
    coord = np.zeros(hand.num_joints, dtype=np.int32)
    dof = np.zeros(hand.num_joints, dtype=np.int32)
    for i in range(1, L):
        j = int(hand.link_joint[i])
        if j >= 0:
            coord[j] = jq[joint_ids[i]]
            dof[j] = jqd[joint_ids[i]]
    obj_joint = b.joint_count - 1
    layout = SceneLayout(
        bodies_per_world=b.body_count, joints_per_world=b.joint_count, coords_per_world=b.joint_coord_count,
        dofs_per_world=b.joint_dof_count, hand_link_body=link_body, hand_joint_coord=coord, hand_joint_dof=dof,
        object_body=obj, object_coord=jq[obj_joint], object_dof=jqd[obj_joint], object_mass=float(b.body_mass[obj]))
    return b, layout


def build_model(hand: HandModel, parts, params: SceneParams, world_count: int, device=None):
    """A finalized Newton ``Model`` with ``world_count`` identical worlds, and the per-world layout."""
    import newton

    world, layout = build_world(hand, parts, params)
    b = _builder(params)
    b.replicate(world, world_count)
    model = b.finalize(device=device)
    return model, layout
