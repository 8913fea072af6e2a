"""Split primitives fitted to meshes where they reach into another link's primitive in the canonical pose.

One box (or capsule) around a whole mesh is coarse where the mesh is not box-like: a palm mesh with a recess for
the thumb's base gets a box that fills the recess, and the thumb's links sit in it in the open pose (LEAP's palm box
reached 20 mm into the thumb's second link, the Inspire's 16 mm, while the meshes themselves clear each other).
:func:`split_overlapping_fits` finds the deepest overlap between primitives of non-adjacent links in the canonical
pose and cuts the mesh points of the fitted primitive(s) involved by a plane across one of the primitive's axes,
refitting each side (in its own principal frame, or as a box in the cut part's frame), at the cut whose sides reach
least deep into any nearby primitive (ties: the smaller overlap, then the smaller total volume); it repeats
until no overlap is deeper than the tolerance, no cut makes it shallower, or a mesh has ``max_parts`` parts.
A link and its geometric parent (its nearest ancestor with geometry) meet at their joint and are not tested, as in
``dgn-warp hand check``. The file's own primitives are obstacles and are never changed.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .kinematics import quat_to_matrix
from .model import GeomType
from .primitives import geometric_parents, primitive_distance

_CUTS = 17  # cut planes tried per axis, evenly across the part's extent
_MIN_SHARE = 0.05  # a side of a cut keeps at least this share of its mesh's points (no slivers)
# [m] no cut leaves a part thinner than this (unless the part cut was): thin plates need many penetration spheres
_MIN_THICKNESS = 8e-3
_SPACING = 1e-3  # [m] surface samples of the overlap measurement (hand check's spacing)
_EDGE = 5e-4  # [m] a cut at the overlap's edge sits this far outside it


@dataclasses.dataclass(eq=False)
class _Prim:
    link: int
    fit: tuple  # (GeomType, pos (3,), quat xyzw (4,), size (3,)) in the link frame
    group: int  # index of the fitted mesh group, -1 for a primitive of the file
    points: np.ndarray | None  # the group's mesh points this part covers (link frame), None for the file's
    samples: np.ndarray | None = None  # (M, 3) [m] surface samples in the canonical pose (the root frame)
    centre: np.ndarray | None = None  # the samples' bounding sphere: centre [m] and radius [m]
    radius: float = 0.0

    def place(self, R, p) -> "_Prim":
        self.samples = _world_samples(self.fit, R[self.link], p[self.link])
        self.centre = self.samples.mean(axis=0)
        self.radius = float(np.linalg.norm(self.samples - self.centre, axis=1).max())
        return self

    def near(self, other: "_Prim") -> bool:
        return float(np.linalg.norm(self.centre - other.centre)) <= self.radius + other.radius


def _volume(fit) -> float:
    t, _, _, s = fit
    if t == GeomType.BOX:
        return 8 * float(np.prod(s))
    return float(np.pi * s[0] ** 2 * 2 * s[1] + 4 / 3 * np.pi * s[0] ** 3)


def _thickness(fit) -> float:
    t, _, _, s = fit
    return 2 * float(min(s)) if t == GeomType.BOX else 2 * float(s[0])


def _aligned_box(points, fit):
    """The box around points (N, 3) with the orientation of ``fit`` (its half extents at least 0.5 mm)."""
    Rf = quat_to_matrix(fit[2])
    u = (points - fit[1]) @ Rf
    lo, hi = u.min(axis=0), u.max(axis=0)
    return (GeomType.BOX, fit[1] + Rf @ ((lo + hi) / 2), np.asarray(fit[2]), np.maximum((hi - lo) / 2, 5e-4))


def _world_samples(fit, R, p):
    from dgn_warp.sampling import primitive_grid

    t, pos, quat, size = fit
    local, _ = primitive_grid(GeomType(int(t)), np.asarray(size, dtype=np.float64), _SPACING)
    return (local @ quat_to_matrix(quat).T + pos) @ R.T + p


def _depth(samples_a, fit_b, R_b, p_b) -> tuple[float, float]:
    """How deep [m] world points reach into primitive b (0 when none is inside), and the sum [m] of their depths
    (the overlap's size: of two cuts that leave the same deepest point, the one leaving less overlap wins)."""
    t, pos, quat, size = fit_b
    local = ((samples_a - p_b) @ R_b - pos) @ quat_to_matrix(quat)
    inside = np.maximum(-primitive_distance(t, size, local)[0], 0.0)
    return float(inside.max(initial=0.0)), float(inside.sum())


def split_overlapping_fits(fits, points, links, file_prims, link_parent, R, p, *, tolerance: float,
                           max_parts: int, fit_primitive, shape):
    """The fitted primitives after splitting (see the module docstring).

    Args:
        fits: one fitted primitive per mesh group, (GeomType, pos, quat xyzw, size) in its link's frame.
        points: each group's mesh points (N_i, 3) [m] in its link's frame.
        links: each group's link index.
        file_prims: the file's own primitives as (link, (GeomType, pos, quat, size)).
        link_parent: (L,) parent link index (-1 for the root).
        R, p: (L, 3, 3), (L, 3) link rotations and positions [m] in the canonical pose.
        tolerance: [m] overlap left alone.
        max_parts: most primitives one mesh group is cut into.
        fit_primitive, shape: the fitting function and shape used for the original fits.
    Returns:
        a list per group of its primitives (one or more), and the deepest overlap [m] left.
    """
    prims = [_Prim(link=int(l), fit=f, group=-1, points=None).place(R, p) for l, f in file_prims]
    prims += [_Prim(link=int(links[g]), fit=fits[g], group=g, points=np.asarray(points[g])).place(R, p)
              for g in range(len(fits))]
    gpar = geometric_parents(link_parent, {q.link for q in prims})

    def apart(a: _Prim, b: _Prim) -> bool:
        return a.link != b.link and gpar[a.link] != b.link and gpar[b.link] != a.link

    def pair_depth(a: _Prim, b: _Prim) -> tuple[float, float]:
        if not a.near(b):
            return 0.0, 0.0
        (d1, s1), (d2, s2) = (_depth(a.samples, b.fit, R[b.link], p[b.link]),
                              _depth(b.samples, a.fit, R[a.link], p[a.link]))
        return max(d1, d2), s1 + s2

    depths: dict[tuple[int, int], float] = {}  # pair depths of the primitives as they stand, by object identity
    retired: list[_Prim] = []
    worst = 0.0
    for _ in range(4 * max(max_parts, 1) * max(len(fits), 1)):
        samples = [q.samples for q in prims]
        worst, pair = 0.0, None
        for i in range(len(prims)):
            for j in range(i + 1, len(prims)):
                if apart(prims[i], prims[j]):
                    key = (id(prims[i]), id(prims[j]))
                    if key not in depths:
                        depths[key] = pair_depth(prims[i], prims[j])[0]
                    if depths[key] > worst:
                        worst, pair = depths[key], (i, j)
        if pair is None or worst <= tolerance:
            break
        best = None
        for k, other in (pair, pair[::-1]):
            q = prims[k]
            if q.group < 0 or sum(r.group == q.group for r in prims) >= max_parts:
                continue
            Rf = quat_to_matrix(q.fit[2])
            o = prims[other]
            # where the overlap lies in q's frame: o's samples inside q, and q's samples inside o
            o_local = ((samples[other] - p[q.link]) @ R[q.link] - q.fit[1]) @ Rf
            q_local = ((samples[k] - p[q.link]) @ R[q.link] - q.fit[1]) @ Rf
            o_in_q = o_local[primitive_distance(q.fit[0], q.fit[3], o_local)[0] < 0]
            q_world_in_o = ((samples[k] - p[o.link]) @ R[o.link] - o.fit[1]) @ quat_to_matrix(o.fit[2])
            overlap = np.concatenate([o_in_q, q_local[primitive_distance(o.fit[0], o.fit[3], q_world_in_o)[0] < 0]])
            for axis in range(3):
                u = (q.points - q.fit[1]) @ Rf[:, axis]
                # evenly spaced cuts, and cuts just past either end of the overlap (a notch's edge)
                cuts = list(np.linspace(u.min(), u.max(), _CUTS + 2)[1:-1])
                if len(overlap):
                    cuts += [overlap[:, axis].min() - _EDGE, overlap[:, axis].max() + _EDGE]
                for cut in cuts:
                    sides = [q.points[u <= cut], q.points[u > cut]]
                    if min(len(s) for s in sides) < max(20, _MIN_SHARE * len(points[q.group])):
                        continue
                    # each side refitted in its own principal frame, or as a box in the cut part's frame (which
                    # keeps a cut at a notch's edge clear of the notch)
                    for new in ([fit_primitive(s, shape) for s in sides], [_aligned_box(s, q.fit) for s in sides]):
                        if min(_thickness(f) for f in new) < min(_MIN_THICKNESS, _thickness(q.fit)):
                            continue
                        # against every primitive near it, not only the pair's other: a cut must not push the
                        # refitted sides deeper into a third primitive
                        ds = [(0.0, 0.0)]
                        for f in new:
                            fq = _Prim(q.link, f, q.group, None).place(R, p)
                            ds += [pair_depth(fq, r) for r in prims if r is not q and apart(q, r)]
                        key = (round(max(d for d, _ in ds), 5), sum(x for _, x in ds), sum(_volume(f) for f in new))
                        if best is None or key < best[0]:
                            best = (key, k, new, sides)
        if best is None or best[0][0] >= round(worst, 5):  # no single cut makes the overlap shallower
            break
        _, k, new, sides = best
        q = prims[k]
        prims[k:k + 1] = [_Prim(q.link, f, q.group, s).place(R, p) for f, s in zip(new, sides)]
        retired.append(q)  # kept alive, so that no new primitive takes its id in `depths`
    out = [[q.fit for q in prims if q.group == g] for g in range(len(fits))]
    return out, worst
