"""Initial poses: palms outside the object, facing it, hands clear of it."""

import numpy as np
import pytest
import trimesh

from dgn_warp.energy_terms import ENERGY_TERMS
from dgn_warp.initialization import InitConfig, PalmAnchors, initial_poses
from dgn_warp.objects import load_object
from dgn_warp.sampling import sample_surface_points
from dgn_warp.pipeline.validator import Validator
from dgn_warp.pose import grasps_from_poses, split_pose
from dgn_warp.random_streams import GraspKeys


@pytest.mark.parametrize("name", ["mug", "plate"])
def test_initial_palms_are_outside_and_face_the_object(shadow, name, device):
    obj = load_object(name, scale=0.1)
    n = 64
    anchors = PalmAnchors.build(obj, n, seed=0)
    pose = initial_poses(shadow, anchors, GraspKeys.of(0, np.arange(n)), InitConfig())
    root, R, joints = split_pose(pose)
    mesh = trimesh.Trimesh(obj.vertices, obj.faces)
    palm = root + np.einsum("nij,j->ni", R, shadow.palm_center)
    normal = np.einsum("nij,j->ni", R, shadow.palm_normal)
    inside = trimesh.proximity.signed_distance(mesh, palm)  # positive inside
    assert np.all(inside < 0), "every palm centre starts outside the object"
    closest, dist, _ = trimesh.proximity.closest_point(mesh, palm)
    to_obj = (closest - palm) / dist[:, None]
    cos = np.sum(to_obj * normal, axis=1)
    assert np.all(cos > 0.5), f"palms face the object (worst cosine {cos.min():.2f})"
    assert np.all(joints >= shadow.joint_lower - 1e-6) and np.all(joints <= shadow.joint_upper + 1e-6)
    # the hands start clear of the object: no penetration for nearly all of them
    z = np.zeros(n, np.float32)
    grasps = grasps_from_poses(shadow, pose, z, {k: z for k in ENERGY_TERMS}, np.zeros(n, bool), z)
    gate = Validator(shadow, obj, device=device, surface_points=sample_surface_points(obj, 1000))
    depth = gate.penetration_depth(grasps)  # validation's penetration gate
    assert np.mean(depth == 0) >= 0.9
    # and spread around it: anchors cover several directions
    dirs = palm / np.linalg.norm(palm, axis=1, keepdims=True)
    assert np.linalg.norm(dirs.mean(axis=0)) < 0.5


def test_a_grasps_initial_pose_depends_on_its_key_not_its_batch(shadow):
    obj = load_object("box", scale=0.08)
    anchors = PalmAnchors.build(obj, 12, seed=4)
    everything = initial_poses(shadow, anchors, GraspKeys.of(7, np.arange(12)))
    odd = initial_poses(shadow, anchors, GraspKeys.of(7, np.arange(1, 12, 2)))
    np.testing.assert_array_equal(odd, everything[1::2])
    # anchors built for fewer grasps are a prefix of those built for more (farthest-point order is greedy)
    few = PalmAnchors.build(obj, 5, seed=4)
    np.testing.assert_array_equal(few.points, anchors.points[:5])
    # another job key gives other poses on the same anchors
    assert not np.allclose(initial_poses(shadow, anchors, GraspKeys.of(8, np.arange(12))), everything)


def test_inflated_hull_anchors_spread_approaches_over_directions():
    """Anchors sample the hull inflated by ``hull_inflation``: each is a hull point with a supporting plane's
    normal (every hull vertex behind the plane, so a palm backed off along it starts clear), and on a flat plate
    they approach the rim far more often than bare-hull anchors, which follow the faces' area."""
    import math

    from dgn_warp.convex_parts import convex_hull_mesh

    obj = load_object("plate", scale=0.1)
    hull = convex_hull_mesh(obj.vertices)
    lo, hi = obj.vertices.min(0), obj.vertices.max(0)
    thin = np.eye(3)[int(np.argmin(hi - lo))]
    face_on = {}
    for r in (0.0, 0.2):
        a = PalmAnchors.build(obj, 256, seed=1, config=InitConfig(hull_inflation=r))
        np.testing.assert_allclose(np.linalg.norm(a.normals, axis=1), 1.0, atol=1e-9)
        reach = np.max((hull.vertices[None] - a.points[:, None]) @ a.normals[..., None], axis=(1, 2))
        assert reach.max() < 1e-9 * max(1.0, float(np.ptp(obj.vertices))) + 1e-9, "a supporting plane per anchor"
        face_on[r] = float(np.mean(np.abs(a.normals @ thin) > math.cos(math.radians(30))))
    # the plate's hull is ~90 % faces by area; inflated by 0.2 m the faces' share of the surface is small
    assert face_on[0.0] > 0.6 and face_on[0.2] < 0.45, face_on


def test_pinch_roll_lays_the_finger_width_axis_across_a_rod(shadow):
    """``InitConfig.pinch_roll``: the rolled grasps' finger-width axis (thumb to little finger) lies along the rod's
    thin extent across their approach, so thumb and fingers oppose across the rod; the share 0 leaves every pose as
    it was, and only the roll changes."""
    from types import SimpleNamespace

    from dgn_warp.initialization import finger_width_axis

    rod = trimesh.creation.cylinder(radius=0.0025, height=0.15)  # along z
    obj = SimpleNamespace(vertices=np.asarray(rod.vertices))  # PalmAnchors.build reads only the vertices
    n = 128
    anchors = PalmAnchors.build(obj, n, seed=0)
    keys = GraspKeys.of(0, np.arange(n))
    w = finger_width_axis(shadow)
    assert abs(w @ shadow.palm_normal) < 1e-9 and abs(np.linalg.norm(w) - 1) < 1e-9

    def across(config):
        root, R, joints = split_pose(initial_poses(shadow, anchors, keys, config))
        approach = np.einsum("nij,j->ni", R, shadow.palm_normal)
        thin = np.cross(approach, [0.0, 0.0, 1.0])  # the rod's thin extent across the approach
        side = np.linalg.norm(thin, axis=1) > 0.9  # approaches at the rod's side, not its end caps
        thin /= np.maximum(np.linalg.norm(thin, axis=1, keepdims=True), 1e-12)
        return np.abs(np.sum(np.einsum("nij,j->ni", R, w) * thin, axis=1)), side, (root, joints)

    plain, side, (_, joints0) = across(InitConfig())
    rolled, side1, (_, joints1) = across(InitConfig(pinch_roll=1.0, pinch_roll_jitter=0.0))
    np.testing.assert_array_equal(side, side1)
    assert side.sum() > n // 4  # approaches spread over the sphere of directions (inflated hull)
    # up to the surface sampling's tilt of the covariance's axes (about 1 deg) and float32 poses
    assert rolled[side].min() > 0.995, rolled[side].min()
    assert np.median(plain[side]) < 0.8  # uniform rolls: |cos| of a uniform angle has median 0.71
    np.testing.assert_array_equal(joints0, joints1)
    np.testing.assert_array_equal(initial_poses(shadow, anchors, keys, InitConfig(pinch_roll=0.0)),
                                  initial_poses(shadow, anchors, keys))
    half = across(InitConfig(pinch_roll=0.5, pinch_roll_jitter=0.0))[0]
    assert 0.3 < np.mean(np.isclose(half, rolled, atol=1e-9)[side]) < 0.8
    with pytest.raises(ValueError, match="pinch_roll"):
        InitConfig(pinch_roll=1.5)
