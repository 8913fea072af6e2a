"""The object's signed distance (negative inside) and outward normal, on a ``wp.Mesh``.

Two ways to get the sign, chosen per object by the ``winding`` flag:
- ``winding`` set: the generalized winding number, robust for open or non-watertight meshes (the mesh must be
  built with ``support_winding_number=True``); about 15x slower per query on CPU.
- ``winding`` clear: the closest face's normal, exact for closed, consistently oriented meshes.
:class:`dgn_warp.object_arrays.ObjectArrays` picks the normal test for watertight meshes and the winding number
otherwise.

The penetration functions' hand-written gradients hold the closest point fixed, so d(distance)/dx is the unit
direction away from the surface. The ``wp.func``s are compiled, adjoints included, into the modules of the kernels
that call them (``kernels/energy.py``); this module's own kernels (``object_sdf_points`` and ``object_sdf_grid``)
are never differentiated, so the module compiles no adjoints.
"""

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.func
def closest_point(mesh: wp.uint64, x: wp.vec3, max_dist: float, winding: bool):
    if winding:
        return wp.mesh_query_point_sign_winding_number(mesh, x, max_dist, 2.0, 0.5)
    return wp.mesh_query_point_sign_normal(mesh, x, max_dist)


@wp.func
def object_sdf(mesh: wp.uint64, x: wp.vec3, max_dist: float, winding: bool):
    """Signed distance [m] and outward unit normal at the closest surface point; ``(max_dist, 0)`` if none."""
    q = closest_point(mesh, x, max_dist, winding)
    d = max_dist
    n = wp.vec3(0.0)
    if q.result:
        cp = wp.mesh_eval_position(mesh, q.face, q.u, q.v)
        diff = x - cp
        dist = wp.length(diff)
        d = q.sign * dist
        if dist > 1.0e-7:
            n = q.sign * diff / dist
        else:
            n = wp.mesh_eval_face_normal(mesh, q.face)
    return d, n


@wp.kernel
def object_sdf_points(
    # Model:
    mesh: wp.uint64,
    max_dist: float,  # [m] query radius
    winding: bool,
    # Inputs:
    points_in: wp.array[wp.vec3],  # (P,) [m] object frame
    # Outputs:
    distance_out: wp.array[float],  # (P,) [m], negative inside
    normal_out: wp.array[wp.vec3],  # (P,) outward unit normal
):
    i = wp.tid()
    d, n = object_sdf(mesh, points_in[i], max_dist, winding)
    distance_out[i] = d
    normal_out[i] = n


@wp.kernel
def object_sdf_grid(
    # Model:
    mesh: wp.uint64,
    origin: wp.vec3,  # [m] corner of the grid
    cell: float,  # [m] cell edge
    max_dist: float,  # [m] query radius
    winding: bool,  # the sign test, as the penetration queries make it (ObjectArrays.winding)
    # Outputs:
    grid_out: wp.array3d[float],  # (X, Y, Z) [m] signed distance at the cell centres
):
    i, j, k = wp.tid()
    c = origin + cell * wp.vec3(float(i) + 0.5, float(j) + 0.5, float(k) + 0.5)
    d, n = object_sdf(mesh, c, max_dist, winding)
    grid_out[i, j, k] = d


@wp.func
def in_grid(grid: wp.array3d[float], origin: wp.vec3, cell: float, x: wp.vec3) -> bool:
    """Whether ``x`` lies in the box the grid covers (which contains the object's bounding box)."""
    u = (x - origin) / cell
    return (u[0] > 0.0 and u[1] > 0.0 and u[2] > 0.0 and u[0] < float(grid.shape[0]) and u[1] < float(grid.shape[1])
            and u[2] < float(grid.shape[2]))


@wp.func
def certainly_outside_by(grid: wp.array3d[float], origin: wp.vec3, cell: float, x: wp.vec3, margin: float) -> bool:
    """True only if ``x`` is outside the object by more than ``margin`` [m]: the centre c of the cell holding it
    (the nearest boundary cell for points off the grid) is outside by more than |x - c| + margin, and the signed
    distance is 1-Lipschitz. False says nothing."""
    u = (x - origin) / cell
    i = wp.clamp(int(wp.floor(u[0])), 0, grid.shape[0] - 1)
    j = wp.clamp(int(wp.floor(u[1])), 0, grid.shape[1] - 1)
    k = wp.clamp(int(wp.floor(u[2])), 0, grid.shape[2] - 1)
    c = origin + cell * wp.vec3(float(i) + 0.5, float(j) + 0.5, float(k) + 0.5)
    return grid[i, j, k] > wp.length(x - c) + margin + 1.0e-6


@wp.func
def certainly_outside(grid: wp.array3d[float], origin: wp.vec3, cell: float, x: wp.vec3) -> bool:
    """True only if ``x`` is outside the object (``certainly_outside_by`` with no margin). False says nothing."""
    return certainly_outside_by(grid, origin, cell, x, 0.0)


@wp.func
def object_penetration(mesh: wp.uint64, x: wp.vec3, radius: float, grid: wp.array3d[float], origin: wp.vec3,
                       cell: float, reach: float, winding: bool):
    """How deep [m] a sphere of ``radius`` at ``x`` reaches into the object (0 when clear).

    Bounded closest-point queries keep this cheap for the hundreds of hand spheres per grasp, and none runs for a
    sphere the sign grid proves clear by its radius. A sphere with no surface within its radius is checked for
    being buried (to ``reach`` [m] deep) only when its centre is in the box of the object's sign grid
    (``object_sdf_grid``) and the grid cannot tell that it is outside: that deep query is the one whose cost grows
    with the face count, and most hand spheres near a convex object sit in its bounding box but outside it.
    """
    pen, grad, clear = object_penetration_grad(mesh, x, radius, grid, origin, cell, reach, winding, 0.0)
    return pen


@wp.func
def object_penetration_grad(mesh: wp.uint64, x: wp.vec3, radius: float, grid: wp.array3d[float], origin: wp.vec3,
                            cell: float, reach: float, winding: bool, skin: float):
    """``object_penetration``, its gradient with respect to ``x`` (the closest point held fixed) and a clearance
    [m]: a lower bound of the signed distance at ``x`` that the queries proved, or -1 where they proved none (the
    sphere penetrates, is buried beyond ``reach``, or the grid proved it clear without a query). The bounded query
    looks ``skin`` [m] beyond the radius so that a clear sphere learns by how much (the results are those of a
    query bounded by the radius: the same closest face wins). A sphere the sign grid proves clear of the object by
    its radius costs no mesh query at all (it changes no result: no face lies within the radius then, and the
    centre is outside)."""
    pen = float(0.0)
    grad = wp.vec3(0.0)
    clear = float(-1.0)
    if certainly_outside_by(grid, origin, cell, x, radius):
        return pen, grad, clear
    q = closest_point(mesh, x, radius + skin, winding)
    if q.result:
        cp = wp.mesh_eval_position(mesh, q.face, q.u, q.v)
        diff = x - cp
        dist = wp.length(diff)
        d = q.sign * dist
        if radius - d > 0.0:
            pen = radius - d
            if dist > 1.0e-9:
                grad = -q.sign * diff / dist
            else:
                grad = -wp.mesh_eval_face_normal(mesh, q.face)
        else:
            clear = d  # outside, beyond the radius (within the skin)
    else:
        clear = radius + skin  # no surface that near: outside by that much, unless buried
        if in_grid(grid, origin, cell, x):
            if not certainly_outside(grid, origin, cell, x):
                clear = -1.0
                deep = closest_point(mesh, x, reach, winding)
                if deep.result:
                    cp = wp.mesh_eval_position(mesh, deep.face, deep.u, deep.v)
                    diff = x - cp
                    dist = wp.length(diff)
                    if deep.sign < 0.0:
                        pen = radius + dist
                        if dist > 1.0e-9:
                            grad = diff / dist
                    else:
                        clear = dist
    return pen, grad, clear


@wp.func
def point_depth_grad(mesh: wp.uint64, x: wp.vec3, grid: wp.array3d[float], origin: wp.vec3, cell: float,
                     reach: float, winding: bool):
    """How deep [m] the point ``x`` lies inside the object, looked for to ``reach`` [m] (0 outside or deeper), and
    its gradient with respect to ``x`` (the unit vector from the closest surface point into the object, that point
    held fixed). Points the sign grid proves outside, and points off the grid, cost no mesh query."""
    depth = float(0.0)
    grad = wp.vec3(0.0)
    if in_grid(grid, origin, cell, x):  # the grid holds the object's bounding box
        if not certainly_outside(grid, origin, cell, x):
            q = closest_point(mesh, x, reach, winding)
            if q.result:
                if q.sign < 0.0:
                    diff = x - wp.mesh_eval_position(mesh, q.face, q.u, q.v)
                    dist = wp.length(diff)
                    if dist > 1.0e-9:
                        depth = dist
                        grad = diff / dist
    return depth, grad
