"""Contacts of a posed hand with an object mesh, and the Q1 of each grasp from them.

A contact is found per link, not per candidate point: every link's collision surface (capsules and boxes of
``hand.geom_*``) is covered by a fixed sample, posed by the forward kinematics; the point deepest into the object
(largest signed distance, positive inside) among those samples, a few points found from the object's vertices and
a short refinement (see :func:`grasp_contacts`) is the link's contact if it lies no more than ``threshold``
outside the surface. The contact point is the closest point on the object's surface, the normal the negated face
normal there, so it points into the object: the direction of the force the link can push with. At most one contact
per link. The many signed distances run in Warp (:class:`dgn_warp.mesh_query.MeshQuery`), the few closest points
in trimesh.
All positions in the object frame (= world frame of the GraspSet), metres.
"""

from __future__ import annotations

import numpy as np

from dgn_warp.hands import GeomType
from dgn_warp.hands.kinematics import link_transforms, quat_to_matrix, wxyz_to_matrix
from dgn_warp.hands.primitives import primitive_sdf
from dgn_warp.metrics import q1_epsilon
from dgn_warp.sampling import primitive_area, primitive_points

__all__ = ["link_surface_samples", "grasp_root_pose", "grasp_contacts", "grasp_q1"]

_REFINE_WITHIN = 0.01  # [m] candidates this far outside the object are refined: about the palm samples' spacing


def link_surface_samples(hand, samples_per_link: int = 200) -> tuple[np.ndarray, np.ndarray]:
    """Points (M, 3) [m] on the collision surfaces, in their links' frames, and their link ids (M,) int32.

    A link's ``samples_per_link`` are shared among its geoms by surface area. Spheres are sampled like capsules of
    zero length. Deterministic: the same hand always gives the same sample.
    """
    geom_link = np.asarray(hand.geom_link)
    pts, links = [], []
    for link in np.unique(geom_link):
        gids = np.flatnonzero(geom_link == link)
        areas = np.asarray([primitive_area(GeomType(int(hand.geom_type[g])), hand.geom_size[g]) for g in gids])
        for g, area in zip(gids, areas):
            n = max(8, int(round(samples_per_link * area / areas.sum())))
            local = primitive_points(GeomType(int(hand.geom_type[g])), hand.geom_size[g], n)
            R = quat_to_matrix(hand.geom_quat[g])
            pts.append(local @ R.T + hand.geom_pos[g])
            links.append(np.full(len(local), link, dtype=np.int32))
    return np.concatenate(pts), np.concatenate(links)


def grasp_root_pose(grasps, i: int) -> tuple[np.ndarray, np.ndarray]:
    """Root rotation (3, 3) and position (3,) [m] of grasp i (GraspSet quaternions are real-first)."""
    return wxyz_to_matrix(grasps.root_orientation[i]), np.asarray(grasps.root_position[i], dtype=np.float64)


def _link_sdf(hand, links: np.ndarray, points: np.ndarray, R: np.ndarray, p: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance (M,) [m] (negative inside) of world points (M, 3) to their links' (links (M,)) collision
    primitives, and the nearest point (M, 3) on the primitive surface; over several geoms of a link, the nearest.

    ``R`` (L, 3, 3), ``p`` (L, 3) are the posed link frames.
    """
    local = np.einsum("mji,mj->mi", R[links], points - p[links])  # R^T (x - p): into the link frame
    sdf = np.full(len(points), np.inf)
    out = local.copy()
    for g in np.flatnonzero(np.isin(hand.geom_link, links)):
        rows = np.flatnonzero(links == hand.geom_link[g])
        Rg = quat_to_matrix(hand.geom_quat[g])
        q = (local[rows] - hand.geom_pos[g]) @ Rg  # into the geom frame
        d, s, _ = primitive_sdf(int(hand.geom_type[g]), hand.geom_size[g], q)
        better = d < sdf[rows]
        sdf[rows[better]] = d[better]
        out[rows[better]] = s[better] @ Rg.T + hand.geom_pos[g]
    return sdf, np.einsum("mij,mj->mi", R[links], out) + p[links]


def _link_bounds(hand, local: np.ndarray, link_of: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bounding sphere of every link's surface sample: centres (L, 3) [m] in link frames, radii (L,) [m] (0 for
    links without collision geoms)."""
    centre = np.zeros((hand.num_links, 3))
    radius = np.zeros(hand.num_links)
    for link in np.unique(link_of):
        pts = local[link_of == link]
        centre[link] = (pts.min(axis=0) + pts.max(axis=0)) / 2
        radius[link] = np.linalg.norm(pts - centre[link], axis=1).max()
    return centre, radius


def grasp_contacts(hand, grasps, obj, *, threshold: float = 0.001, samples_per_link: int = 200
                   ) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per grasp: contact points (K, 3) [m], inward unit normals (K, 3) and link ids (K,) int32.

    ``obj`` is the :class:`~dgn_warp.objects.ObjectAsset` the grasps are on (object frame = grasp world frame;
    inside is decided by the winding number, so small holes do no harm); ``threshold`` [m] is how far outside the
    surface a link may be and still be in contact.

    Each link's candidate point is the best of (largest signed distance to the object, positive inside):
    its surface samples; the point of its primitives nearest to the object's vertices (the samples are about a
    centimetre apart on the palm boxes, so a curved object touching a flat face falls between them, while the
    object's vertices cover the object densely; conversely the samples cover big flat object faces); and, for a
    candidate just outside, two rounds of alternating projection between the object surface and the primitives.
    """
    from trimesh.proximity import ProximityQuery

    from dgn_warp.mesh_query import MeshQuery

    local, link_of = link_surface_samples(hand, samples_per_link)
    b_centre, b_radius = _link_bounds(hand, local, link_of)
    object_mesh = obj.trimesh
    pq = ProximityQuery(object_mesh)  # the few closest points and their faces
    sdq = MeshQuery(object_mesh.vertices, object_mesh.faces)  # the many signed distances, in Warp
    face_normals = np.asarray(object_mesh.face_normals)
    verts = np.asarray(object_mesh.vertices, dtype=np.float64)
    lo, hi = verts.min(axis=0), verts.max(axis=0)
    out = []
    for i in range(len(grasps)):
        R0, p0 = grasp_root_pose(grasps, i)
        R, p = link_transforms(hand, np.asarray(grasps.joint_positions[i], dtype=np.float64), R0, p0)
        # Links whose bounding sphere comes within threshold of the object's box: only these can touch it.
        c = np.einsum("lij,lj->li", R, b_centre) + p
        reach = b_radius + threshold
        cand = np.flatnonzero((b_radius > 0) & np.all((c + reach[:, None] >= lo) & (c - reach[:, None] <= hi), 1))
        best_x = np.zeros((hand.num_links, 3))
        best_d = np.full(hand.num_links, -np.inf)
        if len(cand):
            # 1. surface samples of the candidate links
            m = np.flatnonzero(np.isin(link_of, cand))
            world = np.einsum("mij,mj->mi", R[link_of[m]], local[m]) + p[link_of[m]]
            # samples far outside the object's box can neither touch it nor seed the refinement (step 3);
            # dropping them saves most of the costly inside test
            pad = threshold + _REFINE_WITHIN
            inbox = np.all((world >= lo - pad) & (world <= hi + pad), axis=1)
            m, world = m[inbox], world[inbox]
            if len(m):
                d = sdq.signed_distance(world)  # positive inside
                np.maximum.at(best_d, link_of[m], d)
                hit = d >= best_d[link_of[m]]
                best_x[link_of[m][hit]] = world[hit]
            # 2. per link, the object vertex nearest to (or deepest inside) its primitives, mapped onto them
            pair_v, pair_l = [], []
            for link in cand:
                close = np.flatnonzero(np.linalg.norm(verts - c[link], axis=1) <= reach[link])
                pair_v.append(close)
                pair_l.append(np.full(len(close), link))
            pair_v, pair_l = np.concatenate(pair_v), np.concatenate(pair_l)
            if len(pair_v):
                sdf, on_link = _link_sdf(hand, pair_l, verts[pair_v], R, p)
                order = np.lexsort((sdf, pair_l))
                first = order[np.r_[True, pair_l[order][1:] != pair_l[order][:-1]]]
                x2, l2 = on_link[first], pair_l[first]
                d2 = sdq.signed_distance(x2)
                up = d2 > best_d[l2]
                best_x[l2[up]], best_d[l2[up]] = x2[up], d2[up]
            # 3. alternating projection for links just outside
            ref = cand[(best_d[cand] < 0) & (best_d[cand] >= -(threshold + _REFINE_WITHIN))]
            for _ in range(2 if len(ref) else 0):
                on_obj = np.asarray(pq.on_surface(best_x[ref])[0])
                _, x3 = _link_sdf(hand, ref, on_obj, R, p)
                d3 = sdq.signed_distance(x3)
                up = d3 > best_d[ref]
                best_x[ref[up]], best_d[ref[up]] = x3[up], d3[up]
        keep = np.flatnonzero(best_d >= -threshold)
        if len(keep):
            closest, _, tri = pq.on_surface(best_x[keep])
            out.append((np.asarray(closest, dtype=np.float64), -face_normals[np.asarray(tri)],
                        keep.astype(np.int32)))
        else:
            out.append((np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, dtype=np.int32)))
    return out


def grasp_q1(hand, grasps, obj, *, mu: float = 1.0, threshold: float = 0.001,
             torque_length: float | None = None, samples_per_link: int = 200) -> np.ndarray:
    """Q1 (N,) float32 of every grasp of ``grasps`` on ``obj`` (an ObjectAsset) from its :func:`grasp_contacts`.

    Torques are normalized by ``torque_length`` [m], default the object's radius (largest vertex distance from the
    object-frame origin), so that Q1 values of different grasps of one object are comparable.
    """
    if torque_length is None:
        torque_length = float(np.max(np.linalg.norm(np.asarray(obj.vertices), axis=1)))
    contacts = grasp_contacts(hand, grasps, obj, threshold=threshold, samples_per_link=samples_per_link)
    return np.array([q1_epsilon(p, n, mu=mu, torque_length=torque_length) for p, n, _ in contacts],
                    dtype=np.float32)


def selected_q1(hand, obj, grasps, which, friction: float) -> np.ndarray:
    """(N,) float32: Q1 at ``friction`` of the contacts of the links touching ``obj`` (within 1 mm, as validation's
    pre-squeeze) for the grasps ``which`` selects (an (N,) mask or indices), NaN for the others; torques are
    normalized by the object's radius (:func:`grasp_q1`). The one entry point of both the filter's closure test
    (``FilterConfig.closure_friction``) and the pipeline's Q1 (:func:`dgn_warp.pipeline.validator.with_q1`)."""
    out = np.full(len(grasps), np.nan, dtype=np.float32)
    idx = np.arange(len(grasps))[np.asarray(which)] if len(grasps) else np.zeros(0, np.int64)
    if len(idx):
        out[idx] = grasp_q1(hand, grasps.subset(idx), obj, mu=friction)
    return out
