"""Read a hand's kinematic tree, collision primitives and visual meshes from a URDF file.

Over 300 lines on purpose: it is one format's reader, and the mapping rules below share one parse and one error
style; split, each piece would need the others' helpers.

:func:`read_urdf` returns the same dict as :func:`dgn_warp.hands.mjcf.read_mjcf`, so a hand spec can name a URDF
(``"urdf": {"file": ..., "root_link": ..., "mesh_dir": ...}``) instead of an MJCF. The XML is parsed with
ElementTree (no yourdfpy/lxml round trip), so every malformed input gets a one-line :class:`InputError` that names
the file and the reason.

How URDF maps onto the hand arrays:

- **Links and joints.** A URDF joint's ``<origin xyz rpy>`` is its child link's frame in the parent link's frame,
  so it becomes the child's ``link_offset_pos``/``link_offset_quat`` and the joint anchor is the child frame's
  origin (``joint_pos = 0``); ``<axis>`` (default ``1 0 0``) is normalised. ``rpy`` is URDF's fixed-axis
  roll-pitch-yaw, ``R = Rz(yaw) Ry(pitch) Rx(roll)``. Links are listed depth-first from the root, children in file
  order, so ``link_parent[i] < i``.
- **Joint types.** ``revolute`` keeps its ``<limit lower upper>`` (a revolute joint without ``<limit>`` is an
  error: synthesis needs limits); ``continuous`` gets limits ``[-pi, pi]``; ``fixed`` makes a rigidly attached
  link (``link_joint = -1``). ``prismatic``, ``floating``, ``planar`` (and unknown types) are errors naming the
  joint. Joints outside the hand's subtree (an arm above ``root_link``) are not checked; the root link's own
  parent joint is dropped, since the root pose is the grasp's free 6-DoF pose.
- **Root.** ``root_link`` picks the hand's root; links not below it are dropped. Without it the URDF must have
  exactly one root link. A link that is the child of two joints, or joints that form a cycle, are errors.
- **Mimic joints.** ``<mimic joint=L multiplier=m offset=0>`` on joint F is kept as an ordinary joint F *and*
  reported as a coupling ``(F, L, m, mimic_tolerance)``: ``|q_F - m q_L| <= mimic_tolerance`` is enforced by the
  joint energy, as the ShadowHand's tendons are. The default tolerance, 0.01 rad, leaves the optimizer's
  per-joint noise a little room without visibly breaking the mimic relation. A nonzero ``offset`` cannot be
  expressed as a coupling and is an error.
- **Collision geometry** (each ``<collision>`` of a link, in the link frame through its ``<origin>``):
  ``box`` -> BOX (half of ``size``); ``sphere`` -> SPHERE; ``capsule`` (the common URDF extension: ``radius``
  and ``length`` of the cylindrical part, along z) -> CAPSULE with ``half_length = length / 2``; ``cylinder`` ->
  CAPSULE *approximation* with the same radius and ``half_length = max(length / 2 - radius, 0)``, so the capsule's
  rounded caps end at the cylinder's end faces (it is slightly thinner at the rims, and a cylinder shorter than its
  diameter becomes a sphere of the cylinder's radius). ``mesh`` -> a CAPSULE *fitted* to the mesh's vertices
  (scaled by ``scale``): its axis is the vertices' principal axis (largest variance), its centre the middle of their
  bounding box in that principal frame, its radius the largest vertex distance from the axis, and its caps end at
  the vertices' extremes along the axis. A collision mesh file that is missing or that trimesh cannot read is
  skipped with a logged warning.
- **Visual meshes.** ``<visual>`` elements with a ``<mesh>`` become ``visual_refs``; primitive visuals (box,
  cylinder, sphere) are not rendered. A visual mesh file that is missing or of a format trimesh cannot read is
  skipped with a logged warning.
- **Mesh paths.** ``package://PKG/sub/path`` is looked up, in order, as ``PKG/sub/path`` and ``sub/path`` below
  ``mesh_dir`` (when given), the URDF's folder, and its parent and grandparent folders (a package's ``urdf/``
  folder usually sits next to its ``meshes/``); the first that exists wins. ``file://`` URIs and absolute paths are
  used as they are; other relative paths are looked up below ``mesh_dir`` and then the URDF's folder.
"""

from __future__ import annotations

import logging
import math
import os
import xml.etree.ElementTree as ET

import numpy as np

from dgn_warp.errors import InputError

from .kinematics import matrix_to_quat
from .mjcf import quat_mul_wxyz
from .model import GeomType, tree_arrays

log = logging.getLogger(__name__)

__all__ = ["read_urdf", "DEFAULT_MIMIC_TOLERANCE"]

DEFAULT_MIMIC_TOLERANCE = 0.01  # [rad] allowed |q_follower - multiplier * q_leader| for URDF mimic joints

_UNSUPPORTED = ("prismatic", "floating", "planar")


def _one_line(text) -> str:
    return " ".join(str(text).split())


def _floats(text, n, where):
    try:
        vals = [float(v) for v in str(text).split()]
    except ValueError:
        raise InputError(where, f"cannot parse numbers from '{_one_line(text)}'") from None
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise InputError(where, f"expected {n} finite numbers, got '{_one_line(text)}'")
    return np.array(vals, dtype=np.float64)


def _float_attr(el, attr, where, default=None, positive=False):
    text = el.get(attr)
    if text is None:
        if default is None:
            raise InputError(where, f"<{el.tag}> lacks the '{attr}' attribute")
        return float(default)
    v = float(_floats(text, 1, where)[0])
    if positive and not v > 0:
        raise InputError(where, f"<{el.tag}> {attr} must be positive, got {v}")
    return v


def rpy_to_quat_wxyz(rpy) -> np.ndarray:
    """URDF roll-pitch-yaw (fixed axes x, y, z) as a unit quaternion (w, x, y, z): R = Rz(yaw) Ry(pitch) Rx(roll)."""
    q = np.array([1.0, 0.0, 0.0, 0.0])
    for i in (2, 1, 0):
        axis = np.zeros(3)
        axis[i] = 1.0
        q = quat_mul_wxyz(q, np.concatenate([[math.cos(rpy[i] / 2)], math.sin(rpy[i] / 2) * axis]))
    return q / np.linalg.norm(q)


def _origin(el, where):
    """(pos, quat wxyz) of an element's <origin> child; identity when absent."""
    o = el.find("origin")
    if o is None:
        return np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0])
    return _floats(o.get("xyz", "0 0 0"), 3, where), rpy_to_quat_wxyz(_floats(o.get("rpy", "0 0 0"), 3, where))


def _wxyz_to_xyzw(q):
    return np.array([q[1], q[2], q[3], q[0]])


def _quat_wxyz_to_matrix(q):
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def _resolve_mesh(uri: str, urdf_dir: str, mesh_dir: str | None) -> str:
    """A mesh filename from the URDF as a local path (see the module docstring for the search order)."""
    if uri.startswith("file://"):
        p = uri[len("file://"):]
        return os.path.normpath(p if os.path.isabs(p) else os.path.join(urdf_dir, p))
    if uri.startswith("package://"):
        rest = uri[len("package://"):].lstrip("/")
        _, _, sub = rest.partition("/")
        pkg, _, _ = rest.partition("/")
        bases = ([mesh_dir] if mesh_dir else []) + [urdf_dir, os.path.dirname(urdf_dir),
                                                     os.path.dirname(os.path.dirname(urdf_dir))]
        cands = [os.path.join(b, r) for b in bases for r in (rest, sub) if r]
        a = urdf_dir  # the package's own folder: an ancestor of the URDF named PKG
        while os.path.dirname(a) != a:
            if os.path.basename(a) == pkg:
                cands.append(os.path.join(a, sub))
                break
            a = os.path.dirname(a)
    elif os.path.isabs(uri):
        return os.path.normpath(uri)
    else:
        cands = ([os.path.join(mesh_dir, uri)] if mesh_dir else []) + [os.path.join(urdf_dir, uri)]
    for c in cands:
        if os.path.isfile(c):
            return os.path.normpath(c)
    return os.path.normpath(cands[0])


def _readable_mesh(file: str) -> str | None:
    """Why trimesh cannot load ``file`` (None when it can, as far as a cheap check tells)."""
    if not os.path.isfile(file):
        return "file not found"
    import trimesh

    ext = os.path.basename(file).lower().rsplit(".", 1)[-1] if "." in os.path.basename(file) else ""
    if ext not in trimesh.available_formats():
        return f"format '.{ext}' is not readable by trimesh"
    return None


def _fit_capsule(points: np.ndarray):
    """A capsule (pos, quat xyzw, radius, half_length) around points (N, 3): see the module docstring."""
    mean = points.mean(axis=0)
    cov = np.cov((points - mean).T) if len(points) > 1 else np.zeros((3, 3))
    _, vecs = np.linalg.eigh(cov)  # ascending variance: the last column is the principal axis
    R = vecs.copy()
    if np.linalg.det(R) < 0:
        R[:, 0] = -R[:, 0]
    u = (points - mean) @ R  # coordinates in the principal frame (z = principal axis)
    mid = (u.min(axis=0) + u.max(axis=0)) / 2
    u = u - mid
    radius = float(np.sqrt(u[:, 0] ** 2 + u[:, 1] ** 2).max())
    extent = float(u[:, 2].max())
    radius = max(radius, 1e-4)
    return mean + R @ mid, matrix_to_quat(R), radius, max(extent - radius, 0.0)


def read_urdf(path: str, *, root_link: str | None = None, mesh_dir: str | None = None,
              mimic_tolerance: float = DEFAULT_MIMIC_TOLERANCE, fit_mesh_capsules: bool = True) -> dict:
    """Parse a URDF's link tree into the arrays :func:`~dgn_warp.hands.mjcf.read_mjcf` returns.

    Args:
        path: the URDF file.
        root_link: name of the hand's root link (its frame is the hand's root frame); by default the URDF's only
            root link.
        mesh_dir: a folder to look for mesh files in before the URDF's folder (also the base of ``package://``).
        mimic_tolerance: [rad] the coupling tolerance given to mimic joints.
        fit_mesh_capsules: fit a capsule to each collision mesh (see the module docstring); when False, collision
            meshes are returned as ``mesh_collision_refs`` (like ``visual_refs``) for
            :func:`dgn_warp.hands.onboard.fit_missing_collision` to fit one primitive per link.

    Returns a dict of the arrays :class:`~dgn_warp.hands.model.HandModel` needs, plus visual mesh file references.
    Raises :class:`InputError` (naming the file) for a missing file, malformed XML, no links, a joint that names an
    unknown link, several root links, a cycle, an unsupported joint type or a revolute joint without limits.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise InputError(path, "URDF file not found")
    try:
        tree = ET.parse(path)
    except ET.ParseError as e:
        raise InputError(path, f"malformed URDF XML ({_one_line(e)})") from None
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(path, f"cannot read URDF ({_one_line(e)})") from None
    robot = tree.getroot()
    if robot.tag != "robot":
        raise InputError(path, f"not a URDF: the root element is <{robot.tag}>, expected <robot>")
    urdf_dir = os.path.dirname(os.path.abspath(path))
    mesh_dir = os.path.abspath(mesh_dir) if mesh_dir else None

    # --- links and joints -------------------------------------------------------------------------------------
    links = {}
    for el in robot.findall("link"):
        name = el.get("name")
        if not name:
            raise InputError(path, "a <link> has no name")
        if name in links:
            raise InputError(path, f"link '{name}' is defined twice")
        links[name] = el
    if not links:
        raise InputError(path, "URDF has no links")

    joints = {}
    parent_joint = {}  # child link -> joint name
    children = {name: [] for name in links}  # parent link -> [joint name] in file order
    for el in robot.findall("joint"):
        name = el.get("name")
        if not name:
            raise InputError(path, "a <joint> has no name")
        jw = f"{path}: joint '{name}'"
        if name in joints:
            raise InputError(jw, "joint is defined twice")
        ends = {}
        for end in ("parent", "child"):
            e = el.find(end)
            if e is None or not e.get("link"):
                raise InputError(jw, f"joint has no <{end} link=...>")
            if e.get("link") not in links:
                raise InputError(jw, f"joint references unknown {end} link '{e.get('link')}'")
            ends[end] = e.get("link")
        if ends["parent"] == ends["child"]:
            raise InputError(jw, f"joint connects link '{ends['child']}' to itself")
        if ends["child"] in parent_joint:
            raise InputError(jw, f"link '{ends['child']}' is already the child of joint "
                                 f"'{parent_joint[ends['child']]}'; a URDF must be a tree")
        joints[name] = (el, ends["parent"], ends["child"])
        parent_joint[ends["child"]] = name
        children[ends["parent"]].append(name)

    roots = [n for n in links if n not in parent_joint]
    if not roots:
        raise InputError(path, "the joints form a cycle: every link has a parent, so there is no root link")
    reached = set()
    stack = list(roots)
    while stack:
        n = stack.pop()
        reached.add(n)
        stack += [joints[j][2] for j in children[n]]
    if len(reached) != len(links):
        cyc = [n for n in links if n not in reached]
        raise InputError(path, f"the joints form a cycle through links {', '.join(repr(n) for n in cyc[:6])}")
    if root_link is None:
        if len(roots) > 1:
            raise InputError(path, f"URDF has several root links ({', '.join(repr(n) for n in roots[:6])}); "
                                   "set the spec's urdf.root_link to the hand's root")
        root_link = roots[0]
    elif root_link not in links:
        raise InputError(path, f"no link named '{root_link}'")

    link_names, parent, off_pos, off_quat, link_joint = [], [], [], [], []
    j_names, j_axis, j_pos, j_lo, j_hi, mimics = [], [], [], [], [], []

    def add_link(name, parent_idx, joint_name):
        idx = len(link_names)
        link_names.append(name)
        parent.append(parent_idx)
        if joint_name is None:  # the root: its own parent joint (if any) is the free grasp pose
            off_pos.append(np.zeros(3))
            off_quat.append(np.array([0.0, 0.0, 0.0, 1.0]))
            link_joint.append(-1)
            return idx
        el = joints[joint_name][0]
        jw = f"{path}: joint '{joint_name}'"
        pos, q = _origin(el, jw)
        off_pos.append(pos)
        off_quat.append(_wxyz_to_xyzw(q))
        jtype = el.get("type")
        if jtype == "fixed":
            link_joint.append(-1)
            return idx
        if jtype not in ("revolute", "continuous"):
            raise InputError(jw, f"unsupported joint type '{jtype}'; hands may use revolute, continuous and fixed "
                                 "joints only")
        ax_el = el.find("axis")
        axis = _floats(ax_el.get("xyz", "1 0 0") if ax_el is not None else "1 0 0", 3, jw)
        n = np.linalg.norm(axis)
        if n == 0:
            raise InputError(jw, "joint axis has zero length")
        if jtype == "continuous":
            lo, hi = -math.pi, math.pi
        else:
            lim = el.find("limit")
            if lim is None:
                raise InputError(jw, "revolute joint has no <limit>; grasp synthesis needs joint limits")
            lo = _float_attr(lim, "lower", jw, default=0.0)  # URDF's defaults
            hi = _float_attr(lim, "upper", jw, default=0.0)
            if not lo < hi:
                raise InputError(jw, f"joint limit lower {lo} is not below upper {hi}")
        m = el.find("mimic")
        if m is not None:
            if not m.get("joint"):
                raise InputError(jw, "<mimic> lacks the 'joint' attribute")
            mult = _float_attr(m, "multiplier", jw, default=1.0)
            offset = _float_attr(m, "offset", jw, default=0.0)
            if offset != 0.0:
                raise InputError(jw, f"mimic offset {offset} is not supported (couplings are q = multiplier * "
                                     "q_leader)")
            mimics.append((joint_name, m.get("joint"), mult))
        link_joint.append(len(j_names))
        j_names.append(joint_name)
        j_axis.append(axis / n)
        j_pos.append(np.zeros(3))
        j_lo.append(lo)
        j_hi.append(hi)
        return idx

    def visit(name, parent_idx, joint_name):
        idx = add_link(name, parent_idx, joint_name)
        for jn in children[name]:
            visit(joints[jn][2], idx, jn)

    visit(root_link, -1, None)

    couplings = []
    for follower, leader, mult in mimics:
        if leader not in j_names:
            why = ("is not a joint of the hand" if leader not in joints
                   else "is not a revolute or continuous joint below the root link")
            raise InputError(f"{path}: joint '{follower}'", f"mimicked joint '{leader}' {why}")
        couplings.append((j_names.index(follower), j_names.index(leader), mult, float(mimic_tolerance)))

    # --- collision geometry and visual meshes -----------------------------------------------------------------
    g_names, g_link, g_type, g_pos, g_quat, g_size = [], [], [], [], [], []
    visuals, mesh_refs = [], []
    for idx, lname in enumerate(link_names):
        lel = links[lname]
        for k, c in enumerate(lel.findall("collision")):
            cname = c.get("name") or f"{lname}_collision{k}"
            cw = f"{path}: link '{lname}' collision '{cname}'"
            pos, q = _origin(c, cw)
            geo = c.find("geometry")
            shape = list(geo) if geo is not None else []
            if len(shape) != 1:
                raise InputError(cw, "<collision> needs a <geometry> with exactly one shape")
            s = shape[0]
            quat = _wxyz_to_xyzw(q)
            if s.tag == "box":
                t, size = GeomType.BOX, _floats(s.get("size", ""), 3, cw) / 2
                if not np.all(size > 0):
                    raise InputError(cw, f"box size must be positive, got '{s.get('size')}'")
            elif s.tag == "sphere":
                t, size = GeomType.SPHERE, [_float_attr(s, "radius", cw, positive=True), 0.0, 0.0]
            elif s.tag in ("cylinder", "capsule"):
                r = _float_attr(s, "radius", cw, positive=True)
                length = _float_attr(s, "length", cw, positive=True)
                half = length / 2 if s.tag == "capsule" else max(length / 2 - r, 0.0)
                t, size = GeomType.CAPSULE, [r, half, 0.0]
            elif s.tag == "mesh":
                if not s.get("filename"):
                    raise InputError(cw, "<mesh> lacks the 'filename' attribute")
                file = _resolve_mesh(s.get("filename"), urdf_dir, mesh_dir)
                scale = _floats(s.get("scale", "1 1 1"), 3, cw)
                why = _readable_mesh(file)
                pts = None
                if why is None:
                    from dgn_warp.mesh_files import load_trimesh

                    try:
                        pts = np.asarray(load_trimesh(file, force="mesh").vertices, dtype=np.float64)
                    except InputError as e:
                        why = e.reason
                    else:
                        if len(pts) == 0 or not np.all(np.isfinite(pts)):
                            why = "it has no usable vertices"
                if why is not None:
                    log.warning("%s: skipping collision mesh %s: %s", cw, file, why)
                    continue
                if not fit_mesh_capsules:
                    mesh_refs.append(dict(link=idx, name=cname, mesh=s.get("filename"), file=file, pos=pos,
                                          quat=q, scale=scale))
                    continue
                R = _quat_wxyz_to_matrix(q)
                gpos, gquat, r, half = _fit_capsule((pts * scale) @ R.T + pos)
                t, size, pos, quat = GeomType.CAPSULE, [r, half, 0.0], gpos, gquat
            else:
                raise InputError(cw, f"unsupported collision geometry <{s.tag}>")
            g_names.append(cname)
            g_link.append(idx)
            g_type.append(int(t))
            g_pos.append(np.asarray(pos, dtype=np.float64))
            g_quat.append(np.asarray(quat, dtype=np.float64))
            g_size.append(np.asarray(size, dtype=np.float64))
        for k, v in enumerate(lel.findall("visual")):
            vname = v.get("name") or f"{lname}_visual{k}"
            vw = f"{path}: link '{lname}' visual '{vname}'"
            m = v.find("geometry/mesh")
            if m is None:
                continue  # primitive visuals are not rendered
            if not m.get("filename"):
                raise InputError(vw, "<mesh> lacks the 'filename' attribute")
            file = _resolve_mesh(m.get("filename"), urdf_dir, mesh_dir)
            pos, q = _origin(v, vw)
            scale = _floats(m.get("scale", "1 1 1"), 3, vw)
            why = _readable_mesh(file)
            if why is not None:
                log.warning("%s: skipping visual mesh %s: %s", vw, file, why)
                continue
            visuals.append(dict(link=idx, name=vname, mesh=m.get("filename"), file=file, pos=pos, quat=q,
                                scale=scale))

    return tree_arrays(link_names=link_names, parent=parent, off_pos=off_pos, off_quat=off_quat,
                       link_joint=link_joint, j_names=j_names, j_axis=j_axis, j_pos=j_pos, j_lo=j_lo, j_hi=j_hi,
                       g_names=g_names, g_link=g_link, g_type=g_type, g_pos=g_pos, g_quat=g_quat, g_size=g_size,
                       visuals=visuals, couplings=couplings) | dict(mesh_collision_refs=mesh_refs)
