"""Generate a hand's contact candidates and self-penetration spheres from its collision geometry.

A hand spec (JSON) names its MJCF, root body, canonical pose and palm frame. This tool adds the ``generated`` block:

- **Contact candidates**: points on the collision capsules of the chosen links, on the side that faces the grasp
  centre (a point in front of the palm) in the canonical pose, spread by farthest-point sampling. Their count is
  split equally over the links (or by facing area, with ``generator.split = "area"``). A point that lies inside
  another primitive of its link (where a link's primitives overlap) is not on the link's surface and is dropped.
- **Self-penetration spheres**: spheres along each capsule's axis (radius = capsule radius, spacing ≤ radius) and a
  grid over each box's largest face (radius = half the box's thinnest extent). Sphere pairs on the same link, on a
  link and its geometric parent, or already overlapping in the canonical pose are excluded from E_spen.

Run ``python -m dgn_warp.hands.generate hands/shadow/hand.json`` to regenerate after changing a spec; a new hand
gets its data the same way. The output is deterministic for a given spec and seed.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np

from dgn_warp.errors import InputError
from dgn_warp.sampling import farthest_point_order

from .kinematics import link_transforms, quat_to_matrix
from .model import GeomType
from .primitives import link_distance


def _capsule_surface(radius, half_len, n_axial, n_around):
    """Points (N,3) and outward normals (N,3) on a z-axis capsule: cylinder plus hemispherical caps."""
    pts, nrm = [], []
    for z in np.linspace(-half_len, half_len, n_axial):
        for a in np.linspace(0, 2 * np.pi, n_around, endpoint=False):
            n = np.array([np.cos(a), np.sin(a), 0.0])
            pts.append(n * radius + [0, 0, z])
            nrm.append(n)
    for cap in (-1.0, 1.0):
        for el in np.linspace(np.pi / 12, np.pi / 2, 6):
            for a in np.linspace(0, 2 * np.pi, n_around, endpoint=False):
                n = np.array([np.cos(a) * np.cos(el), np.sin(a) * np.cos(el), cap * np.sin(el)])
                pts.append(n * radius + [0, 0, cap * half_len])
                nrm.append(n)
    return np.array(pts), np.array(nrm)


def _box_surface(half, n):
    """Points (N,3) and outward normals (N,3) on a box of half extents ``half``: an n x n grid on each face."""
    pts, nrm = [], []
    t = (np.arange(n) + 0.5) / n * 2 - 1
    for ax in range(3):
        u, v = [a for a in range(3) if a != ax]
        for sgn in (-1.0, 1.0):
            for a in t:
                for b in t:
                    p = np.zeros(3)
                    p[ax], p[u], p[v] = sgn * half[ax], a * half[u], b * half[v]
                    nn = np.zeros(3)
                    nn[ax] = sgn
                    pts.append(p)
                    nrm.append(nn)
    return np.array(pts), np.array(nrm)


def generate(kin: dict, spec: dict) -> dict:
    """The ``generated`` block for a hand spec, given its kinematics as read by ``read_mjcf``."""
    gen = spec.get("generator", {})
    n_contacts = int(gen.get("num_contacts", 140))
    seed = int(gen.get("seed", 0))
    contact_links = set(gen.get("contact_links", []))
    names = kin["link_names"]

    class _K:  # minimal view for link_transforms
        pass

    k = _K()
    for key in ("link_parent", "link_offset_pos", "link_offset_quat", "link_joint", "joint_axis", "joint_pos"):
        setattr(k, key, kin[key])
    k.num_links = len(names)
    q0 = np.array([spec["canonical_pose"][j] for j in kin["joint_names"]], dtype=np.float64)
    R, p = link_transforms(k, q0)
    palm_n = np.asarray(spec["palm_normal"], dtype=np.float64)
    centre = np.asarray(spec["palm_center"], dtype=np.float64) + palm_n * float(gen.get("grasp_center_offset", 0.05))

    # --- contact candidates -----------------------------------------------------------------------------
    # primitive types that carry candidates: capsules only for specs written before boxes and spheres could
    shapes = {GeomType[str(t).upper()] for t in gen.get("contact_shapes", ["capsule"])}
    per_link = []
    for g in range(len(kin["geom_names"])):
        li = int(kin["geom_link"][g])
        t = GeomType(int(kin["geom_type"][g]))
        if t not in shapes or names[li] not in contact_links:
            continue
        if t == GeomType.BOX:
            pts, nrm = _box_surface(kin["geom_size"][g], 12)
            area = 8 * (kin["geom_size"][g][0] * kin["geom_size"][g][1] + kin["geom_size"][g][1]
                        * kin["geom_size"][g][2] + kin["geom_size"][g][0] * kin["geom_size"][g][2])
        else:
            r = kin["geom_size"][g][0]
            h = kin["geom_size"][g][1] if t == GeomType.CAPSULE else 0.0
            pts, nrm = _capsule_surface(r, h, 24 if h > 0 else 1, 24)
            area = 2 * np.pi * r * 2 * h + 4 * np.pi * r * r
        Rg = quat_to_matrix(kin["geom_quat"][g])
        pts = pts @ Rg.T + kin["geom_pos"][g]
        nrm = nrm @ Rg.T
        wp_ = pts @ R[li].T + p[li]
        wn = nrm @ R[li].T
        to_c = centre - wp_
        to_c /= np.linalg.norm(to_c, axis=1, keepdims=True)
        facing = np.einsum("ij,ij->i", wn, to_c) > float(gen.get("facing_cos", 0.3))
        if facing.any():
            per_link.append((li, pts[facing], nrm[facing], area * facing.mean()))
    if not per_link:
        raise InputError(f"hand '{spec.get('name', '?')}'", "no collision primitive on the contact links faces the "
                                                           "grasp centre; check generator.contact_links")
    # several primitives on one link (boxes of a collapsed link): pool their surface points
    pooled = {}
    for li, pts, nrm, a in per_link:
        if li in pooled:
            p0, n0, a0 = pooled[li]
            pooled[li] = (np.concatenate([p0, pts]), np.concatenate([n0, nrm]), a0 + a)
        else:
            pooled[li] = (pts, nrm, a)
    # a point on one primitive that lies inside another of the same link is not on the link's surface
    for li, (pts, nrm, a) in pooled.items():
        on_link = kin["geom_link"] == li
        d = link_distance(kin["geom_type"][on_link], kin["geom_pos"][on_link], kin["geom_quat"][on_link],
                          kin["geom_size"][on_link], pts)
        outside = d >= -1e-6
        pooled[li] = (pts[outside], nrm[outside], a * outside.mean())
    per_link = [(li, *pooled[li]) for li in pooled if len(pooled[li][0])]
    # Equal shares per link (the reference puts 10 on each of its 14 finger links); "area" weights by facing area.
    weights = np.array([a for *_, a in per_link]) if gen.get("split", "equal") == "area" else np.ones(len(per_link))
    counts = np.floor(weights / weights.sum() * n_contacts).astype(int)
    for i in np.argsort(-(weights / weights.sum() * n_contacts - counts))[: n_contacts - counts.sum()]:
        counts[i] += 1
    c_link, c_pt, c_n = [], [], []
    for (li, pts, nrm, _), c in zip(per_link, counts):
        sel = farthest_point_order(pts, int(c), start=int(np.random.default_rng(seed + li).integers(len(pts))))
        c_link += [li] * len(sel)
        c_pt += pts[sel].tolist()
        c_n += nrm[sel].tolist()

    # --- self-penetration spheres -------------------------------------------------------------------------
    s_link, s_c, s_r = [], [], []
    for g in range(len(kin["geom_names"])):
        li = int(kin["geom_link"][g])
        Rg = quat_to_matrix(kin["geom_quat"][g])
        t, size = kin["geom_type"][g], kin["geom_size"][g]
        if t == GeomType.CAPSULE:
            r, h = size[:2]
            n = max(2, int(math.ceil(2 * h / r)) + 1)
            local = np.stack([np.zeros(n), np.zeros(n), np.linspace(-h, h, n)], 1)
            rad = [r] * n
        elif t == GeomType.SPHERE:
            local, rad = np.zeros((1, 3)), [size[0]]
        else:
            ax = np.argsort(size)  # thinnest axis first
            # thin plates get spheres no smaller than min_sphere_radius (at most the box's middle half extent)
            r = max(size[ax[0]], min(float(gen.get("min_sphere_radius", 0.0)), size[ax[1]]))
            na = max(1, int(math.ceil(size[ax[1]] / r)))
            nb = max(1, int(math.ceil(size[ax[2]] / r)))
            local = []
            for u in np.linspace(-size[ax[1]] + r, size[ax[1]] - r, na) if na > 1 else [0.0]:
                for v in np.linspace(-size[ax[2]] + r, size[ax[2]] - r, nb) if nb > 1 else [0.0]:
                    c = np.zeros(3)
                    c[ax[1]], c[ax[2]] = u, v
                    local.append(c)
            local = np.array(local)
            rad = [r] * len(local)
        local = local @ Rg.T + kin["geom_pos"][g]
        s_link += [li] * len(local)
        s_c += local.tolist()
        s_r += list(rad)
    s_link = np.array(s_link)
    s_c = np.array(s_c)
    s_r = np.array(s_r)

    # geometric parent: nearest ancestor that carries spheres
    has = set(s_link.tolist())
    gparent = {}
    for li in range(len(names)):
        a = kin["link_parent"][li]
        while a >= 0 and a not in has:
            a = kin["link_parent"][a]
        gparent[li] = a
    world = np.einsum("kij,kj->ki", R[s_link], s_c) + p[s_link]
    pairs = []
    margin = float(gen.get("sphere_pair_margin", 0.002))
    for i in range(len(s_link)):
        for j in range(i + 1, len(s_link)):
            a, b = int(s_link[i]), int(s_link[j])
            if a == b or gparent[a] == b or gparent[b] == a:
                continue
            if np.linalg.norm(world[i] - world[j]) < s_r[i] + s_r[j] + margin:
                continue
            pairs.append([i, j])

    rnd = lambda a: np.round(np.asarray(a, dtype=np.float64), 6).tolist()  # noqa: E731
    return {
        "contact_links": [names[i] for i in c_link],
        "contact_points": rnd(c_pt),
        "contact_normals": rnd(c_n),
        "sphere_links": [names[i] for i in s_link],
        "sphere_centers": rnd(s_c),
        "sphere_radii": rnd(s_r),
        "sphere_pairs": pairs,
    }


def main(argv=None) -> int:
    from .spec_kinematics import read_spec_kinematics

    ap = argparse.ArgumentParser(prog="python -m dgn_warp.hands.generate", description=__doc__.split("\n")[0])
    ap.add_argument("spec", help="hand spec JSON; its 'generated' block is rewritten in place")
    ap.add_argument("--check", action="store_true", help="exit 1 if the stored block differs from a fresh one")
    a = ap.parse_args(argv)
    with open(a.spec) as f:
        spec = json.load(f)
    kin = read_spec_kinematics(spec, a.spec)
    block = generate(kin, spec)
    if a.check:
        same = spec.get("generated") == block
        print("up to date" if same else "stale: regenerate")
        return 0 if same else 1
    spec["generated"] = block
    from dgn_warp.io_utils import atomic_write_text

    atomic_write_text(a.spec, json.dumps(spec, indent=1) + "\n")
    print(f"{a.spec}: {len(block['contact_points'])} contact candidates, {len(block['sphere_radii'])} spheres, "
          f"{len(block['sphere_pairs'])} sphere pairs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
