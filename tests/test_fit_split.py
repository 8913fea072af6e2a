"""fit_split: a box fitted around an L-shaped mesh fills the L's notch, where a non-adjacent link sits; splitting
cuts it into parts that clear that link and still cover every mesh point."""

import numpy as np
import pytest

from dgn_warp.hands.fit_split import split_overlapping_fits
from dgn_warp.hands.model import GeomType
from dgn_warp.hands.onboard import FitShape, fit_primitive
from dgn_warp.hands.primitives import primitive_distance
from dgn_warp.hands.kinematics import quat_to_matrix

IDENTITY_XYZW = np.array([0.0, 0.0, 0.0, 1.0])


def _l_shape_points(step=0.002):
    """Grid points [m] filling an L in the xy plane, 20 mm thick: arms 60 mm long and 20 mm wide."""
    g = np.arange(0.0, 0.06 + 1e-9, step)
    x, y, z = np.meshgrid(g, g, np.arange(0.0, 0.02 + 1e-9, step), indexing="ij")
    pts = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
    return pts[(pts[:, 0] <= 0.02 + 1e-9) | (pts[:, 1] <= 0.02 + 1e-9)]


def _split(max_parts):
    points = _l_shape_points()
    fit = fit_primitive(points, FitShape.BOX)
    # link 0 (the root) carries the L; link 1 a box far away; link 2, child of link 1, a 20 mm cube in the notch
    notch_cube = (GeomType.BOX, np.array([0.04, 0.04, 0.01]), IDENTITY_XYZW, np.full(3, 0.01))
    far_box = (GeomType.BOX, np.array([0.3, 0.0, 0.0]), IDENTITY_XYZW, np.full(3, 0.01))
    R, p = np.tile(np.eye(3), (3, 1, 1)), np.zeros((3, 3))
    out, worst = split_overlapping_fits([fit], [points], [0], [(1, far_box), (2, notch_cube)],
                                        np.array([-1, 0, 1]), R, p, tolerance=5e-4, max_parts=max_parts,
                                        fit_primitive=fit_primitive, shape=FitShape.BOX)
    return points, notch_cube, out, worst


def _inside(fit, points):
    t, pos, quat, size = fit
    return primitive_distance(t, np.asarray(size), (points - pos) @ quat_to_matrix(quat))[0] <= 1e-6


def test_one_part_keeps_the_box_that_fills_the_notch():
    _, _, out, worst = _split(max_parts=1)
    assert len(out[0]) == 1
    assert worst == pytest.approx(0.01, abs=1e-3)  # the cube sits 10 mm deep in the L's bounding box


def test_split_parts_clear_the_notch_and_cover_the_mesh():
    points, cube, out, worst = _split(max_parts=4)
    parts = out[0]
    assert 2 <= len(parts) <= 4
    assert worst <= 5e-4
    covered = np.zeros(len(points), dtype=bool)
    for part in parts:
        covered |= _inside(part, points)
    assert covered.all()
    # no part reaches into the cube: its centre and a shell 1 mm inside its faces lie outside every part
    g = np.linspace(-0.009, 0.009, 7)
    probe = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3) + cube[1]
    for part in parts:
        assert not _inside(part, probe).any()
