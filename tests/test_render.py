"""The software rasterizer and the contact sheet."""

import os

import numpy as np
import pytest
import trimesh
from PIL import Image

from dgn_warp.energy_terms import ENERGY_TERMS
from dgn_warp.grasps import GraspSet
from dgn_warp.hands import load_hand
from dgn_warp.hands.kinematics import axis_angle_matrix, matrix_to_quat
from dgn_warp.render import Camera, render_contact_sheet, render_grasp, render_meshes

RADIUS = 0.05  # [m] the test object: a sphere at the origin


@pytest.fixture(scope="module")
def hand():
    return load_hand("shadow")


@pytest.fixture(scope="module")
def sphere():
    from dgn_warp.objects import object_from_arrays

    m = trimesh.creation.icosphere(subdivisions=3, radius=RADIUS)
    return object_from_arrays(m.vertices, m.faces, scale=RADIUS, source="icosphere")


@pytest.fixture(scope="module")
def grasps(hand):
    """12 grasps around the sphere: palm centre on the surface, palm facing the centre, fingers half closed."""
    n = 12
    rots, pos = [], []
    for i in range(n):
        R = axis_angle_matrix(np.array([0.0, 0.0, 1.0]), 2 * np.pi * i / n)
        # palm normal (root frame) mapped to the world must point at the centre, from a point on the surface
        palm_c = -(R @ hand.palm_normal) * RADIUS
        rots.append(R)
        pos.append(palm_c - R @ hand.palm_center)
    joints = np.clip(hand.canonical_joints + np.linspace(0, 0.6, n)[:, None], hand.joint_lower, hand.joint_upper)
    return GraspSet(
        hand=hand.name, joint_names=hand.joint_names, root_position=np.array(pos, np.float32),
        root_orientation=np.array([np.roll(matrix_to_quat(R), 1) for R in rots], np.float32),
        joint_positions=joints.astype(np.float32), energy=np.zeros(n, np.float32),
        terms={k: np.zeros(n, np.float32) for k in ENERGY_TERMS}, passed_filter=np.ones(n, bool))


def _classes(img: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Masks of object-coloured (blue) and hand-coloured (orange) pixels; shading scales but keeps the hue."""
    r, b = img[..., 0].astype(int), img[..., 2].astype(int)
    return b > r + 20, r > b + 20


def test_rasterizer_coverage_and_depth():
    cam = Camera(direction=(0, 0, 1), up=(0, 1, 0), margin=0.1, supersample=1)
    quad = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], dtype=float)
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    img, ids = render_meshes([(quad, faces, (255, 0, 0))], width=100, height=100, camera=cam)
    # the square fills the framed area, 80 x 80 pixels, without cracks along its diagonal
    assert (ids == 0).sum() == 80 * 80
    assert np.all(img[ids == 0][:, 1] == 0) and np.all(img[ids == -1] == 255)
    # a smaller square in front (camera at +z) hides the big one where they overlap, whatever the draw order
    small = quad * [0.5, 0.5, 1] + [0, 0, 0.1]
    for order in ((0, 1), (1, 0)):
        meshes = [(quad, faces, (255, 0, 0)), (small, faces, (0, 0, 255))]
        meshes = [meshes[k] for k in order]
        _, ids = render_meshes(meshes, width=100, height=100, camera=cam)
        front = order.index(1)
        assert ids[50, 50] == front and (ids == front).sum() == 40 * 40


def test_contact_sheet(tmp_path, hand, grasps, sphere):
    path = str(tmp_path / "sheet" / "grasps.png")
    out = render_contact_sheet(path, hand, grasps, sphere, cols=4, tile=160, title="test")
    assert out == os.path.abspath(path) and os.path.isfile(path)
    assert not [f for f in os.listdir(tmp_path / "sheet") if f.startswith(".tmp")]
    img = np.asarray(Image.open(path).convert("RGB"))
    assert img.shape == (28 + 3 * 160 + 2 * 2, 4 * 160 + 3 * 2, 3)
    assert img.std() > 30
    obj, hnd = _classes(img)
    assert obj.mean() > 0.03 and hnd.mean() > 0.03


def test_hand_drawn_next_to_object(hand, grasps, sphere):
    tile = 128
    for i in (0, 5):
        img, ids = render_grasp(hand, grasps, i, sphere, tile=tile)
        obj, hnd = _classes(img)
        assert obj.sum() > 200 and hnd.sum() > 200
        # the ids agree with the colours away from silhouettes
        assert np.mean(ids[obj] == 0) > 0.95 and np.mean(ids[hnd] == 1) > 0.95
        yo, xo = np.nonzero(obj)
        yh, xh = np.nonzero(hnd)
        centroid_gap = np.hypot(yo.mean() - yh.mean(), xo.mean() - xh.mean())
        assert centroid_gap < 0.35 * tile
        # the palm touches the sphere, so their silhouettes touch or overlap: some hand pixel borders an object one
        gap = np.min(np.hypot(yo[:, None] - yh[None, ::7], xo[:, None] - xh[None, ::7]))
        assert gap <= 3
    far = grasps.subset([0])
    far.root_position[:] += np.array([1.0, 0.0, 0.0], np.float32)  # a metre away: both shrink, far apart
    img, _ = render_grasp(hand, far, 0, sphere, tile=tile)
    obj, hnd = _classes(img)
    yo, xo = np.nonzero(obj)
    yh, xh = np.nonzero(hnd)
    assert np.hypot(yo.mean() - yh.mean(), xo.mean() - xh.mean()) > 0.5 * tile


def test_collision_geometry_fallback(grasps, sphere, tmp_path):
    """A hand loaded without visual meshes is drawn from its capsules and boxes."""
    bare = load_hand("shadow", visuals=False)
    img, ids = render_grasp(bare, grasps, 3, sphere, tile=96)
    assert (ids == 1).sum() > 300 and (ids == 0).sum() > 300
    path = render_contact_sheet(str(tmp_path / "bare.png"), bare, grasps, sphere,
                                indices=[3], tile=400)
    assert os.path.isfile(path)
