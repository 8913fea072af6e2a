"""Kernels of the physics validation (``dgn_warp.validation``): per-world set-up and end-of-run measurements on a
Newton model of identical worlds (``bodies_per_world`` bodies each, the object at local body ``object_body``).
Parameters are grouped model (the layout of the worlds, the hand's samples, the object), inputs (``_in``) and
outputs (``_out``). Nothing here is differentiated, so the module compiles no adjoints."""

import warp as wp

from .object_sdf import object_sdf

wp.set_module_options({"enable_backward": False})


@wp.kernel
def set_object_force(
    # Model:
    bodies_per_world: int,
    object_body: int,
    # Inputs:
    force_in: wp.array[wp.vec3],  # (W,) [N] world frame, at the object's centre of mass
    # Outputs:
    body_f_out: wp.array[wp.spatial_vector],  # (W * bodies_per_world,)
):
    """The gravity of the test direction as an external force on each world's object (the worlds have no
    gravity, so the hand has none)."""
    w = wp.tid()
    f = force_in[w]
    body_f_out[w * bodies_per_world + object_body] = wp.spatial_vector(f, wp.vec3(0.0))


@wp.kernel
def hand_object_distance(
    # Model:
    bodies_per_world: int,
    object_body: int,
    sample_body: wp.array[int],  # (P,) local body index of each hand surface sample
    sample_point: wp.array[wp.vec3],  # (P,) [m] in that body's frame
    mesh: wp.uint64,  # the object mesh, object frame
    max_dist: float,  # [m] query radius; farther counts as max_dist
    winding: bool,  # sign test: winding number (open meshes), else face normals (closed meshes)
    # Inputs:
    body_q_in: wp.array[wp.transform],  # (W * bodies_per_world,)
    # Outputs:
    distance_out: wp.array[float],  # (W,) [m], min signed distance (negative: inside); init to max_dist
):
    """Smallest signed distance from the hand's surface samples to the object, per world: the hand still touches
    the object when it is below the touch threshold."""
    w, s = wp.tid()
    base = w * bodies_per_world
    x = wp.transform_point(body_q_in[base + sample_body[s]], sample_point[s])
    x_obj = wp.transform_point(wp.transform_inverse(body_q_in[base + object_body]), x)
    d, n = object_sdf(mesh, x_obj, max_dist, winding)
    wp.atomic_min(distance_out, w, d)


@wp.kernel
def object_motion(
    # Model:
    com: wp.vec3,  # [m] the object's centre of mass in its body frame
    bodies_per_world: int,
    object_body: int,
    # Inputs:
    body_q_in: wp.array[wp.transform],  # (W * bodies_per_world,) final poses
    initial_q_in: wp.array[wp.transform],  # (W,) the object's initial pose
    # Outputs:
    displacement_out: wp.array[float],  # (W,) [m], centre-of-mass travel
    rotation_out: wp.array[float],  # (W,) [deg], angle of the relative rotation
):
    """How far the object's centre of mass moved and how much it turned, per world (palm frame: relative to the
    palm). Non-finite poses (a diverged simulation) give +inf."""
    w = wp.tid()
    X = body_q_in[w * bodies_per_world + object_body]
    X0 = initial_q_in[w]
    d = wp.length(wp.transform_point(X, com) - wp.transform_point(X0, com))
    dq = wp.transform_get_rotation(X) * wp.quat_inverse(wp.transform_get_rotation(X0))
    c = wp.min(wp.abs(dq[3]) / wp.max(wp.length(dq), 1.0e-12), 1.0)
    a = 2.0 * wp.acos(c) * 57.29577951308232
    if not (wp.isfinite(d) and wp.isfinite(a)):
        d = wp.inf
        a = wp.inf
    displacement_out[w] = d
    rotation_out[w] = a


@wp.kernel
def lerp_targets(
    # Inputs:
    start_in: wp.array[float],  # (C,) joint targets at the start of the ramp (the grasp's joint angles)
    end_in: wp.array[float],  # (C,) the pre-squeezed targets
    alpha_in: float,  # 0 at the start, 1 at the end of the ramp
    # Outputs:
    target_out: wp.array[float],  # (C,) Control.joint_target_q
):
    """The pre-squeeze, ramped in over the first steps so the fingers close quasi-statically."""
    i = wp.tid()
    target_out[i] = start_in[i] + (end_in[i] - start_in[i]) * alpha_in


@wp.kernel
def hold_object(
    # Model:
    bodies_per_world: int,
    object_body: int,
    coords_per_world: int,
    dofs_per_world: int,
    object_coord: int,  # first joint_q index of the object's free joint in a world (7 coords)
    object_dof: int,  # first joint_qd index (6)
    # Inputs:
    initial_coords_in: wp.array2d[float],  # (W, 7) the free joint's coordinates at the start [m, quat xyzw]
    initial_q_in: wp.array[wp.transform],  # (W,) the object's initial body pose
    # Outputs:
    joint_q_out: wp.array[float],  # (W * coords_per_world,)
    joint_qd_out: wp.array[float],  # (W * dofs_per_world,)
    body_q_out: wp.array[wp.transform],  # (W * bodies_per_world,)
    body_qd_out: wp.array[wp.spatial_vector],  # (W * bodies_per_world,)
):
    """Put each world's object back at its initial pose, at rest, in both the generalized and the body state (the
    MuJoCo solvers read the first, XPBD the second): the object is held while the hand closes."""
    w, k = wp.tid()  # (W, 7)
    joint_q_out[w * coords_per_world + object_coord + k] = initial_coords_in[w, k]
    if k < 6:
        joint_qd_out[w * dofs_per_world + object_dof + k] = 0.0
    if k == 0:
        b = w * bodies_per_world + object_body
        body_q_out[b] = initial_q_in[w]
        body_qd_out[b] = wp.spatial_vector(wp.vec3(0.0), wp.vec3(0.0))
