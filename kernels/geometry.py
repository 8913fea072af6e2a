"""Rotation helpers and primitive signed distances (negative inside), as ``wp.func``s."""

import warp as wp

from dgn_warp.hands import GeomType  # Warp reads IntEnum members in kernels as compile-time constants


@wp.func
def rot6d_to_matrix(a: wp.vec3, b: wp.vec3) -> wp.mat33:
    """Gram-Schmidt on the first two columns of a rotation matrix (Zhou et al. 2019)."""
    c0 = wp.normalize(a)
    b_perp = b - wp.dot(c0, b) * c0
    c1 = wp.normalize(b_perp)
    c2 = wp.cross(c0, c1)
    return wp.matrix_from_cols(c0, c1, c2)


@wp.func
def axis_angle_matrix(axis: wp.vec3, angle: float) -> wp.mat33:
    """Rodrigues' formula for a unit axis."""
    s = wp.sin(angle)
    c = wp.cos(angle)
    k = wp.skew(axis)
    return wp.identity(n=3, dtype=float) + s * k + (1.0 - c) * (k @ k)


@wp.func
def sd_capsule(p: wp.vec3, radius: float, half_length: float) -> float:
    """Signed distance of a point in the capsule's frame (axis along z)."""
    z = wp.clamp(p[2], -half_length, half_length)
    return wp.length(p - wp.vec3(0.0, 0.0, z)) - radius


@wp.func
def sd_box(p: wp.vec3, half: wp.vec3) -> float:
    """Signed distance of a point in the box's frame."""
    q = wp.vec3(wp.abs(p[0]) - half[0], wp.abs(p[1]) - half[1], wp.abs(p[2]) - half[2])
    outside = wp.length(wp.vec3(wp.max(q[0], 0.0), wp.max(q[1], 0.0), wp.max(q[2], 0.0)))
    inside = wp.min(wp.max(q[0], wp.max(q[1], q[2])), 0.0)
    return outside + inside


@wp.func
def sd_geom(kind: int, p: wp.vec3, size: wp.vec3) -> float:
    """Signed distance to a collision primitive of type ``kind`` for a point in its frame."""
    if kind == GeomType.CAPSULE:
        return sd_capsule(p, size[0], size[1])
    if kind == GeomType.BOX:
        return sd_box(p, size)
    return wp.length(p) - size[0]


@wp.func
def geom_world_half_extent(kind: int, size: wp.vec3, rot: wp.mat33) -> wp.vec3:
    """Half the edges of the world-axis box around a primitive with frame rotation ``rot``: the box of its own
    frame's bounding box (capsule: radius, radius, half length + radius), turned into the world axes."""
    e = wp.vec3(size[0], size[0], size[0])
    if kind == GeomType.CAPSULE:
        e = wp.vec3(size[0], size[0], size[1] + size[0])
    if kind == GeomType.BOX:
        e = size
    return wp.vec3(wp.abs(rot[0, 0]) * e[0] + wp.abs(rot[0, 1]) * e[1] + wp.abs(rot[0, 2]) * e[2],
                   wp.abs(rot[1, 0]) * e[0] + wp.abs(rot[1, 1]) * e[1] + wp.abs(rot[1, 2]) * e[2],
                   wp.abs(rot[2, 0]) * e[0] + wp.abs(rot[2, 1]) * e[1] + wp.abs(rot[2, 2]) * e[2])


@wp.func
def closest_point_on_triangle(a: wp.vec3, b: wp.vec3, c: wp.vec3, p: wp.vec3) -> wp.vec3:
    """The point of triangle abc nearest ``p``, found by the Voronoi region of ``p``: a vertex, an edge or the
    face (Ericson, Real-Time Collision Detection, 2005, sec. 5.1.5). Plain arithmetic, so Warp's adjoint moves the
    point with ``p`` along its region: fixed at a vertex, along an edge, in the plane of the face."""
    ab = b - a
    ac = c - a
    ap = p - a
    d1 = wp.dot(ab, ap)
    d2 = wp.dot(ac, ap)
    if d1 <= 0.0 and d2 <= 0.0:
        return a
    bp = p - b
    d3 = wp.dot(ab, bp)
    d4 = wp.dot(ac, bp)
    if d3 >= 0.0 and d4 <= d3:
        return b
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        return a + (d1 / (d1 - d3)) * ab
    cp = p - c
    d5 = wp.dot(ab, cp)
    d6 = wp.dot(ac, cp)
    if d6 >= 0.0 and d5 <= d6:
        return c
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        return a + (d2 / (d2 - d6)) * ac
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        return b + ((d4 - d3) / ((d4 - d3) + (d5 - d6))) * (c - b)
    denom = 1.0 / (va + vb + vc)
    return a + (vb * denom) * ab + (vc * denom) * ac
