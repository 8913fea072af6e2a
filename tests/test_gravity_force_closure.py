"""``ForceClosure(friction=...)``: E_fc plus how well friction-cone contact forces hold the six gravity loads.

The inner solve against scipy's SLSQP and against grasps whose answer is known by hand; the term's tape gradient
(forces held fixed, the envelope theorem) against central differences of the re-solved energy; the object's
centre of mass against trimesh."""

import numpy as np
import pytest
import trimesh
import warp as wp
from scipy.optimize import minimize

from dgn_warp.energy_terms import ForceClosure
from dgn_warp.kernels.contact_forces import gravity_resisting_forces
from dgn_warp.object_arrays import ObjectArrays

MU, LOAD = 0.5, 0.5


def _solve(device, pos, nrm, com=(0.0, 0.0, 0.0), scale=10.0, iterations=3000, mu=MU, load=LOAD, cap=1.0):
    """(n, 6, c, 3) contact forces of the solve, and the (n, 6) residual of each load direction."""
    n, c = pos.shape[:2]
    push = wp.zeros((n, 6, c), dtype=float, device=device)
    tangent = wp.zeros((n, 6, c), dtype=wp.vec3, device=device)
    wp.launch(gravity_resisting_forces, dim=(n, 6), device=device,
              inputs=[scale, mu, cap, load, wp.vec3(*com), iterations,
                      wp.array(pos.astype(np.float32), dtype=wp.vec3, device=device),
                      wp.array(nrm.astype(np.float32), dtype=wp.vec3, device=device)],
              outputs=[push, tangent, wp.zeros((n, 6, c), dtype=wp.vec3, device=device)])
    f = tangent.numpy().astype(np.float64) - push.numpy()[..., None] * nrm[:, None]
    return f, _residual(f, pos, np.asarray(com), scale, load)


def _random_contacts(rng, n, c):
    """(n, c, 3) contact positions [m] about the origin and (n, c, 3) unit normals, roughly outward."""
    pos = rng.normal(size=(n, c, 3)) * 0.05
    nrm = pos / np.linalg.norm(pos, axis=2, keepdims=True) + 0.3 * rng.normal(size=(n, c, 3))
    return pos, nrm / np.linalg.norm(nrm, axis=2, keepdims=True)


def _residual(f, pos, com, scale, load):
    w = np.zeros((6, 3))
    w[np.arange(6), np.arange(6) // 2] = load * (1 - 2 * (np.arange(6) % 2))
    force = f.sum(axis=2) + w
    torque = np.cross(scale * (pos - com)[:, None], f).sum(axis=2)
    return (force ** 2).sum(-1) + (torque ** 2).sum(-1)


def test_gravity_resisting_forces_lie_in_their_cones_and_match_slsqp(device):
    rng = np.random.default_rng(3)
    n, c = 5, 4
    pos, nrm = _random_contacts(rng, n, c)
    f, residual = _solve(device, pos, nrm)
    push = -np.einsum("gjcd,gcd->gjc", f, nrm)
    friction = np.linalg.norm(f + push[..., None] * nrm[:, None], axis=-1)
    assert push.min() >= -1e-5 and push.max() <= 1 + 1e-5 and np.all(friction <= MU * push + 1e-5)
    assert 0.0 < residual.min() < 1e-4 and residual.max() > 0.05, "loads all held or none: a vacuous check"
    for g in range(n):
        for j in range(6):
            def objective(x):
                return float(_residual(x.reshape(1, 1, c, 3), pos[g:g + 1], np.zeros(3), 10.0, LOAD)[0, j])
            cons = []
            for i in range(c):
                ni = nrm[g, i]
                cons += [{"type": "ineq", "fun": lambda x, i=i, ni=ni: -x.reshape(c, 3)[i] @ ni},
                         {"type": "ineq", "fun": lambda x, i=i, ni=ni: 1.0 + x.reshape(c, 3)[i] @ ni},
                         {"type": "ineq", "fun": lambda x, i=i, ni=ni: (MU * (x.reshape(c, 3)[i] @ ni)) ** 2
                          - np.sum((x.reshape(c, 3)[i] - (x.reshape(c, 3)[i] @ ni) * ni) ** 2)}]
            best = min(minimize(objective, x0, constraints=cons, method="SLSQP",
                                options={"maxiter": 500, "ftol": 1e-12}).fun
                       for x0 in (np.zeros(3 * c), -0.5 * nrm[g].ravel()))
            assert residual[g, j] <= best + 1e-4, (g, j, residual[g, j], best)


def test_a_pinch_holds_every_load_through_the_centre_of_mass_and_not_beside_it(device):
    """Two contacts pinching along x [m] at +-2 cm. Through the centre of mass the x loads need a push of 0.5 and
    the lateral ones friction of 0.5 from pushes of 1 (mu = 0.5): all six held, E = 0. With the centre of mass
    3 cm off the pinch along z, a lateral (y) load's torque about it has nothing to oppose it (an x load's is
    opposed, in part, by a couple of friction forces along z). One contact alone
    cannot hold the load that pulls the object off it."""
    pos = np.array([[[0.02, 0.0, 0.0], [-0.02, 0.0, 0.0]]])
    nrm = np.array([[[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]]])
    _, centred = _solve(device, pos, nrm)
    np.testing.assert_allclose(centred, 0.0, atol=1e-6)
    _, beside = _solve(device, pos, nrm, com=(0.0, 0.0, 0.03))
    assert np.all(beside[0, 2:4] > 0.01) and np.all(beside[0, 2:4] > 5.0 * beside[0, :2])
    _, single = _solve(device, pos[:, :1], nrm[:, :1])
    np.testing.assert_allclose(single[0, 1], LOAD ** 2, rtol=1e-4)  # -x pulls the object off its +x contact
    assert single[0, 0] < 1e-6  # +x pushes it onto the contact


def test_gravity_form_gradient_matches_central_differences(shadow, device):
    """d E_fc / d pose of the gravity part (E_fc with friction minus E_fc without: the cancelling part has its own
    check in tests/test_energy.py) from the tape, the forces held fixed, equals central differences with the
    forces solved again at every perturbed pose (iterations enough to converge), at a pose where it is > 0."""
    from dgn_warp.grasp_energy import GraspEnergy
    from dgn_warp.hand_arrays import HandArrays
    from dgn_warp.initialization import InitConfig, PalmAnchors, initial_poses
    from dgn_warp.pose import JOINTS_START
    from dgn_warp.random_streams import GraspKeys

    mesh = trimesh.creation.box((0.08, 0.06, 0.1))
    pts = trimesh.sample.sample_surface(mesh, 400, seed=0)[0]
    obj = ObjectArrays(mesh.vertices, mesh.faces, pts, device)
    hand = HandArrays.upload(shadow, device)
    energies = [GraspEnergy(hand, obj, 2, 4, (term,))
                for term in (ForceClosure(friction=MU, load=LOAD, load_iterations=4000), ForceClosure(friction=None))]
    anchors = PalmAnchors.build(mesh, 2, seed=3, config=InitConfig(hull_inflation=0.0))
    p0 = initial_poses(shadow, anchors, GraspKeys.of(3, np.arange(2))).astype(np.float64)
    p0[:, :3] *= 0.45  # toward the object, as tests/test_energy.py's poses
    p0[:, JOINTS_START:] += np.random.default_rng(0).normal(size=(2, shadow.num_joints)) * 0.4
    p0 = p0.astype(np.float32)
    contacts = wp.array(np.array([[3, 40, 77, 130], [10, 55, 91, 139]], dtype=np.int32), dtype=int, device=device)

    def value(E, p):
        E.forward(wp.array(p, dtype=float, device=device), contacts)
        return float(E.values["E_fc"].numpy()[1])

    def tape_gradient(E):
        pose = wp.array(p0, dtype=float, device=device, requires_grad=True)
        tape = wp.Tape()
        with tape:
            E.forward(pose, contacts, tape)
        tape.backward(grads={E.values["E_fc"]: wp.array([0.0, 1.0], dtype=float, device=device)})
        return pose.grad.numpy()[1].astype(np.float64)

    gravity = value(energies[0], p0) - value(energies[1], p0)
    assert gravity > 1e-3, "the gravity part is 0 at the test pose: the check would be vacuous"
    ad = tape_gradient(energies[0]) - tape_gradient(energies[1])
    eps, fd = 1e-3, np.zeros(p0.shape[1])
    for d in range(p0.shape[1]):
        diff = []
        for sign in (1.0, -1.0):
            q = p0.copy()
            q[1, d] += sign * eps
            diff.append(value(energies[0], q) - value(energies[1], q))
        fd[d] = (diff[0] - diff[1]) / (2 * eps)
    assert np.abs(fd).max() > 1e-2
    np.testing.assert_allclose(ad, fd, atol=2e-3 * max(1.0, np.abs(fd).max()), rtol=3e-2)


def test_the_push_cap_binds_and_the_solve_scales_with_it(device):
    """A pinch along x through the centre of mass: an x load of 2 needs a push of 2 from one contact, so with the
    cap at 1 each x direction is short by exactly 1 (residual 1), and with the cap at 4 every load is held. On
    random contacts the solve is homogeneous: load L and cap C give (L / L')^2 times the residual of load L' and
    cap C L' / L."""
    pos = np.array([[[0.02, 0.0, 0.0], [-0.02, 0.0, 0.0]]])
    nrm = np.array([[[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]]])
    f, capped = _solve(device, pos, nrm, load=2.0, cap=1.0)
    np.testing.assert_allclose(capped[0, :2], 1.0, rtol=1e-4)
    _, free = _solve(device, pos, nrm, load=2.0, cap=4.0)
    np.testing.assert_allclose(free, 0.0, atol=1e-6)
    rng = np.random.default_rng(5)
    pos, nrm = _random_contacts(rng, 6, 4)
    f, small = _solve(device, pos, nrm, load=0.5, cap=0.6)
    f2, large = _solve(device, pos, nrm, load=1.5, cap=1.8)
    assert small.max() > 0.05 and (-np.einsum("gjcd,gcd->gjc", f2, nrm)).max() > 1.0  # pushes above 1
    np.testing.assert_allclose(large, 9.0 * small, rtol=1e-3, atol=1e-6)


def test_push_force_weighs_the_object_as_its_volume_times_density():
    """``ForceClosure.push_cap``: load x push_force / (density x volume x 9.8 m/s^2), the volume against
    trimesh's; 1 without push_force and for a mesh that encloses no volume."""
    box = trimesh.creation.box((0.08, 0.06, 0.1))
    obj = ObjectArrays(box.vertices, box.faces, box.vertices[:8], "cpu")
    np.testing.assert_allclose(obj.volume, box.volume, rtol=1e-9)
    term = ForceClosure(friction=MU, push_force=10.0, density=500.0, load=0.5)
    assert term.push_cap(obj) == pytest.approx(0.5 * 10.0 / (500.0 * 0.08 * 0.06 * 0.1 * 9.8), rel=1e-9)
    assert ForceClosure(friction=MU).push_cap(obj) == 1.0
    square = np.array([[0.0, 0.0, 0.0], [0.05, 0.0, 0.0], [0.05, 0.05, 0.0], [0.0, 0.05, 0.0]])
    flat = ObjectArrays(square, np.array([[0, 1, 2], [0, 2, 3]]), square, "cpu")
    assert flat.volume is None and term.push_cap(flat) == 1.0


def test_center_of_mass_matches_trimesh():
    solid = trimesh.boolean.union([trimesh.creation.box((0.1, 0.02, 0.02)),
                                   trimesh.creation.box((0.02, 0.06, 0.02)).apply_translation((0.04, 0.03, 0.0))],
                                  engine="manifold")
    obj = ObjectArrays(solid.vertices, solid.faces, solid.vertices[:10], "cpu")
    np.testing.assert_allclose(obj.center_of_mass, solid.center_mass, atol=1e-9)
    assert np.linalg.norm(solid.center_mass) > 0.005  # off the frame's origin: the check is not trivial
    np.testing.assert_allclose(obj.volume, solid.volume, rtol=1e-9)


@pytest.mark.parametrize("kwargs, message", [({"friction": -0.1}, "friction"), ({"load": 0.0}, "load"),
                                             ({"load_iterations": 0}, "load_iterations"),
                                             ({"push_force": 0.0}, "push_force"), ({"push_force": float("inf")},
                                                                                   "push_force"),
                                             ({"density": -1.0}, "density"),
                                             ({"min_thickness": -0.01}, "min_thickness")])
def test_gravity_form_rejects_bad_settings(kwargs, message):
    with pytest.raises(ValueError, match=message):
        ForceClosure(**kwargs)


@pytest.mark.parametrize("shape, thickness", [
    (lambda: trimesh.creation.box((0.12, 0.08, 0.015)), 0.015),
    (lambda: trimesh.creation.cylinder(radius=0.06, height=0.003, sections=48), 0.003),
    (lambda: trimesh.creation.cylinder(radius=0.0025, height=0.15, sections=24), 0.005),
])
def test_thickness_is_the_smallest_extent_along_the_principal_axes(shape, thickness):
    """``ObjectArrays.thickness`` of a flat box, a 3 mm disc and a 5 mm rod, turned at random: their thinnest
    dimension, as trimesh's oriented bounding box measures it (an independent fit); ``gravity_applies`` follows
    ``min_thickness``."""
    mesh = shape()
    rotation = trimesh.transformations.random_rotation_matrix(np.random.default_rng(1).random(3))
    mesh.apply_transform(rotation)
    obj = ObjectArrays(mesh.vertices, mesh.faces, mesh.vertices[:8], "cpu")
    reference = float(np.min(mesh.bounding_box_oriented.primitive.extents))
    assert reference == pytest.approx(thickness, rel=0.02)
    assert obj.thickness == pytest.approx(reference, rel=0.02)
    assert not ForceClosure().gravity_applies(obj) and ForceClosure(min_thickness=0.002).gravity_applies(obj)
    assert not ForceClosure(friction=None, min_thickness=0.0).gravity_applies(obj)
