"""Q1, joint entropy, the evaluation table and contact extraction."""

import math

import numpy as np
import pytest
import trimesh

from dgn_warp.contacts import grasp_contacts, grasp_q1, link_surface_samples
from dgn_warp.energy_terms import ENERGY_TERMS
from dgn_warp.grasps import GraspSet
from dgn_warp.hands import GeomType, load_hand
from dgn_warp.hands.kinematics import axis_angle_matrix, link_transforms, matrix_to_quat, quat_to_matrix
from dgn_warp.metrics import format_table, joint_entropy, q1_epsilon, quality_table, success_interval

AXES6 = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=np.float64)


@pytest.fixture(scope="module")
def hand():
    return load_hand("shadow")


def make_grasps(hand, rotations, positions, joints) -> GraspSet:
    n = len(positions)
    return GraspSet(
        hand=hand.name, joint_names=hand.joint_names,
        root_position=np.asarray(positions, dtype=np.float32),
        root_orientation=np.array([np.roll(matrix_to_quat(R), 1) for R in rotations], dtype=np.float32),  # wxyz
        joint_positions=np.asarray(joints, dtype=np.float32),
        energy=np.zeros(n, np.float32), terms={k: np.zeros(n, np.float32) for k in ENERGY_TERMS},
        passed_filter=np.ones(n, dtype=bool))


# --- Q1 -----------------------------------------------------------------------------------------------------------

def analytic_q1_axes6(mu: float, num_edges: int, radius_over_length: float = 1.0) -> float:
    """Q1 of 6 contacts at ±x, ±y, ±z of a sphere, inward normals, torques over L.

    Every edge force is f = (n + mu t) / sqrt(1 + mu^2) with t axis-aligned or diagonal in the contact's tangent
    plane (our tangent basis is axis-aligned for axis normals). The nearest hull facets are the pure-torque ones with
    normal u = (0, (±1, ±1, ±1)/sqrt 3); their offset is the support h(u) = max over edges of (p x f)/L . b. For the
    contact at +x, (e_x x t) . b = t . (b x e_x), and b x e_x = (0, 1, -1)/sqrt 3 (up to signs) has length sqrt(2/3)
    in the tangent (y, z) plane. With 8 edges the diagonal edge (0, 1, -1)/sqrt 2 is aligned with it, so
    h = mu sqrt(2/3) (r/L) / sqrt(1 + mu^2); with 4 axis edges only |t . (0, 1, -1)/sqrt 3| = 1/sqrt 3 is reached,
    h = mu (r/L) / sqrt(3 (1 + mu^2)). Q1 is the minimum support over unit directions; the other candidate
    directions have larger support (e.g. the pure force e_x: max(1, mu) / sqrt(1 + mu^2)), and Qhull's nearest facet
    is indeed a pure-torque one for the mu and L tested here.
    """
    c = math.sqrt(1 + mu * mu)
    per_edge = math.sqrt(2 / 3) if num_edges == 8 else 1 / math.sqrt(3)
    return mu * per_edge * radius_over_length / c


@pytest.mark.parametrize("mu", [0.3, 0.5, 1.0, 2.0])
def test_q1_symmetric_matches_analytic(mu):
    r = 0.05
    pts, nrm = AXES6 * r, -AXES6
    # default torque length = max |p| = r
    assert q1_epsilon(pts, nrm, mu=mu) == pytest.approx(analytic_q1_axes6(mu, 8), rel=1e-3)
    assert q1_epsilon(pts, nrm, mu=mu, num_edges=4) == pytest.approx(analytic_q1_axes6(mu, 4), rel=1e-3)
    # an explicit, larger torque length shrinks the torque axes: the pure-torque facets come closer by r / L
    assert q1_epsilon(pts, nrm, mu=mu, torque_length=2 * r) == pytest.approx(analytic_q1_axes6(mu, 8, 0.5),
                                                                             rel=1e-3)
    assert analytic_q1_axes6(1.0, 8) == pytest.approx(1 / math.sqrt(3))  # the headline number: 0.57735


def test_q1_zero_cases():
    # contacts all on the top cap of a sphere: every force pushes down, nothing resists an upward push
    th = np.radians(25)
    dirs = np.array([[np.sin(th) * np.cos(a), np.sin(th) * np.sin(a), np.cos(th)]
                     for a in np.linspace(0, 2 * np.pi, 5, endpoint=False)] + [[0, 0, 1.0]])
    assert q1_epsilon(dirs * 0.05, -dirs, mu=0.4) == 0.0
    assert q1_epsilon(AXES6[:1] * 0.05, -AXES6[:1]) == 0.0  # one contact
    assert q1_epsilon(np.zeros((0, 3)), np.zeros((0, 3))) == 0.0
    assert q1_epsilon(AXES6[:2] * 0.05, -AXES6[:2], mu=0.5) == 0.0  # antipodal pair: cannot resist twist about x
    assert q1_epsilon(AXES6 * 0.05, -AXES6, mu=0.0) == 0.0  # frictionless: the wrench set is flat (no torques)


def test_q1_increases_with_mu():
    mus = [0.1, 0.2, 0.4, 0.7, 1.0]
    sym = [q1_epsilon(AXES6 * 0.05, -AXES6, mu=m) for m in mus]
    assert np.all(np.diff(sym) > 0)
    rng = np.random.default_rng(0)
    d = rng.normal(size=(7, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    rnd = [q1_epsilon(d * 0.04, -d, mu=m) for m in mus]
    assert rnd[0] >= 0 and np.all(np.diff(rnd) > 0)


# --- entropy ------------------------------------------------------------------------------------------------------

def test_entropy_uniform_and_constant(hand):
    lo, hi = hand.joint_lower, hand.joint_upper
    q = lo + np.linspace(0, 1, 10000)[:, None] * (hi - lo)
    h = joint_entropy(q, lo, hi)
    assert h.shape == (hand.num_joints,)
    assert np.all(np.abs(h - math.log2(100)) < 0.01)
    assert np.all(joint_entropy(np.tile((lo + hi) / 2, (500, 1)), lo, hi) == 0.0)
    # half the range used uniformly: half the bins
    half = lo + np.linspace(0, 0.5, 10000, endpoint=False)[:, None] * (hi - lo)
    assert np.allclose(joint_entropy(half, lo, hi), math.log2(50), atol=0.01)


# --- the table ----------------------------------------------------------------------------------------------------

def test_quality_table(hand):
    n = 10
    g = make_grasps(hand, [np.eye(3)] * n, np.zeros((n, 3)), np.tile(hand.canonical_joints, (n, 1)))
    g.passed_filter[:] = np.arange(n) < 8
    g.object_displacement[:4] = 0.001  # 4 validated
    g.sim_success[:3] = True
    g.sim_success_strict[:1] = True
    g.max_penetration[:] = np.linspace(0, 0.009, n)  # 0..9 mm
    g.q1[:] = np.arange(n) / 100
    t = quality_table(g, hand)
    a, v = t["all"], t["validated"]
    assert a["n"] == 10 and v["n"] == 4
    assert a["filter_pass_pct"] == pytest.approx(80)
    assert a["sim_success_pct"] == pytest.approx(30) and v["sim_success_pct"] == pytest.approx(75)
    assert a["sim_success_strict_pct"] == pytest.approx(10) and v["sim_success_strict_pct"] == pytest.approx(25)
    assert a["pen_mean_mm"] == pytest.approx(4.5) and a["pen_max_mm"] == pytest.approx(9.0)
    assert v["pen_max_mm"] == pytest.approx(3.0)
    assert a["q1_mean"] == pytest.approx(0.045) and a["q1_top10_mean"] == pytest.approx(0.09)
    assert a["entropy_mean"] == 0.0  # all grasps share one pose
    text = format_table(t)
    lines = text.splitlines()
    assert len(lines) == 4 and lines[2].startswith("all") and lines[3].startswith("validated")
    assert len({len(line) for line in lines[:2]}) == 1  # header and rule aligned

    # nothing validated or evaluated: NaN in the table, "-" in the text
    g2 = make_grasps(hand, [np.eye(3)] * 3, np.zeros((3, 3)), np.tile(hand.canonical_joints, (3, 1)))
    t2 = quality_table(g2, hand)
    assert math.isnan(t2["all"]["sim_success_pct"]) and math.isnan(t2["all"]["q1_mean"])
    assert t2["validated"]["n"] == 0
    assert "-" in format_table(t2).splitlines()[2]


# --- contacts -----------------------------------------------------------------------------------------------------

def _thumb_tip_box(hand, R0, p0, penetration=0.0002):
    """A 0.5 m box touching only the thumb's distal capsule from the palm side (-y in the root frame).

    Analytic: the capsule's support along d = -y is max over its two axis end points of d . x, plus its radius;
    the thumb tip reaches 2 cm beyond any other link in that direction in the canonical pose.
    """
    link = hand.link_names.index("robot0:thdistal")
    g = int(np.flatnonzero(hand.geom_link == link)[0])
    R, p = link_transforms(hand, hand.canonical_joints)
    axis = R[link] @ quat_to_matrix(hand.geom_quat[g])[:, 2]
    centre = R[link] @ hand.geom_pos[g] + p[link]
    ends = centre + np.outer([-1, 1], axis) * hand.geom_size[g][1]
    d = np.array([0.0, -1.0, 0.0])
    support = float(np.max(ends @ d)) + hand.geom_size[g][0]
    box = trimesh.creation.box(extents=(0.5, 0.5, 0.5))
    box.apply_translation(d * (support - penetration + 0.25))
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R0, p0
    box.apply_transform(T)
    tip = ends[np.argmax(ends @ d)] + d * hand.geom_size[g][0]
    return box, link, R0 @ d, R0 @ tip + p0


def _asset(mesh):
    """The ObjectAsset of a trimesh placed in the grasp frame (not centred: the test poses put it where they want)."""
    from dgn_warp.objects import object_from_arrays

    return object_from_arrays(mesh.vertices, mesh.faces, scale=float(np.linalg.norm(mesh.vertices, axis=1).max()),
                              source="test mesh")


def test_contacts_find_touching_link(hand):
    R0 = axis_angle_matrix(np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5]), 0.9)
    p0 = np.array([0.3, -0.1, 0.2])
    box, link, normal, tip = _thumb_tip_box(hand, R0, p0)
    far = p0 + np.array([5.0, 0.0, 0.0])
    g = make_grasps(hand, [R0, R0], [p0, far], np.tile(hand.canonical_joints, (2, 1)))
    (pts, nrm, links), (pts_far, _, links_far) = grasp_contacts(hand, g, _asset(box))
    assert list(links) == [link]
    assert np.allclose(nrm[0], normal, atol=1e-6)  # inward: the force the thumb applies on the box
    assert np.linalg.norm(pts[0] - tip) < 3e-3  # on the box face, next to the capsule's extreme point
    assert abs(np.dot(pts[0] - tip, normal)) < 1e-3
    assert len(pts_far) == 0 and len(links_far) == 0
    # a single contact has no force closure; the far hand has none at all
    assert np.all(grasp_q1(hand, g, _asset(box)) == 0)

    # pull the box back by 3 mm: outside the 1 mm default threshold, inside a 5 mm one
    box2, *_ = _thumb_tip_box(hand, R0, p0, penetration=-0.003)
    assert len(grasp_contacts(hand, g.subset([0]), _asset(box2))[0][2]) == 0
    assert list(grasp_contacts(hand, g.subset([0]), _asset(box2), threshold=0.005)[0][2]) == [link]


def test_surface_samples_on_geoms(hand):
    pts, links = link_surface_samples(hand, 200)
    assert set(np.unique(links)) == set(np.unique(hand.geom_link))
    # capsule samples lie on the capsule surface: distance to its axis segment equals the radius
    g = hand.link_names.index("robot0:ffdistal")
    gid = int(np.flatnonzero(hand.geom_link == g)[0])
    r, half = hand.geom_size[gid][:2]
    local = (pts[links == g] - hand.geom_pos[gid]) @ quat_to_matrix(hand.geom_quat[gid])
    seg = np.clip(local[:, 2], -half, half)
    dist = np.linalg.norm(local - np.stack([0 * seg, 0 * seg, seg], 1), axis=1)
    assert np.allclose(dist, r, atol=1e-9)
    again, _ = link_surface_samples(hand, 200)
    assert np.array_equal(pts, again)  # deterministic


def test_contacts_refined_on_flat_palm(hand):
    """A sphere 0.5 mm off the centre of the palm box's front face: the sparse face grid alone (about 1 cm apart)
    would leave the nearest sample ~1.5 mm off the curved sphere, outside the 1 mm threshold; the object-vertex
    candidate recovers the 0.5 mm gap."""
    g0 = 0  # the main palm box
    assert hand.geom_link[g0] == 0 and hand.geom_type[g0] == GeomType.BOX
    face_c = hand.geom_pos[g0] - np.array([0.0, hand.geom_size[g0][1], 0.0])  # box not rotated in the palm frame
    d = np.array([0.0, -1.0, 0.0])
    radius, gap = 0.03, 0.0005
    R0 = axis_angle_matrix(np.array([0.0, 0.6, 0.8]), -1.2)
    p0 = np.array([0.1, 0.2, -0.3])
    ball = trimesh.creation.icosphere(subdivisions=5, radius=radius)
    ball.apply_translation(R0 @ (face_c + d * (gap + radius)) + p0)
    g = make_grasps(hand, [R0], [p0], [hand.canonical_joints])
    pts, nrm, links = grasp_contacts(hand, g, _asset(ball))[0]
    assert 0 in links
    k = list(links).index(0)
    expect = R0 @ (face_c + d * gap) + p0
    assert abs(np.dot(pts[k] - expect, R0 @ d)) < 1e-4  # the gap is right to 0.1 mm
    assert np.linalg.norm(pts[k] - expect) < 1.5e-3  # laterally, within the sphere mesh's vertex spacing
    assert np.dot(nrm[k], R0 @ d) > 0.99


@pytest.mark.parametrize("kind", ["box", "capsule", "sphere"])
def test_primitive_sdf_against_trimesh(kind):
    """The one host-side primitive distance (Q1's contact search and ``hand check``) against trimesh's exact
    distance to a finely tessellated mesh of the same primitive, and its closest points on that surface."""
    from trimesh.proximity import ProximityQuery

    from dgn_warp.hands.primitives import primitive_sdf

    size = {"box": np.array([0.02, 0.01, 0.015]), "capsule": np.array([0.008, 0.02, 0.0]),
            "sphere": np.array([0.012, 0.0, 0.0])}[kind]
    geom = {"box": GeomType.BOX, "capsule": GeomType.CAPSULE, "sphere": GeomType.SPHERE}[kind]
    if kind == "box":
        mesh = trimesh.creation.box(extents=2 * size)
    elif kind == "capsule":
        mesh = trimesh.creation.capsule(height=2 * size[1], radius=size[0], count=[96, 96])
        mesh.apply_translation(-mesh.bounds.mean(axis=0))
    else:
        mesh = trimesh.creation.icosphere(subdivisions=6, radius=size[0])
    q = np.random.default_rng(3).uniform(-0.04, 0.04, size=(400, 3))
    d, closest, normal = primitive_sdf(geom, size, q)
    tol = 1e-9 if kind == "box" else 2e-5  # tessellation of the round ones
    np.testing.assert_allclose(d, -ProximityQuery(mesh).signed_distance(q), atol=tol)  # trimesh: + inside
    np.testing.assert_allclose(np.abs(ProximityQuery(mesh).signed_distance(closest)), 0.0, atol=tol)
    np.testing.assert_allclose(np.linalg.norm(normal, axis=1), 1.0)
    outside = d > 0
    np.testing.assert_allclose(np.linalg.norm(q - closest, axis=1)[outside], d[outside], atol=1e-12)


@pytest.mark.parametrize("successes,trials", [(4, 8), (1, 6), (0, 5), (5, 5), (11, 22), (37, 64)])
@pytest.mark.parametrize("confidence", [0.95, 0.8])
def test_success_interval_matches_scipys_wilson_interval(successes, trials, confidence):
    from scipy.stats import binomtest

    ref = binomtest(successes, trials).proportion_ci(confidence_level=confidence, method="wilson")
    lo, hi = success_interval(successes, trials, confidence=confidence)
    assert (lo, hi) == pytest.approx((ref.low, ref.high), abs=1e-12)
    assert 0 <= lo <= successes / trials <= hi <= 1


def test_success_interval_of_no_trials_is_everything_and_bad_counts_are_refused():
    assert success_interval(0, 0) == (0.0, 1.0)
    for bad in [(3, 2), (-1, 4), (1, -1)]:
        with pytest.raises(ValueError, match="successes <= trials"):
            success_interval(*bad)
    with pytest.raises(ValueError, match="confidence"):
        success_interval(1, 2, confidence=1.0)
