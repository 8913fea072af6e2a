"""A small numpy software rasterizer and the grasp contact sheet built on it.

No GPU or display is needed: triangles are projected by an orthographic camera looking at the scene from a fixed
oblique direction, rasterized with a z-buffer (vectorized over triangles grouped by screen size) and flat Lambert
shaded, two-sided (hand meshes are not guaranteed to be consistently wound). The contact sheet shows one tile per
grasp: the object in one colour, the posed hand visual meshes in another, labelled with the grasp index.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Sequence

import numpy as np

from dgn_warp.hands import GeomType
from dgn_warp.hands.kinematics import link_transforms, quat_to_matrix, wxyz_to_matrix
from dgn_warp.io_utils import atomic_path

__all__ = ["Camera", "OBJECT_RGB", "HAND_RGB", "BACKGROUND_RGB", "project_points", "render_meshes", "hand_mesh_local",
           "posed_hand_mesh", "render_grasp", "render_contact_sheet"]

OBJECT_RGB = (90, 140, 220)  # blue: hue far from the hand's, so tiles can be told apart by colour alone
HAND_RGB = (235, 160, 90)  # orange
BACKGROUND_RGB = (255, 255, 255)


@dataclasses.dataclass(frozen=True, kw_only=True)
class Camera:
    """Orthographic view, auto-framed on whatever is rendered (object frame = world frame)."""

    direction: tuple[float, float, float] = (0.6, -0.7, 0.45)  # from the scene toward the camera; need not be unit
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)  # world direction that appears upward
    margin: float = 0.06  # fraction of the image size left empty on every side
    ambient: float = 0.3  # shade of faces turned away from the light, 0..1
    supersample: int = 2  # render at this multiple of the size and box-filter down (anti-aliasing)


def _camera_basis(cam: Camera) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit (right, up, toward-camera) vectors (3,) each."""
    back = np.asarray(cam.direction, dtype=np.float64)
    back /= np.linalg.norm(back)
    up = np.asarray(cam.up, dtype=np.float64)
    if abs(np.dot(up, back)) > 0.999:  # looking along "up": any perpendicular will do
        up = np.eye(3)[np.argmin(np.abs(back))]
    right = np.cross(up, back)
    right /= np.linalg.norm(right)
    return right, np.cross(back, right), back


def _rasterize(xy: np.ndarray, depth: np.ndarray, faces: np.ndarray, width: int, height: int,
               max_candidates: int = 1 << 20) -> np.ndarray:
    """Face id (height, width) int64 of the nearest triangle at each pixel centre, -1 where none.

    ``xy`` (V, 2) are pixel coordinates (x right, y down; pixel (i, j) has its centre at (i + 0.5, j + 0.5)),
    ``depth`` (V,) distance along the view (smaller = nearer), ``faces`` (F, 3) vertex indices.
    """
    tri = xy[faces]  # (F, 3, 2)
    tz = depth[faces]  # (F, 3)
    x, y = tri[..., 0], tri[..., 1]  # (F, 3) each
    area2 = (x[:, 1] - x[:, 0]) * (y[:, 2] - y[:, 0]) - (y[:, 1] - y[:, 0]) * (x[:, 2] - x[:, 0])
    # candidate pixels: centres inside the triangle's bounding box, clipped to the image
    i0 = np.clip(np.ceil(x.min(1) - 0.5), 0, width).astype(np.int64)
    i1 = np.clip(np.floor(x.max(1) - 0.5), -1, width - 1).astype(np.int64)
    j0 = np.clip(np.ceil(y.min(1) - 0.5), 0, height).astype(np.int64)
    j1 = np.clip(np.floor(y.max(1) - 0.5), -1, height - 1).astype(np.int64)
    bw, bh = i1 - i0 + 1, j1 - j0 + 1
    keep = (bw > 0) & (bh > 0) & (np.abs(area2) > 1e-12)
    # Each barycentric weight is an affine function of the pixel centre, w_k = A_k cx + B_k cy + C_k, taken
    # relative to the box corner so float32 keeps sub-pixel precision. Depth is affine too (orthographic view).
    inv = np.where(keep, 1.0 / np.where(keep, area2, 1.0), 0.0)
    ox, oy = i0 + 0.5, j0 + 0.5
    xr, yr = x - ox[:, None], y - oy[:, None]
    coef = []
    for k in range(3):
        b, c = (k + 1) % 3, (k + 2) % 3  # w_k is the signed area of (p, v_b, v_c) over the triangle's
        A = (yr[:, b] - yr[:, c]) * inv
        B = (xr[:, c] - xr[:, b]) * inv
        C = (xr[:, b] * yr[:, c] - xr[:, c] * yr[:, b]) * inv
        coef.append((A, B, C))
    zA = sum(coef[k][0] * tz[:, k] for k in range(3))
    zB = sum(coef[k][1] * tz[:, k] for k in range(3))
    zC = sum(coef[k][2] * tz[:, k] for k in range(3))
    coef = np.stack([np.stack(c, 1) for c in coef] + [np.stack([zA, zB, zC], 1)], 1).astype(np.float32)  # (F,4,3)
    # Group triangles by power-of-two box width and height, so each group is one dense (T, kw * kh) array job
    # with at most 4x wasted candidates.
    kw = np.where(keep, 2 ** np.ceil(np.log2(np.maximum(bw, 1))).astype(np.int64), 0)
    kh = np.where(keep, 2 ** np.ceil(np.log2(np.maximum(bh, 1))).astype(np.int64), 0)
    group = kw * (1 << 20) + kh
    frag_pix, frag_z, frag_face = [], [], []
    for gkey in np.unique(group[keep]):
        gw, gh = int(gkey >> 20), int(gkey & ((1 << 20) - 1))
        ids = np.flatnonzero(group == gkey)
        dy, dx = np.divmod(np.arange(gw * gh), gw)
        dx, dy = dx.astype(np.float32), dy.astype(np.float32)
        step = max(1, max_candidates // (gw * gh))
        for s in range(0, len(ids), step):
            f = ids[s:s + step]
            cf = coef[f]
            w = cf[:, :3, 0, None] * dx + cf[:, :3, 1, None] * dy + cf[:, :3, 2, None]  # (T, 3, kw*kh)
            # a small tolerance closes cracks between triangles sharing an edge
            ins = (w.min(axis=1) >= -1e-5) & (dx <= bw[f, None] - 1) & (dy <= bh[f, None] - 1)
            r, col = np.nonzero(ins)
            c = cf[r, 3]
            frag_z.append(c[:, 0] * dx[col] + c[:, 1] * dy[col] + c[:, 2])
            frag_pix.append((j0[f[r]] + dy[col].astype(np.int64)) * width + i0[f[r]] + dx[col].astype(np.int64))
            frag_face.append(f[r])
    out = np.full(height * width, -1, dtype=np.int64)
    if frag_pix:
        pix = np.concatenate(frag_pix)
        z = np.concatenate(frag_z)
        face = np.concatenate(frag_face)
        zbuf = np.full(height * width, np.inf, dtype=np.float32)
        np.minimum.at(zbuf, pix, z)
        win = z <= zbuf[pix]  # the nearest fragment(s) of each pixel; on exact ties either face is fine
        out[pix[win]] = face[win]
    return out.reshape(height, width)


def project_points(points: np.ndarray, frame: np.ndarray, *, camera: Camera = Camera(), width: int = 256,
                   height: int = 256) -> tuple[np.ndarray, np.ndarray, float]:
    """Pixel coordinates (N, 2) (x right, y down), view depth (N,) [m] (smaller = nearer) and the scale [pixels per
    metre] of world ``points`` (N, 3) in a ``width`` x ``height`` image framed on the bounds of ``frame`` (M, 3)."""
    right, up, back = _camera_basis(camera)
    frame = np.asarray(frame, dtype=np.float64).reshape(-1, 3)
    fx, fy = frame @ right, frame @ up
    lo = np.array([fx.min(), fy.min()])
    hi = np.array([fx.max(), fy.max()])
    extent = max(hi[0] - lo[0], hi[1] - lo[1], 1e-9)
    scale = min(width, height) * (1 - 2 * camera.margin) / extent  # pixels per metre
    centre = (lo + hi) / 2
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    sx, sy = points @ right, points @ up
    xy = np.stack([(sx - centre[0]) * scale + width / 2, height / 2 - (sy - centre[1]) * scale], axis=1)
    return xy, -(points @ back), scale


def render_meshes(meshes: Sequence[tuple[np.ndarray, np.ndarray, Sequence[int]]], *, width: int = 256,
                  height: int = 256, camera: Camera = Camera(), background: Sequence[int] = BACKGROUND_RGB,
                  frame: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Render ``meshes`` — (vertices (V, 3) [m], faces (F, 3) int, rgb 0..255) each — framed to fit the image
    (framed on the points ``frame`` (M, 3) [m] instead when given, e.g. to leave room for overlays).

    Returns the image (height, width, 3) uint8 and a mesh-id image (height, width) int16 (-1 background; computed at
    the supersampled resolution and subsampled, so it is exact only away from silhouettes).
    """
    ss = max(1, int(camera.supersample))
    W, H = width * ss, height * ss
    right, up, back = _camera_basis(camera)
    verts, faces, mesh_of_face = [], [], []
    off = 0
    for m, (v, f, _) in enumerate(meshes):
        v = np.asarray(v, dtype=np.float64).reshape(-1, 3)
        f = np.asarray(f, dtype=np.int64).reshape(-1, 3)
        verts.append(v)
        faces.append(f + off)
        mesh_of_face.append(np.full(len(f), m, dtype=np.int64))
        off += len(v)
    bg = np.asarray(background, dtype=np.float64)
    if off == 0:
        return np.broadcast_to(bg.astype(np.uint8), (height, width, 3)).copy(), np.full((height, width), -1, np.int16)
    V = np.concatenate(verts)
    F = np.concatenate(faces)
    mesh_of_face = np.concatenate(mesh_of_face)
    xy, depth, _ = project_points(V, V if frame is None else frame, camera=camera, width=W, height=H)
    face_id = _rasterize(xy, depth, F, W, H)
    # flat Lambert shading, two-sided: each face normal is turned toward the camera before lighting
    tri = V[F]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
    n *= np.where(n @ back < 0, -1.0, 1.0)[:, None]
    light = back + 0.6 * up + 0.3 * right  # near the camera, a little above and right: faces turned to us are bright
    light /= np.linalg.norm(light)
    shade = camera.ambient + (1 - camera.ambient) * np.clip(n @ light, 0.0, 1.0)
    rgb = np.array([m[2] for m in meshes], dtype=np.float64)[mesh_of_face] * shade[:, None]  # (F, 3)
    hit = face_id >= 0
    img = np.empty((H, W, 3))
    img[:] = bg
    img[hit] = rgb[face_id[hit]]
    ids = np.where(hit, mesh_of_face[np.maximum(face_id, 0)], -1)
    if ss > 1:
        img = img.reshape(height, ss, width, ss, 3).mean(axis=(1, 3))
        ids = ids[ss // 2::ss, ss // 2::ss]
    return np.clip(np.rint(img), 0, 255).astype(np.uint8), ids.astype(np.int16)


def hand_mesh_local(hand) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The hand's render mesh in link frames: vertices (V, 3) [m], their link ids (V,), faces (F, 3).

    The visual meshes when the hand has them, else its collision capsules and boxes (a hand loaded without visuals).
    """
    parts = [(v.vertices, v.faces, v.link) for v in hand.visuals]
    if not parts:
        import trimesh

        for g in range(len(hand.geom_names)):
            t, s = int(hand.geom_type[g]), hand.geom_size[g]
            if t == GeomType.BOX:
                m = trimesh.creation.box(extents=2 * np.asarray(s))
            elif t == GeomType.CAPSULE:
                m = trimesh.creation.capsule(height=2 * s[1], radius=s[0], count=[8, 8])
                m.apply_translation(-m.bounds.mean(axis=0))  # centre it whatever trimesh's convention
            else:
                m = trimesh.creation.icosphere(subdivisions=2, radius=s[0])
            v = np.asarray(m.vertices) @ quat_to_matrix(hand.geom_quat[g]).T + hand.geom_pos[g]
            parts.append((v, np.asarray(m.faces), int(hand.geom_link[g])))
    verts, links, faces = [], [], []
    off = 0
    for v, f, link in parts:
        verts.append(np.asarray(v, dtype=np.float64))
        links.append(np.full(len(v), link, dtype=np.int64))
        faces.append(np.asarray(f, dtype=np.int64) + off)
        off += len(v)
    return np.concatenate(verts), np.concatenate(links), np.concatenate(faces)


def posed_hand_mesh(hand, grasps, i: int, _local=None) -> tuple[np.ndarray, np.ndarray]:
    """World vertices (V, 3) [m] and faces (F, 3) of the hand in grasp i (quaternions in GraspSet are wxyz)."""
    v_local, v_link, faces = _local if _local is not None else hand_mesh_local(hand)
    R0 = wxyz_to_matrix(grasps.root_orientation[i])
    R, p = link_transforms(hand, np.asarray(grasps.joint_positions[i], dtype=np.float64), R0,
                           np.asarray(grasps.root_position[i], dtype=np.float64))
    return np.einsum("vij,vj->vi", R[v_link], v_local) + p[v_link], faces


def render_grasp(hand, grasps, i: int, obj, *, tile: int = 256, camera: Camera = Camera(),
                 _local=None) -> tuple[np.ndarray, np.ndarray]:
    """One tile: image (tile, tile, 3) uint8 and mesh ids (0 object, 1 hand, -1 background) of grasp i on ``obj``
    (an ObjectAsset, object frame = grasp world frame)."""
    hv, hf = posed_hand_mesh(hand, grasps, i, _local)
    return render_meshes([(obj.vertices, obj.faces, OBJECT_RGB), (hv, hf, HAND_RGB)], width=tile,
                         height=tile, camera=camera)


def render_contact_sheet(path: str, hand, grasps, obj, *, indices=None, cols: int = 4, tile: int = 256,
                         title: str | None = None, camera: Camera = Camera()) -> str:
    """Render grasps ``indices`` (default: the first 12) on ``obj`` (an ObjectAsset, object frame = grasp world
    frame) as a grid of ``cols`` tiles and save a PNG at ``path``.

    Returns the absolute path written; the file appears atomically.
    """
    from PIL import Image, ImageDraw

    idx = np.arange(min(len(grasps), 12)) if indices is None else np.asarray(indices, dtype=np.int64).ravel()
    cols = max(1, min(int(cols), max(len(idx), 1)))
    rows = max(1, math.ceil(len(idx) / cols))
    head = 28 if title else 0
    gap = 2
    sheet = Image.new("RGB", (cols * tile + (cols - 1) * gap, head + rows * tile + (rows - 1) * gap), (200, 200, 200))
    draw = ImageDraw.Draw(sheet)
    if title:
        draw.rectangle([0, 0, sheet.width, head - 1], fill=BACKGROUND_RGB)
        draw.text((8, 8), str(title), fill=(0, 0, 0))
    local = hand_mesh_local(hand)  # shared by all tiles
    for t, i in enumerate(idx):
        img, _ = render_grasp(hand, grasps, int(i), obj, tile=tile, camera=camera, _local=local)
        x, y = (t % cols) * (tile + gap), head + (t // cols) * (tile + gap)
        sheet.paste(Image.fromarray(img), (x, y))
        draw.text((x + 6, y + 4), f"#{int(i)}", fill=(0, 0, 0))
    with atomic_path(path) as tmp:
        sheet.save(tmp, format="PNG")
    return os.path.abspath(path)
