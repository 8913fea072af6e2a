"""`dgn-warp hand show`: the PNG is written at the documented size, shows the candidates, spheres and palm normal
in their colours, differs between hands, and bad outputs are refused before any work."""

import numpy as np
import pytest
from PIL import Image

from dgn_warp.cli import main
from dgn_warp.hand_view import CANDIDATE_RGB, NORMAL_RGB, SPHERE_RGB

TILE = 160


def _show(hand, path):
    assert main(["hand", "show", hand, "--out", str(path), "--tile", str(TILE)]) == 0
    return np.asarray(Image.open(path).convert("RGB")).astype(int)


def _count(img, rgb, tol=40):
    """Pixels within ``tol`` of the colour, or of the colour scaled by the shading (hue kept)."""
    want = np.asarray(rgb, dtype=float)
    flat = img.reshape(-1, 3).astype(float)
    scale = (flat @ want) / (want @ want)
    near = np.abs(flat - scale[:, None] * want).max(axis=1) < tol
    return int((near & (scale > 0.5) & (scale < 1.2)).sum())


@pytest.fixture(scope="module")
def pictures(tmp_path_factory):
    d = tmp_path_factory.mktemp("show")
    return {h: _show(h, d / f"{h}.png") for h in ("shadow", "allegro")}


def test_size_and_markers(pictures):
    for img in pictures.values():
        assert img.shape == (TILE + 28, 3 * TILE + 4, 3)
        assert _count(img, CANDIDATE_RGB) > 30  # the red candidate balls
        assert _count(img, SPHERE_RGB, tol=30) > 200  # the purple sphere outlines
        assert _count(img, NORMAL_RGB) > 20  # the green palm-normal arrow
        assert _count(img, (235, 160, 90), tol=30) > 2000  # the hand's orange primitives


def test_hands_differ(pictures):
    a, b = pictures["shadow"], pictures["allegro"]
    assert (np.abs(a - b).max(axis=2) > 30).mean() > 0.05


def test_no_candidates_means_no_red(tmp_path):
    import json

    from dgn_warp.hands import read_spec

    spec, _ = read_spec("shadow")
    gen = spec["generated"]
    gen["contact_links"], gen["contact_points"], gen["contact_normals"] = gen["contact_links"][:1], \
        gen["contact_points"][:1], gen["contact_normals"][:1]
    # the spec names the ShadowHand's files relative to its package, so it can live anywhere
    path = tmp_path / "one_candidate.json"
    path.write_text(json.dumps(spec))
    img = _show(str(path), tmp_path / "one.png")
    assert _count(img, CANDIDATE_RGB) < 60


@pytest.mark.parametrize("out", ["picture.jpg", "folder"])
def test_bad_output_is_refused(tmp_path, capsys, out):
    (tmp_path / "folder").mkdir()
    assert main(["hand", "show", "shadow", "--out", str(tmp_path / out)]) == 2
    assert str(tmp_path / out) in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["folder"]


def test_unknown_hand_exits_2(tmp_path, capsys):
    assert main(["hand", "show", "nosuch", "--out", str(tmp_path / "x.png")]) == 2
    assert "unknown hand" in capsys.readouterr().err and not (tmp_path / "x.png").exists()
