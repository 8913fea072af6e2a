"""A picture of a hand spec for checking it at a glance (``dgn-warp hand show``).

The hand in its canonical pose, root frame = world frame, from three views: facing the palm (the camera on the
palm-normal side), from the side, and along the fingers. Drawn with the rasterizer of :mod:`dgn_warp.render`:

- the collision primitives (what synthesis and validation use, not the visual meshes), in the hand's orange;
- the contact candidates as small red balls on them (hidden where the hand covers them, as they would be);
- the self-penetration spheres as purple outlines, over everything (they lie inside the primitives);
- the palm normal as a green arrow from the palm centre, 5 cm long.
"""

from __future__ import annotations

import os

import numpy as np

from dgn_warp.hands.kinematics import link_transforms
from dgn_warp.io_utils import atomic_path
from dgn_warp.render import HAND_RGB, Camera, hand_mesh_local, project_points, render_meshes

__all__ = ["CANDIDATE_RGB", "SPHERE_RGB", "NORMAL_RGB", "hand_views", "render_hand_sheet"]

CANDIDATE_RGB = (220, 30, 30)  # red
SPHERE_RGB = (150, 60, 200)  # purple
NORMAL_RGB = (30, 170, 60)  # green
NORMAL_LENGTH = 0.05  # [m] the palm-normal arrow
MARKER_RADIUS = 0.002  # [m] a contact candidate's ball


def _ball(radius: float) -> tuple[np.ndarray, np.ndarray]:
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=1, radius=radius)
    return np.asarray(m.vertices), np.asarray(m.faces)


def _arrow(start: np.ndarray, direction: np.ndarray, length: float) -> tuple[np.ndarray, np.ndarray]:
    """A shaft and a cone along unit ``direction`` from ``start`` [m]: vertices (V, 3), faces (F, 3)."""
    import trimesh

    shaft = trimesh.creation.cylinder(radius=length * 0.05, height=length * 0.8, sections=12)
    shaft.apply_translation([0, 0, length * 0.4])
    cone = trimesh.creation.cone(radius=length * 0.12, height=length * 0.2, sections=12)
    cone.apply_translation([0, 0, length * 0.8])
    m = trimesh.util.concatenate([shaft, cone])
    z = np.asarray(direction, dtype=np.float64)
    x = np.cross(z, [1.0, 0, 0] if abs(z[0]) < 0.9 else [0, 1.0, 0])
    x /= np.linalg.norm(x)
    R = np.stack([x, np.cross(z, x), z], axis=1)
    return np.asarray(m.vertices) @ R.T + start, np.asarray(m.faces)


def hand_views(hand) -> list[tuple[str, Camera]]:
    """The three cameras: (label, Camera). The finger direction is from the palm centre to the mean link origin,
    made orthogonal to the palm normal."""
    _, p = link_transforms(hand, hand.canonical_joints)
    n = np.asarray(hand.palm_normal, dtype=np.float64)
    f = p[1:].mean(axis=0) - hand.palm_center if hand.num_links > 1 else np.array([0.0, 0.0, 1.0])
    f = f - (f @ n) * n
    if np.linalg.norm(f) < 1e-9:
        f = np.eye(3)[np.argmin(np.abs(n))]
        f = f - (f @ n) * n
    f /= np.linalg.norm(f)
    side = np.cross(f, n)
    # a slight tilt keeps faces seen edge-on visible
    return [("palm", Camera(direction=tuple(n + 0.15 * side), up=tuple(f), margin=0.08)),
            ("side", Camera(direction=tuple(side + 0.15 * n), up=tuple(f), margin=0.08)),
            ("fingertips", Camera(direction=tuple(f + 0.15 * side), up=tuple(n), margin=0.08))]


def _scene(hand):
    """Meshes (vertices, faces, rgb) of the posed hand, markers and arrow; sphere centres (S, 3) [m]."""
    v_local, v_link, faces = hand_mesh_local(hand)
    R, p = link_transforms(hand, hand.canonical_joints)
    hv = np.einsum("vij,vj->vi", R[v_link], v_local) + p[v_link]
    meshes = [(hv, faces, HAND_RGB)]
    c = np.einsum("kij,kj->ki", R[hand.contact_link], hand.contact_point) + p[hand.contact_link]
    if len(c):
        bv, bf = _ball(MARKER_RADIUS)
        k = len(c)
        meshes.append(((bv[None] + c[:, None]).reshape(-1, 3),
                       (bf[None] + len(bv) * np.arange(k)[:, None, None]).reshape(-1, 3), CANDIDATE_RGB))
    meshes.append((*_arrow(np.asarray(hand.palm_center, np.float64), hand.palm_normal, NORMAL_LENGTH), NORMAL_RGB))
    s = np.einsum("kij,kj->ki", R[hand.sphere_link], hand.sphere_center) + p[hand.sphere_link]
    return meshes, s


def render_hand_sheet(path: str, hand, *, tile: int = 320, title: str | None = None) -> str:
    """Write the three views of ``hand`` side by side as a PNG at ``path`` (atomically); returns its absolute path.
    The image is ``3 * tile + 4`` pixels wide and ``tile + 28`` high."""
    from PIL import Image, ImageDraw

    meshes, spheres = _scene(hand)
    r = np.asarray(hand.sphere_radius, dtype=np.float64)
    # frame on everything drawn, the spheres' extents included
    frame = np.concatenate([m[0] for m in meshes] + ([spheres + r[:, None], spheres - r[:, None]] if len(r) else []))
    head, gap = 28, 2
    sheet = Image.new("RGB", (3 * tile + 2 * gap, head + tile), (200, 200, 200))
    draw = ImageDraw.Draw(sheet)
    draw.rectangle([0, 0, sheet.width, head - 1], fill=(255, 255, 255))
    draw.text((8, 8), title or (f"{hand.name}: canonical pose; {len(hand.contact_link)} contact candidates (red), "
                                f"{len(r)} penetration spheres (purple), palm normal (green)"), fill=(0, 0, 0))
    for t, (label, cam) in enumerate(hand_views(hand)):
        img, _ = render_meshes(meshes, width=tile, height=tile, camera=cam, frame=frame)
        tile_img = Image.fromarray(img)
        d = ImageDraw.Draw(tile_img)
        if len(r):
            xy, _, scale = project_points(spheres, frame, camera=cam, width=tile, height=tile)
            for (x, y), rad in zip(xy, r * scale):
                d.ellipse([x - rad, y - rad, x + rad, y + rad], outline=SPHERE_RGB)
        d.text((6, 4), label, fill=(0, 0, 0))
        sheet.paste(tile_img, (t * (tile + gap), head))
    with atomic_path(path) as tmp:
        sheet.save(tmp, format="PNG")
    return os.path.abspath(path)
