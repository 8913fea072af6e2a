"""The optional hand-surface penetration measure (FilterConfig / ValidationConfig.hand_surface_samples): the samples
themselves, their depth kernel against trimesh, and the measure finding a penetration that falls between the
object's surface points (a mug's rim into a flat finger link, benchmarks/RESULTS.md)."""

import numpy as np
import trimesh
import warp as wp

from dgn_warp.grasp_energy import GraspEnergy
from dgn_warp.hand_arrays import SURFACE_SAMPLE_SPACING, HandArrays
from dgn_warp.hands import load_hand
from dgn_warp.hands.kinematics import link_transforms, quat_to_matrix
from dgn_warp.hands.primitives import primitive_sdf
from dgn_warp.kernels.penetration import surface_sample_depth
from dgn_warp.object_arrays import ObjectArrays
from dgn_warp.sampling import hand_surface_samples


def test_outer_samples_drop_exactly_the_points_buried_in_their_own_link():
    """``outer_only`` keeps a sample iff no other primitive of its link contains it; on the Ability hand, whose
    links are made of overlapping fitted primitives, that drops some but keeps most."""
    hand = load_hand("ability", visuals=False)
    every = hand_surface_samples(hand, 0.003)
    outer = hand_surface_samples(hand, 0.003, outer_only=True)
    assert 0.5 * len(every[0]) < len(outer[0]) < len(every[0])

    def buried(link, point):
        inside = np.zeros(len(point), dtype=bool)
        for g in np.flatnonzero(hand.geom_link == link):
            q = (point - hand.geom_pos[g]) @ quat_to_matrix(hand.geom_quat[g])
            d, _, _ = primitive_sdf(int(hand.geom_type[g]), hand.geom_size[g], q)
            inside |= d < -1e-6
        return inside

    for link in np.unique(hand.geom_link):
        kept = outer[1][outer[0] == link]
        assert not buried(link, kept).any()  # a sample is never inside a primitive, its own one included
        candidates = every[1][every[0] == link]
        # what was dropped is what lies inside some primitive of the link (a point is on its own one's surface)
        assert buried(link, candidates).sum() == len(candidates) - len(kept)


def test_surface_sample_depth_matches_trimesh(shadow, device):
    """The kernel's deepest sample inside the mug equals trimesh's signed distance of the same world points, over
    hand poses that cut into the mug at random (some clear, most inside, none deeper than the query's reach)."""
    from dgn_warp.objects import load_object

    obj = load_object("mug", scale=0.1)
    mesh = trimesh.Trimesh(obj.vertices, obj.faces, process=False)
    arrays = ObjectArrays(obj.vertices, obj.faces, obj.vertices[:1], device)
    link, point, _ = hand_surface_samples(shadow, SURFACE_SAMPLE_SPACING, outer_only=True)
    rng = np.random.default_rng(2)
    n, reach = 12, 0.01
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    rot = np.stack([trimesh.transformations.rotation_matrix(a, ax)[:3, :3]
                    for a, ax in zip(rng.uniform(0, 2 * np.pi, n), axes)])
    # the palm centre placed near the mug's surface, so most hands cut into it by millimetres to centimetres, and two
    # far off it
    face = rng.integers(len(mesh.faces), size=n)  # face centres picked by numpy, the same under every trimesh
    surface = mesh.triangles_center[face]
    offset = np.concatenate([[0.5, 0.5], rng.uniform(-0.005, 0.03, n - 2)])  # 0.5 m: beyond the hand's length
    centre = surface + mesh.face_normals[face] * offset[:, None]
    root = centre - np.einsum("nij,j->ni", rot, shadow.palm_center)
    R, p = link_transforms(shadow, np.tile(shadow.canonical_joints, (n, 1)), rot, root)
    world = np.einsum("npij,pj->npi", R[:, link], point) + p[:, link]
    sd = trimesh.proximity.signed_distance(mesh, world.reshape(-1, 3)).reshape(n, -1)  # trimesh: + inside
    expected = np.where((sd > 0) & (sd <= reach), sd, 0.0).max(axis=1)
    assert (expected > 0.001).sum() >= 3 and (expected == 0).sum() >= 2, expected

    depth = wp.zeros(n, dtype=float, device=device)
    wp.launch(surface_sample_depth, dim=(n, len(link)), device=device,
              inputs=[arrays.mesh.id, wp.array(link.astype(np.int32), dtype=int, device=device),
                      wp.array(point.astype(np.float32), dtype=wp.vec3, device=device), arrays.sign_grid,
                      arrays.grid_origin, arrays.grid_cell, reach, arrays.winding,
                      wp.array(R.astype(np.float32), dtype=wp.mat33, device=device),
                      wp.array(p.astype(np.float32), dtype=wp.vec3, device=device)],
              outputs=[depth])
    np.testing.assert_allclose(depth.numpy(), expected, atol=2e-5)


def test_gate_finds_a_penetration_between_the_object_points(shadow, device):
    """A small ball pressed 3 mm into the flat palm, where the hand's spheres lie deepest under the palm's face,
    and whose only surface points lie on its far side: the object points and the hand spheres see less than half of
    it, and the surface samples see the 3 mm."""
    depth, radius = 0.003, 0.02  # [m] how far the ball presses in, and its radius
    R0 = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])  # palm normal (-y) -> world -z
    joints = np.zeros(shadow.num_joints)
    Rl, pl = link_transforms(shadow, joints, R0, np.zeros(3))
    link, point, _ = hand_surface_samples(shadow, 0.0005, outer_only=True)
    world = np.einsum("pij,pj->pi", Rl[link], point) + pl[link]
    palm = world[link == 0]
    face = palm[palm[:, 2] < palm[:, 2].min() + 1e-6]  # the palm's front face, facing -z
    lo, hi = face[:, :2].min(axis=0), face[:, :2].max(axis=0)
    reach = np.sqrt(2 * radius * depth) + 0.001  # the ball's contact disc stays on the face
    face = face[np.all((face[:, :2] > lo + reach) & (face[:, :2] < hi - reach), axis=1)]
    centres = np.einsum("sij,sj->si", Rl[shadow.sphere_link], shadow.sphere_center) + pl[shadow.sphere_link]
    face = face[::7]
    others = world[(link != 0) & (world[:, 2] < face[0, 2] + depth)]  # other links' samples the ball could reach
    ball_centre = face + [0.0, 0.0, depth - radius]
    alone = np.linalg.norm(others[None] - ball_centre[:, None], axis=2).min(axis=1) > radius + 0.001
    assert alone.sum() > 10  # places where the ball touches the palm alone, so the deepest point is x, 3 mm in
    face, ball_centre = face[alone], ball_centre[alone]
    cover = np.max(shadow.sphere_radius[None] - np.linalg.norm(face[:, None] - centres[None], axis=2), axis=1)
    k = np.argmin(cover)  # where the spheres stay farthest inside the face
    ball = trimesh.creation.icosphere(subdivisions=5, radius=radius)
    ball.apply_translation(ball_centre[k])
    far_side = ball.vertices[ball.vertices[:, 2] < ball.centroid[2] - 0.5 * radius]
    obj = ObjectArrays(ball.vertices, ball.faces, far_side, device)
    pose = np.concatenate([np.zeros(3), R0[:, 0], R0[:, 1], joints]).astype(np.float32)[None]
    energy = GraspEnergy(HandArrays.upload(shadow, device), obj, 1, 4)
    energy.forward(wp.array(pose, dtype=float, device=device), wp.zeros((1, 4), dtype=int, device=device))
    got = {label: float(energy.penetration_depth(hand_surface=on)[0]) for label, on in (("with", True),
                                                                                         ("without", False))}
    # the nearest sample lies within ~2 mm of the deepest point, where the ball's surface is ~0.1 mm lower
    assert abs(got["with"] - depth) < 2e-4, got
    assert got["without"] < 0.5 * depth, got  # the other two measures miss it: the test needs the samples


def test_the_filter_and_the_validator_take_the_surface_samples_when_asked(shadow):
    """``FilterConfig.hand_surface_samples`` and ``ValidationConfig.hand_surface_samples`` reach the measure: the
    same poses, a depth at least as large everywhere and larger somewhere, and the filter keeps no grasp it did
    not keep before; the validator, given E_pen's object points, measures what the filter did. (Short runs on the
    mug with the reference's E_fc, whose early ShadowHand poses reach into the rim: the poses are only the
    measure's input here.)"""
    import dgn_warp as dgn
    from dgn_warp.pipeline.synthesizer import Synthesizer
    from dgn_warp.pipeline.validator import Validator

    obj = dgn.load_object("mug", scale=0.1)
    runs = {}
    for on in (False, True):
        # seed 4: one of these 8 poses has a rim 0.5-1.2 mm deeper by the samples than by the object's points
        # (measured at the newest and at the lowest supported versions)
        config = dgn.SynthesisConfig(num_grasps=8, seed=4, annealing=dgn.AnnealingConfig(steps=40),
                                     filter=dgn.FilterConfig(hand_surface_samples=on, max_penetration=0.01))
        config = config.with_term("E_fc", friction=None)
        synthesizer = Synthesizer(shadow, obj, config, device="cpu")
        runs[on] = synthesizer.run(progress=False).grasps
    off, on = runs[False], runs[True]
    np.testing.assert_array_equal(off.joint_positions, on.joint_positions)
    assert np.all(on.max_penetration >= off.max_penetration - 1e-7)
    assert np.any(on.max_penetration > off.max_penetration + 1e-4), (off.max_penetration, on.max_penetration)
    assert not np.any(on.passed_filter & ~off.passed_filter)
    points = synthesizer.object_arrays.surface_points.numpy()  # E_pen's, the same in both runs (one job)
    depth = {flag: Validator(shadow, obj, dgn.ValidationConfig(hand_surface_samples=flag), device="cpu",
                             q1_friction=None, surface_points=points).penetration_depth(off)
             for flag in (False, True)}
    np.testing.assert_allclose(depth[False], off.max_penetration, atol=1e-6)
    np.testing.assert_allclose(depth[True], on.max_penetration, atol=1e-6)
