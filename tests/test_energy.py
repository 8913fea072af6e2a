"""Energy terms: tape gradients against central finite differences; the object SDF against trimesh."""

import numpy as np
import pytest
import trimesh
import warp as wp
from warp.autograd import gradcheck

from dgn_warp.energy_terms import DEFAULT_TERMS, ENERGY_TERMS, ForceClosure, Penetration, SelfPenetration
from dgn_warp.hand_arrays import sphere_partner_groups, sphere_partners
from dgn_warp.grasp_energy import GraspEnergy
from dgn_warp.object_arrays import ObjectArrays
from dgn_warp.hand_arrays import HandArrays
from dgn_warp.hands import GeomType
from dgn_warp.initialization import InitConfig, PalmAnchors, initial_poses
from dgn_warp.pose import JOINTS_START
from dgn_warp.random_streams import GraspKeys
from dgn_warp.kernels.geometry import closest_point_on_triangle
from dgn_warp.kernels.object_sdf import object_sdf_points


@pytest.fixture(scope="module")
def box_mesh():
    return trimesh.creation.box((0.08, 0.06, 0.1))


def _energy(shadow, mesh, device, n=2, terms=None):
    """The default energy, its E_fc's gravity solve run to convergence (``load_iterations``): the tape holds the
    solved forces fixed, which is the exact gradient only at the minimum (tests/test_gravity_force_closure.py)."""
    terms = _terms_with(ForceClosure(load_iterations=4000)) if terms is None else terms
    pts = trimesh.sample.sample_surface(mesh, 400, seed=0)[0]
    obj = ObjectArrays(mesh.vertices, mesh.faces, pts, device)
    return GraspEnergy(HandArrays.upload(shadow, device), obj, n, 4, terms)


def _two_grasps_contacts(device):
    """(2, 4) candidate indices of the two test grasps' contacts, fixed so values and gradients are comparable."""
    return wp.array(np.array([[3, 40, 77, 130], [10, 55, 91, 139]], dtype=np.int32), dtype=int, device=device)


def _terms_with(term):
    """The default terms with the one of ``term``'s name replaced by ``term``."""
    return tuple(term if t.name == term.name else t for t in DEFAULT_TERMS)


def _value_and_summed_gradient(E, p0, contacts, term):
    """A term's (n_grasp,) value at poses ``p0`` and the gradient of its sum over grasps (n_grasp, pose dims)."""
    pose = wp.array(p0, dtype=float, device=E.device, requires_grad=True)
    tape = wp.Tape()
    with tape:
        E.forward(pose, contacts, tape)
    tape.backward(grads={E.values[term]: E.ones})
    return E.values[term].numpy().copy(), pose.grad.numpy().copy()


def _value(E, term):
    """The (n_grasp,) array of one term, or of the weighted total ("energy")."""
    return E.energy if term == "energy" else E.values[term]


def _poses(shadow, mesh, n, pull_in):
    """Initial poses moved toward the object so contacts, penetration and self-collision are all active."""
    # anchors on the bare hull (hull_inflation=0): the pose these tests were tuned on, every term active
    anchors = PalmAnchors.build(mesh, n, seed=3, config=InitConfig(hull_inflation=0.0))
    pose = initial_poses(shadow, anchors, GraspKeys.of(3, np.arange(n))).astype(np.float64)
    pose[:, :3] *= pull_in
    rng = np.random.default_rng(0)
    pose[:, JOINTS_START:] += rng.normal(size=(n, shadow.num_joints)) * 0.4  # some limits and couplings violated
    return pose.astype(np.float32)


# finite-difference step per term; every term of the default energy must have one (a new term adds its own)
TERMS = {"E_fc": 1e-3, "E_dis": 1e-3, "E_pen": 3e-5, "E_spen": 1e-3, "E_joints": 1e-3, "energy": 3e-5}


def test_every_energy_term_has_a_gradient_check():
    assert set(TERMS) == {*ENERGY_TERMS, "energy"}


def _tape_gradient(E, pose, contacts, term, g):
    tape = wp.Tape()
    with tape:
        E.forward(pose, contacts, tape)
    seed = np.zeros(E.n_grasp, np.float32)
    seed[g] = 1.0
    tape.backward(grads={_value(E, term): wp.array(seed, dtype=float, device=pose.device)})
    grad = pose.grad.numpy()[g].copy()
    tape.zero()
    return grad


@pytest.mark.parametrize("term", list(TERMS))
def test_energy_gradients_match_central_differences(shadow, box_mesh, device, term):
    """d term / d pose from wp.Tape equals central differences of the forward pass, for every pose entry.

    The penetration terms are piecewise smooth (object points entering and leaving primitives), so they use a
    smaller step that stays inside one piece.
    """
    n = 2
    E = _energy(shadow, box_mesh, device, n)
    p0 = _poses(shadow, box_mesh, n, 0.45)
    pose = wp.array(p0, dtype=float, device=device, requires_grad=True)
    contacts = _two_grasps_contacts(device)
    E.forward(pose, contacts)
    value = _value(E, term).numpy()
    if term != "E_fc":
        assert value[1] > 0, f"{term} is inactive at the test pose, so the check would be vacuous"
    g = 1
    ad = _tape_gradient(E, pose, contacts, term, g)
    eps = TERMS[term]
    fd = np.zeros_like(ad)
    for d in range(p0.shape[1]):
        vals = []
        for sgn in (1.0, -1.0):
            q = p0.copy()
            q[g, d] += sgn * eps
            E.forward(wp.array(q, dtype=float, device=device), contacts)
            vals.append(float(_value(E, term).numpy()[g]))
        fd[d] = (vals[0] - vals[1]) / (2 * eps)
    assert np.abs(fd).max() > 1e-2
    np.testing.assert_allclose(ad, fd, atol=2e-2 * max(1.0, np.abs(fd).max()) * 0.1, rtol=2e-2)


def test_surface_sample_penetration_gradient_matches_central_differences(shadow, box_mesh, device):
    """``Penetration(surface_weight=...)``: the hand's surface samples inside the object add to E_pen, and the
    gradient recorded by their fused kernel matches central differences of the forward pass."""
    n, g, eps = 2, 1, 3e-5
    p0 = _poses(shadow, box_mesh, n, 0.45)
    contacts = _two_grasps_contacts(device)
    plain = _energy(shadow, box_mesh, device, n)
    E = _energy(shadow, box_mesh, device, n, _terms_with(Penetration(surface_weight=1.0)))
    pose = wp.array(p0, dtype=float, device=device, requires_grad=True)
    plain.forward(pose, contacts)
    E.forward(pose, contacts)
    added = E.values["E_pen"].numpy() - plain.values["E_pen"].numpy()
    assert added[g] > 1e-3, added  # the samples are inside the box at the test pose: the check is not vacuous
    ad = _tape_gradient(E, pose, contacts, "E_pen", g) - _tape_gradient(plain, pose, contacts, "E_pen", g)
    fd = np.zeros_like(ad)
    for d in range(p0.shape[1]):
        vals = []
        for sgn in (1.0, -1.0):
            q = wp.array(p0 + sgn * eps * (np.arange(p0.size).reshape(p0.shape) == g * p0.shape[1] + d),
                         dtype=float, device=device)
            E.forward(q, contacts)
            plain.forward(q, contacts)
            vals.append(float(E.values["E_pen"].numpy()[g] - plain.values["E_pen"].numpy()[g]))
        fd[d] = (vals[0] - vals[1]) / (2 * eps)
    assert np.abs(fd).max() > 1e-2
    np.testing.assert_allclose(ad, fd, atol=2e-3 * np.abs(fd).max(), rtol=2e-2)


def test_fk_kernel_gradcheck(shadow, device):
    """warp.autograd.gradcheck on the forward-kinematics kernel alone."""
    from dgn_warp.kernels.fk import forward_kinematics

    h = HandArrays.upload(shadow, device)
    rng = np.random.default_rng(2)
    n, L = 1, shadow.num_links
    pose = np.concatenate([rng.normal(size=3) * 0.05, [1.0, 0.1, 0.0, 0.0, 1.0, 0.2],
                           rng.uniform(shadow.joint_lower, shadow.joint_upper)])[None].astype(np.float32)
    pose_wp = wp.array(pose, dtype=float, device=device, requires_grad=True)
    link_rot = wp.zeros((n, L), dtype=wp.mat33, device=device, requires_grad=True)
    link_pos = wp.zeros((n, L), dtype=wp.vec3, device=device, requires_grad=True)
    assert gradcheck(forward_kinematics, dim=(n, L), device=device, eps=1e-3, atol=2e-3, rtol=2e-2,
                     inputs=[h.link_chain, h.offset_rot, h.offset_pos, h.link_joint, h.joint_axis, h.joint_anchor,
                             pose_wp], outputs=[link_rot, link_pos], show_summary=False, raise_exception=False)


def test_object_sdf_matches_trimesh(device):
    mesh = trimesh.creation.annulus(r_min=0.02, r_max=0.05, height=0.04)  # non-convex: a thick ring
    rng = np.random.default_rng(0)
    near = trimesh.sample.sample_surface(mesh, 300, seed=1)[0] + rng.normal(size=(300, 3)) * 0.01
    far = rng.uniform(-0.08, 0.08, size=(300, 3))
    pts = np.concatenate([near, far])
    ref = -trimesh.proximity.signed_distance(mesh, pts)  # trimesh: positive inside
    assert (ref < 0).sum() > 50 and (ref > 0).sum() > 50, "need points on both sides"
    for winding in (0, 1):
        obj = ObjectArrays(mesh.vertices, mesh.faces, pts[:1], device, winding=bool(winding))
        d = wp.zeros(len(pts), dtype=float, device=device)
        nrm = wp.zeros(len(pts), dtype=wp.vec3, device=device)
        wp.launch(object_sdf_points, dim=len(pts), device=device,
                  inputs=[obj.mesh.id, 1.0, obj.winding,
                          wp.array(pts.astype(np.float32), dtype=wp.vec3, device=device)], outputs=[d, nrm])
        np.testing.assert_allclose(d.numpy(), ref, atol=1e-5)
        n = nrm.numpy()
        np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-4)


def test_object_sdf_sign_on_open_mesh(device):
    """A box with one face missing: winding numbers still put the centre inside and far points outside."""
    mesh = trimesh.creation.box((0.1, 0.1, 0.1))
    keep = np.ones(len(mesh.faces), bool)
    keep[:2] = False  # drop one square side (two triangles)
    open_mesh = trimesh.Trimesh(mesh.vertices, mesh.faces[keep], process=False)
    assert not open_mesh.is_watertight
    pts = np.array([[0.0, 0.0, 0.0], [0.02, -0.01, 0.01], [0.2, 0.0, 0.0], [0.0, 0.0, -0.3]], np.float32)
    obj = ObjectArrays(open_mesh.vertices, open_mesh.faces, pts[:1], device)
    assert obj.winding, "an open mesh must get the winding-number sign"
    d = wp.zeros(len(pts), dtype=float, device=device)
    nrm = wp.zeros(len(pts), dtype=wp.vec3, device=device)
    wp.launch(object_sdf_points, dim=len(pts), device=device,
              inputs=[obj.mesh.id, 1.0, obj.winding, wp.array(pts, dtype=wp.vec3, device=device)],
              outputs=[d, nrm])
    d = d.numpy()
    assert d[0] < 0 and d[1] < 0 and d[2] > 0 and d[3] > 0


def test_penetration_depth_of_a_pushed_hand(shadow, device):
    """Open hand, palm down, pushed a known depth into a large box: the reported depth is that depth."""
    from dgn_warp.hands.kinematics import link_transforms, quat_to_matrix

    mesh = trimesh.creation.box((0.4, 0.4, 0.4))
    pts = trimesh.sample.sample_surface_even(mesh, 20000, seed=0)[0]
    obj = ObjectArrays(mesh.vertices, mesh.faces, pts, device)
    E = GraspEnergy(HandArrays.upload(shadow, device), obj, 1, 4)
    R = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])  # palm normal (-y) -> world -z
    assert np.allclose(R @ shadow.palm_normal, [0, 0, -1])
    joints = np.zeros(shadow.num_joints)
    Rl, pl = link_transforms(shadow, joints, R, np.zeros(3))
    lowest = np.inf  # lowest world z of any collision primitive, analytically
    for g in range(len(shadow.geom_names)):
        li = shadow.geom_link[g]
        Rg = Rl[li] @ quat_to_matrix(shadow.geom_quat[g])
        c = Rl[li] @ shadow.geom_pos[g] + pl[li]
        s = shadow.geom_size[g]
        if shadow.geom_type[g] == GeomType.CAPSULE:
            z = min(c[2] + Rg[2, 2] * s[1], c[2] - Rg[2, 2] * s[1]) - s[0]
        else:
            z = c[2] - np.abs(Rg[2]) @ s
        lowest = min(lowest, z)
    depth = 0.003
    root_z = 0.2 - depth - lowest
    pose = np.concatenate([[0.0, 0.0, root_z], R[:, 0], R[:, 1], joints]).astype(np.float32)[None]
    E.forward(wp.array(pose, dtype=float, device=device), wp.zeros((1, 4), dtype=int, device=device))
    got = E.penetration_depth()[0]
    assert abs(got - depth) < 5e-4, got


@pytest.mark.parametrize("term", [Penetration, SelfPenetration], ids=["E_pen", "E_spen"])
def test_fused_kernels_match_tape_version(shadow, box_mesh, device, term):
    """The fused value-and-gradient kernels (hand-written adjoints) equal the autodiff kernels, value and gradient,
    at poses where the term is active (E_spen: many sphere pairs overlap)."""
    n = 2
    p0 = _poses(shadow, box_mesh, n, 0.45)
    contacts = _two_grasps_contacts(device)
    out = {}
    for fused in (True, False):
        E = _energy(shadow, box_mesh, device, n, _terms_with(term(fused=fused)))
        out[fused] = _value_and_summed_gradient(E, p0, contacts, term.name)
    assert out[False][0][1] > 0.01 and np.all(out[False][0] >= 0), out[False][0]  # active: not vacuous
    assert np.abs(out[False][1]).max() > 0.1
    np.testing.assert_allclose(out[True][0], out[False][0], rtol=1e-4)
    np.testing.assert_allclose(out[True][1], out[False][1], rtol=1e-3, atol=1e-3)


def test_sphere_partners_list_every_pair_under_both_spheres():
    pairs = np.array([[0, 2], [1, 2], [0, 3], [2, 3]])
    start, partner = sphere_partners(pairs, 5)
    assert start.tolist() == [0, 2, 3, 6, 8, 8]  # sphere 4 has no pair
    assert [sorted(partner[start[a]:start[a + 1]].tolist()) for a in range(5)] == [[2, 3], [2], [0, 1, 3], [0, 2], []]


def test_sphere_partner_groups_cut_each_list_into_bounded_runs_on_one_link(shadow):
    """Each sphere's partner list, cut into runs on one link, whose bound about its rep reaches every member's
    surface, and no run can be merged with the next (a new link starts each)."""
    start, partner = sphere_partners(shadow.sphere_pairs, len(shadow.sphere_radius))
    g_start, g_end, rep, radius = sphere_partner_groups(start, partner, shadow.sphere_link, shadow.sphere_center,
                                                        shadow.sphere_radius)
    assert g_start[0] == 0 and g_start[-1] == len(g_end) and np.all(np.diff(g_start) >= 0)
    assert len(g_end) < len(partner) / 3  # runs of several partners each: a broad phase worth having
    for a in range(len(start) - 1):
        begin, prev_link = start[a], -1
        for j in range(g_start[a], g_start[a + 1]):
            run = partner[begin:g_end[j]]
            links = shadow.sphere_link[run]
            assert len(run) > 0 and np.all(links == links[0]) and links[0] != prev_link and rep[j] in run
            reach = np.linalg.norm(shadow.sphere_center[run] - shadow.sphere_center[rep[j]], axis=1)
            assert np.all(reach + shadow.sphere_radius[run] <= radius[j])
            begin, prev_link = g_end[j], links[0]
        assert begin == start[a + 1]


def test_self_penetration_broad_phase_changes_nothing(shadow, box_mesh, device):
    """The fused E_spen kernel gives bit for bit the same value and gradient with its broad phase as with every run
    visited (bounds of 1e9 m), at poses where many pairs overlap, and the broad phase skips most runs."""
    from dgn_warp.kernels.self_penetration import self_penetration_fused

    n = 2
    E = _energy(shadow, box_mesh, device, n)
    E.forward(wp.array(_poses(shadow, box_mesh, n, 0.45), dtype=float, device=device), _two_grasps_contacts(device))
    h, S = E.hand, E.num_spheres
    out = {}
    for label, radius in (("broad", h.sphere_group_radius),
                          ("all", wp.full(h.sphere_group_radius.shape, 1.0e9, dtype=float, device=device))):
        e, d = wp.zeros(n, dtype=float, device=device), wp.zeros((n, S), dtype=wp.vec3, device=device)
        wp.launch(self_penetration_fused, dim=(n, S), device=device,
                  inputs=[h.sphere_radius, h.sphere_partner_start, h.sphere_partner, h.sphere_group_start,
                          h.sphere_group_end, h.sphere_group_rep, radius, E.sphere_pos], outputs=[e, d])
        out[label] = e.numpy(), d.numpy()
    assert out["all"][0].max() > 0.01 and np.abs(out["all"][1]).max() > 0.1  # active
    np.testing.assert_array_equal(out["broad"][0], out["all"][0])
    np.testing.assert_array_equal(out["broad"][1], out["all"][1])
    # not vacuous: most runs are apart from their sphere (the kernel's own test, on the host)
    pos, g_start = E.sphere_pos.numpy(), h.sphere_group_start.numpy()
    owner = np.repeat(np.arange(S), np.diff(g_start))
    gap = np.linalg.norm(pos[:, owner] - pos[:, h.sphere_group_rep.numpy()], axis=2)
    skipped = gap >= (h.sphere_radius.numpy()[owner] + h.sphere_group_radius.numpy())[None]
    assert skipped.mean() > 0.5, skipped.mean()


@wp.kernel
def _closest_points_kernel(tri: wp.array2d[wp.vec3], p: wp.array[wp.vec3], out: wp.array[wp.vec3]):
    i = wp.tid()
    out[i] = closest_point_on_triangle(tri[i, 0], tri[i, 1], tri[i, 2], p[i])


def test_closest_point_on_triangle_matches_trimesh(device):
    """The Voronoi-region closest point that contact_points differentiates equals trimesh's, for points placed
    in every region of their triangle (the 3 vertices, 3 edges and the face)."""
    rng = np.random.default_rng(0)
    n = 4000
    tri = rng.normal(size=(n, 3, 3))
    w = rng.dirichlet(np.ones(3), size=n)
    w[: n // 2] = rng.normal(size=(n // 2, 3)) * 2.0  # barycentric weights outside the triangle: edges, vertices
    w[: n // 2] /= w[: n // 2].sum(axis=1, keepdims=True)
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    p = np.einsum("nk,nkj->nj", w, tri) + rng.normal(size=(n, 1)) * normal
    want = trimesh.triangles.closest_point(tri, p)
    out = wp.zeros(n, dtype=wp.vec3, device=device)
    wp.launch(_closest_points_kernel, dim=n, device=device,
              inputs=[wp.array(tri.astype(np.float32), dtype=wp.vec3, device=device),
                      wp.array(p.astype(np.float32), dtype=wp.vec3, device=device)], outputs=[out])
    got = out.numpy()
    bary = trimesh.triangles.points_to_barycentric(tri, want)
    on_edge_or_vertex = (np.abs(bary) < 1e-6).any(axis=1)
    assert 0.3 < on_edge_or_vertex.mean() < 0.7  # both kinds of region are tested
    np.testing.assert_allclose(got, want, atol=2e-5 * max(1.0, np.abs(p).max()))


def test_sign_grid_matches_trimesh_and_covers_the_box(device):
    """ObjectArrays.sign_grid holds the signed distance at its cell centres (trimesh as the reference), on a
    non-convex ring: 12 cells along the bounding box's longest side, and its box contains the bounding box grown
    by the pad."""
    mesh = trimesh.creation.annulus(r_min=0.02, r_max=0.05, height=0.04)
    pad = 0.015
    obj = ObjectArrays(mesh.vertices, mesh.faces, mesh.vertices[:1], device, grid_cells=12, grid_pad=pad)
    grid = obj.sign_grid.numpy()
    o, c = np.array(obj.grid_origin), obj.grid_cell
    assert np.isclose(c, np.ptp(mesh.bounds, axis=0).max() / 12)
    assert np.all(o <= mesh.bounds[0] - pad + 1e-9)
    assert np.all(o + c * np.array(grid.shape) >= mesh.bounds[1] + pad - 1e-9)
    assert np.all(c * np.array(grid.shape) <= np.ptp(mesh.bounds, axis=0) + 2 * pad + c + 1e-9)  # one cell to spare
    idx = np.stack(np.meshgrid(*[np.arange(s) for s in grid.shape], indexing="ij"), -1).reshape(-1, 3)
    centres = o + c * (idx + 0.5)
    ref = -trimesh.proximity.signed_distance(mesh, centres)
    assert (ref < 0).sum() > 20 and (ref > 0).sum() > 20
    np.testing.assert_allclose(grid.reshape(-1), ref, atol=1e-5)


def test_sphere_clearances_change_no_result_and_spare_queries(shadow, device):
    """E_pen's hand spheres remember the clearance their last query proved and skip queries it still proves: over a
    sequence of poses closing in on a sphere, E_pen and its gradient are bit for bit those of no clearances kept
    (GraspEnergy.sphere_skin 0), and at the end a good share of the spheres skip their query."""
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=0.05)
    n = 4
    # the hands close in on the sphere step by step (1-2 mm a step), so that spheres proved clear come to penetrate
    poses = [_poses(shadow, mesh, n, pull_in) for pull_in in np.linspace(0.62, 0.40, 12)]
    contacts = wp.array(np.array([[3, 40, 77, 130]] * n, dtype=np.int32), dtype=int, device=device)
    energies = {}
    # a coarse sign grid (4 cells) proves few spheres clear, so that the clearances carry the load
    pts = trimesh.sample.sample_surface(mesh, 400, seed=0)[0]
    obj = ObjectArrays(mesh.vertices, mesh.faces, pts, device, grid_cells=4)
    for skin in (0.0, 0.004):
        E = GraspEnergy(HandArrays.upload(shadow, device), obj, n, 4, _terms_with(Penetration()))
        E.sphere_skin = skin
        energies[skin] = E
    assert not energies[0.004].obj.winding  # a closed mesh: the clearances are on
    for pose in poses:
        out = {skin: _value_and_summed_gradient(E, pose, contacts, "E_pen") for skin, E in energies.items()}
        np.testing.assert_array_equal(out[0.004][0], out[0.0][0])
        np.testing.assert_array_equal(out[0.004][1], out[0.0][1])
    assert out[0.0][0].max() > 1e-3  # spheres penetrate: not vacuous
    E = energies[0.004]
    buffers = E.term_buffers["E_pen"]
    x, r = E.sphere_pos.numpy(), E.hand.sphere_radius.numpy()[None]
    spared = buffers["sphere_clear_dist"].numpy() - np.linalg.norm(x - buffers["sphere_clear_pos"].numpy(), axis=2)
    assert (spared > r + 1e-6).mean() > 0.3, (spared > r + 1e-6).mean()


def test_sphere_penetration_is_unchanged_by_the_sign_grid(device):
    """The grid only skips the buried-sphere query where it proves a sphere outside: sphere depths with the real
    grid equal those with a grid that proves nothing, for spheres inside, outside and straddling a non-convex
    ring (and buried ones are found at all)."""
    from dgn_warp.kernels.penetration import sphere_depth

    mesh = trimesh.creation.annulus(r_min=0.02, r_max=0.05, height=0.04)
    obj = ObjectArrays(mesh.vertices, mesh.faces, mesh.vertices[:1], device, grid_cells=16)
    rng = np.random.default_rng(4)
    # on the padded grid and off it (the default pad is 2 cm)
    centres = rng.uniform(mesh.bounds[0] - 0.03, mesh.bounds[1] + 0.03, size=(4000, 3)).astype(np.float32)
    radius = np.full(1, 0.002, np.float32)
    inside = trimesh.proximity.signed_distance(mesh, centres) > 0.003  # buried beyond the sphere's radius
    assert inside.sum() > 100 and (~inside).sum() > 1000
    blind = wp.full(obj.sign_grid.shape, -1.0e9, dtype=float, device=device)  # "maybe inside" everywhere
    out = {}
    for label, grid in (("grid", obj.sign_grid), ("blind", blind)):
        depth = wp.zeros(len(centres), dtype=float, device=device)
        wp.launch(sphere_depth, dim=(len(centres), 1), device=device,
                  inputs=[obj.mesh.id, wp.array(radius, dtype=float, device=device), grid, obj.grid_origin,
                          obj.grid_cell, 0.05, obj.winding,
                          wp.array(centres.reshape(-1, 1, 3), dtype=wp.vec3, device=device)], outputs=[depth])
        out[label] = depth.numpy()
    np.testing.assert_array_equal(out["grid"], out["blind"])
    assert np.all(out["grid"][inside] > 0.002)
    # not vacuous: the grid proves most of the spheres outside (the same test as certainly_outside, on the host)
    g, o, c = obj.sign_grid.numpy(), np.array(obj.grid_origin), obj.grid_cell
    ijk = np.clip(np.floor((centres - o) / c).astype(int), 0, np.array(g.shape) - 1)
    proved = g[tuple(ijk.T)] > np.linalg.norm(centres - (o + c * (ijk + 0.5)), axis=1)
    assert proved.mean() > 0.2 and not proved[inside].any()
    # the pad's purpose: spheres of 8 mm hovering 12-18 mm beyond the bounding box's top are proven clear by their
    # radius (certainly_outside_by), where the nearest boundary cell of an unpadded grid proves almost none
    above = np.column_stack([rng.uniform(mesh.bounds[0][:2], mesh.bounds[1][:2], size=(500, 2)),
                             mesh.bounds[1][2] + rng.uniform(0.012, 0.018, 500)])
    clear = {}
    for pad in (0.0, 0.02):
        arrays = ObjectArrays(mesh.vertices, mesh.faces, mesh.vertices[:1], device, grid_cells=16, grid_pad=pad)
        g, o, c = arrays.sign_grid.numpy(), np.array(arrays.grid_origin), arrays.grid_cell
        ijk = np.clip(np.floor((above - o) / c).astype(int), 0, np.array(g.shape) - 1)
        clear[pad] = (g[tuple(ijk.T)] > np.linalg.norm(above - (o + c * (ijk + 0.5)), axis=1) + 0.008).mean()
    assert clear[0.02] > 0.75 and clear[0.0] < 0.1, clear


def test_force_closure_torque_radius_divides_the_torque_by_the_object_radius(shadow, box_mesh, device):
    """ForceClosure(torque_radius=True): E_fc = |sum n|^2 + |sum x x n|^2 / r^2 with r the object's radius, checked
    against the contacts' own normals and positions (numpy), and its tape gradient against central differences
    (the cancelling part alone: the gravity loads off)."""

    n = 2
    p0 = _poses(shadow, box_mesh, n, 0.45)
    contacts = _two_grasps_contacts(device)
    values = {}
    for scaled in (False, True):
        terms = _terms_with(ForceClosure(torque_radius=scaled, friction=None))
        E = _energy(shadow, box_mesh, device, n, terms)
        E.forward(wp.array(p0, dtype=float, device=device), contacts)
        values[scaled] = E.values["E_fc"].numpy().copy()
        f, t = E.force_sum.numpy(), E.torque_sum.numpy()
    r = E.obj.radius
    assert 0.05 < r < 0.1
    np.testing.assert_allclose(values[False], (f * f).sum(1) + (t * t).sum(1), rtol=1e-5)
    np.testing.assert_allclose(values[True], (f * f).sum(1) + (t * t).sum(1) / r**2, rtol=1e-5)
    assert np.all(values[True] - values[False] > 0.1), "the torque part changed nothing: the check is vacuous"
    # the gradient of the scaled term: tape against central differences
    pose = wp.array(p0, dtype=float, device=device, requires_grad=True)
    ad = _tape_gradient(E, pose, contacts, "E_fc", 1)
    fd = np.zeros_like(ad)
    for d in range(p0.shape[1]):
        vals = []
        for sgn in (1.0, -1.0):
            q = p0.copy()
            q[1, d] += sgn * 1e-3
            E.forward(wp.array(q, dtype=float, device=device), contacts)
            vals.append(float(E.values["E_fc"].numpy()[1]))
        fd[d] = (vals[0] - vals[1]) / 2e-3
    assert np.abs(fd).max() > 1e-2
    np.testing.assert_allclose(ad, fd, atol=2e-3 * max(1.0, np.abs(fd).max()), rtol=2e-2)


def test_penetration_point_area_weights_the_object_points(shadow, box_mesh, device):
    """Penetration(point_area=a): each object point's depth counts (area / points) / a, so the object-points part
    of E_pen scales by that factor, in the fused and the tape kernels alike, value and gradient."""
    n = 2
    p0 = _poses(shadow, box_mesh, n, 0.45)
    contacts = _two_grasps_contacts(device)
    out = {}
    base_energy = _energy(shadow, box_mesh, device, n, DEFAULT_TERMS)
    hand, obj = base_energy.hand, base_energy.obj
    for factor in (None, 2.0, 3.0):
        for fused in (True, False):
            area = None if factor is None else obj.area / obj.surface_points.shape[0] / factor
            E = GraspEnergy(hand, obj, n, 4, _terms_with(Penetration(fused=fused, point_area=area)))
            out[factor, fused] = _value_and_summed_gradient(E, p0, contacts, "E_pen")
    assert abs(E.obj.area - box_mesh.area) < 1e-9
    base, grad = out[None, True]
    two, three = out[2.0, True][0], out[3.0, True][0]
    assert np.all(two - base > 1e-4), "no object point inside the hand: the check is vacuous"
    # E_pen = sphere part + factor * points part: linear in the factor
    np.testing.assert_allclose(three - two, two - base, rtol=1e-3)
    np.testing.assert_allclose(out[3.0, True][1] - out[2.0, True][1], out[2.0, True][1] - grad, rtol=1e-2, atol=1e-3)
    for factor in (2.0, 3.0):
        np.testing.assert_allclose(out[factor, True][0], out[factor, False][0], rtol=1e-4)
        np.testing.assert_allclose(out[factor, True][1], out[factor, False][1], rtol=1e-3, atol=1e-3)


def test_best_force_magnitudes_match_scipy_and_free_the_thumb(device):
    """kernels.contact_forces.best_force_magnitudes against scipy's bounded minimizer of the same objective on
    random contacts, and on a thumb pressing a plate from above against three fingers below (unit forces leave
    a net force of 2 normals, E = 4; magnitudes in [1, 3] cancel it: thumb 3, fingers 1)."""
    from scipy.optimize import minimize

    from dgn_warp.kernels.contact_forces import best_force_magnitudes

    rng = np.random.default_rng(4)
    n, c, scale, ratio = 16, 4, 1.0 / 0.08, 3.0
    pos = rng.normal(size=(n, c, 3)) * 0.05
    nrm = rng.normal(size=(n, c, 3))
    nrm /= np.linalg.norm(nrm, axis=2, keepdims=True)
    # the plate grasp: thumb at the centre of the top face, fingers below around it (torques cancel)
    pos[0] = [[0.0, 0.0, 0.0015], [0.01, 0.0, -0.0015], [-0.005, 0.00866, -0.0015], [-0.005, -0.00866, -0.0015]]
    nrm[0] = [[0, 0, 1], [0, 0, -1], [0, 0, -1], [0, 0, -1]]
    out = wp.zeros((n, c), dtype=float, device=device)
    wp.launch(best_force_magnitudes, dim=n, device=device,
              inputs=[scale, ratio, 200, wp.array(pos.astype(np.float32), dtype=wp.vec3, device=device),
                      wp.array(nrm.astype(np.float32), dtype=wp.vec3, device=device)], outputs=[out])
    w = out.numpy().astype(np.float64)
    A = np.concatenate([nrm, scale * np.cross(pos, nrm)], axis=2)  # (n, c, 6): each contact's unit wrench

    def f(x, k):
        return float(np.sum((x @ A[k]) ** 2))

    assert np.all(w >= 1.0 - 1e-6) and np.all(w <= ratio + 1e-6)
    np.testing.assert_allclose(w[0], [3.0, 1.0, 1.0, 1.0], atol=1e-3)
    assert f(np.ones(c), 0) > 3.9 and f(w[0], 0) < 1e-5
    for k in range(n):
        ref = minimize(f, np.ones(c), args=(k,), bounds=[(1.0, ratio)] * c, method="L-BFGS-B", tol=1e-12)
        assert f(w[k], k) <= f(np.ones(c), k) + 1e-6  # never worse than unit forces
        assert f(w[k], k) <= ref.fun + 1e-3 * max(1.0, ref.fun), (k, f(w[k], k), ref.fun)


def test_force_closure_with_force_ratio_is_differentiable_at_fixed_magnitudes(device):
    """ForceClosure(force_ratio=...) differentiates E_fc with the best magnitudes held fixed. Checked two ways: the
    weighted-sums kernel's adjoint by warp.autograd.gradcheck, and the envelope argument itself: the central
    difference of the minimized E_fc (magnitudes re-solved at each perturbed contact set) equals the partial
    derivative at the fixed magnitudes, on random contacts where the magnitudes leave 1."""
    from dgn_warp.kernels.contact_forces import best_force_magnitudes
    from dgn_warp.kernels.energy import weighted_wrench_sums

    rng = np.random.default_rng(7)
    n, c, ratio = 12, 4, 3.0
    pos = rng.normal(size=(n, c, 3)) * 0.05
    nrm = rng.normal(size=(n, c, 3))
    nrm /= np.linalg.norm(nrm, axis=2, keepdims=True)

    def solve(p, q):
        w = wp.zeros((n, c), dtype=float, device=device)
        wp.launch(best_force_magnitudes, dim=n, device=device,
                  inputs=[1.0, ratio, 400, wp.array(p.astype(np.float32), dtype=wp.vec3, device=device),
                          wp.array(q.astype(np.float32), dtype=wp.vec3, device=device)], outputs=[w])
        return w.numpy().astype(np.float64)

    def value(w, p, q):
        f = np.einsum("gc,gcd->gd", w, q)
        t = np.einsum("gc,gcd->gd", w, np.cross(p, q))
        return (f * f).sum(1) + (t * t).sum(1)

    w = solve(pos, nrm)
    assert np.sum(np.abs(w - 1.0).max(axis=1) > 0.1) >= 3, "magnitudes stayed at 1: the check is vacuous"
    # partial derivative of E wrt the normals at fixed w: dE/dn_i = 2 w_i (f + (t x x_i)), t = sum w x x n
    f = np.einsum("gc,gcd->gd", w, nrm)
    t = np.einsum("gc,gcd->gd", w, np.cross(pos, nrm))
    analytic = 2.0 * w[:, :, None] * (f[:, None, :] + np.cross(t[:, None, :], pos))
    eps = 1e-3
    for i, d in ((0, 0), (1, 2), (3, 1)):
        up, down = nrm.copy(), nrm.copy()
        up[:, i, d] += eps
        down[:, i, d] -= eps
        fd = (value(solve(pos, up), pos, up) - value(solve(pos, down), pos, down)) / (2 * eps)
        np.testing.assert_allclose(fd, analytic[:, i, d], atol=5e-3 * max(1.0, np.abs(analytic).max()))
    # the kernel Warp differentiates: its adjoint against finite differences
    as_wp = lambda a, dt, grad=True: wp.array(a.astype(np.float32), dtype=dt, device=device, requires_grad=grad)  # noqa: E731
    assert gradcheck(weighted_wrench_sums, dim=(n, c), device=device, eps=1e-3, atol=2e-3, rtol=2e-2,
                     inputs=[as_wp(w, float, False), as_wp(pos, wp.vec3), as_wp(nrm, wp.vec3)],
                     outputs=[wp.zeros(n, dtype=wp.vec3, device=device, requires_grad=True),
                              wp.zeros(n, dtype=wp.vec3, device=device, requires_grad=True)],
                     show_summary=False, raise_exception=False)
