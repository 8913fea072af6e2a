"""MeshQuery, the Warp signed distances of Q1's contact search, against trimesh as the independent reference."""

import numpy as np
import pytest
import trimesh
from trimesh.proximity import ProximityQuery

from dgn_warp.mesh_query import MeshQuery


def _near_and_far(mesh, seed):
    rng = np.random.default_rng(seed)
    near = trimesh.sample.sample_surface(mesh, 1500, seed=seed)[0] + rng.normal(size=(1500, 3)) * 0.004
    far = rng.uniform(mesh.bounds[0] - 0.05, mesh.bounds[1] + 0.05, size=(500, 3))
    return np.concatenate([near, far])


@pytest.mark.parametrize("shape", ["ring", "mug"])
def test_signed_distance_matches_trimesh(shape, device):
    if shape == "ring":
        mesh = trimesh.creation.annulus(r_min=0.02, r_max=0.05, height=0.04)  # non-convex, with creases
    else:
        from dgn_warp.objects import load_object

        mesh = load_object("mug").trimesh
    pts = _near_and_far(mesh, 3)
    ref = ProximityQuery(mesh).signed_distance(pts)  # positive inside, as MeshQuery
    got = MeshQuery(mesh.vertices, mesh.faces, device=device).signed_distance(pts)
    assert got.shape == (len(pts),)
    np.testing.assert_array_equal(np.sign(got[np.abs(ref) > 1e-5]), np.sign(ref[np.abs(ref) > 1e-5]))
    # Warp's query runs in float32; its distances of points inside agree with trimesh's to 18 um at worst (measured,
    # 1 point of 2000 on the mug; 99 % agree to 2 um): 2 % of the 1 mm touch threshold the search compares against
    np.testing.assert_allclose(got, ref, atol=3e-5)
    assert np.mean(np.abs(got - ref) < 2e-6) > 0.98
    assert MeshQuery(mesh.vertices, mesh.faces, device=device).signed_distance(np.zeros((0, 3))).shape == (0,)


class _TrimeshSigns:
    """The signed distances the contact search used before MeshQuery: trimesh's."""

    def __init__(self, vertices, faces, device=None):
        self._pq = ProximityQuery(trimesh.Trimesh(vertices, faces, process=False))

    def signed_distance(self, points):
        return self._pq.signed_distance(np.asarray(points, np.float64).reshape(-1, 3))


def test_warp_signed_distances_change_no_contact_and_no_q1(shadow, monkeypatch):
    """Q1's contacts (links, points, normals) and Q1 itself are those of trimesh's signed distances, on grasps of a
    short synthesis on the mug (contacts near the rim and the handle, where signs are hardest)."""
    import dgn_warp.mesh_query
    from dgn_warp.annealing import AnnealingConfig
    from dgn_warp.config import SynthesisConfig
    from dgn_warp.contacts import grasp_contacts, grasp_q1
    from dgn_warp.objects import load_object
    from dgn_warp.pipeline.synthesizer import synthesize

    obj = load_object("mug")
    cfg = SynthesisConfig(num_grasps=8, seed=3, annealing=AnnealingConfig(steps=600))
    grasps = synthesize(shadow, obj, cfg, device="cpu", progress=False).grasps
    warp_contacts, warp_q1 = grasp_contacts(shadow, grasps, obj), grasp_q1(shadow, grasps, obj, mu=0.5)
    monkeypatch.setattr(dgn_warp.mesh_query, "MeshQuery", _TrimeshSigns)
    ref_contacts, ref_q1 = grasp_contacts(shadow, grasps, obj), grasp_q1(shadow, grasps, obj, mu=0.5)
    assert sum(len(c[2]) for c in ref_contacts) >= 8  # the grasps touch: the comparison says something
    for (p, n, links), (rp, rn, rlinks) in zip(warp_contacts, ref_contacts):
        np.testing.assert_array_equal(links, rlinks)
        np.testing.assert_allclose(p, rp, atol=1e-5)
        np.testing.assert_allclose(n, rn, atol=1e-6)
    np.testing.assert_allclose(warp_q1, ref_q1, atol=1e-4)
