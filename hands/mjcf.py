"""Read a hand's kinematic tree, collision primitives and visual meshes from an MJCF file.

Only what grasp synthesis needs is read: bodies below a chosen root body, their hinge joints (axis, anchor and
range), primitive collision geoms (capsule, box, sphere) of a chosen class, and visual mesh geoms. The root body's
own joints are dropped: the root pose is the grasp's free 6-DoF pose. Fixed tendons that couple two joints are
reported so the optimizer can honour them.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET

import numpy as np

from dgn_warp.errors import InputError

from .model import GeomType, tree_arrays


def quat_mul_wxyz(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ])


def _floats(text, n, where):
    try:
        vals = [float(v) for v in text.split()]
    except ValueError:
        raise InputError(where, f"cannot parse numbers from '{text}'") from None
    if len(vals) != n:
        raise InputError(where, f"expected {n} numbers, got '{text}'")
    return np.array(vals)


def _orientation_wxyz(el, where, angle_scale):
    """MJCF orientation attributes of an element as a unit quaternion (w, x, y, z)."""
    if el.get("quat") is not None:
        q = _floats(el.get("quat"), 4, where)
    elif el.get("axisangle") is not None:
        v = _floats(el.get("axisangle"), 4, where)
        axis = v[:3] / np.linalg.norm(v[:3])
        ang = v[3] * angle_scale
        q = np.concatenate([[math.cos(ang / 2)], math.sin(ang / 2) * axis])
    elif el.get("euler") is not None:
        # MJCF's default eulerseq is "xyz": rotations about the moving axes x, then y, then z.
        e = _floats(el.get("euler"), 3, where) * angle_scale
        q = np.array([1.0, 0.0, 0.0, 0.0])
        for i in range(3):
            axis = np.zeros(3)
            axis[i] = 1.0
            q = quat_mul_wxyz(q, np.concatenate([[math.cos(e[i] / 2)], math.sin(e[i] / 2) * axis]))
    elif el.get("zaxis") is not None or el.get("xyaxes") is not None:
        raise InputError(where, "zaxis/xyaxes orientations are not supported; use quat, euler or axisangle")
    else:
        q = np.array([1.0, 0.0, 0.0, 0.0])
    return q / np.linalg.norm(q)


def wxyz_to_xyzw(q):
    return np.array([q[1], q[2], q[3], q[0]])


def read_mjcf(path: str, *, root_body: str, collision_class: str | None, visual_class: str | None,
              mesh_dir: str | None = None, asset_files: tuple[str, ...] = (), angle_unit: str = "radian"):
    """Parse an MJCF body tree into plain arrays.

    Args:
        path: the MJCF file holding the body tree.
        root_body: name of the root body (its frame is the hand's root frame).
        collision_class: geoms of this default class (or, when None, every primitive geom with contype or
            conaffinity nonzero) are collision primitives.
        visual_class: mesh geoms of this class are visual meshes.
        mesh_dir: folder of the mesh files; defaults to the MJCF's folder.
        asset_files: further MJCF files holding ``<mesh>`` assets and ``<tendon>`` definitions.
        angle_unit: the ``compiler angle`` of the model, "radian" or "degree".

    Returns a dict of the arrays :class:`~dgn_warp.hands.model.HandModel` needs, plus visual mesh file references.
    """
    if not os.path.isfile(path):
        raise InputError(path, "MJCF file not found")
    try:
        tree = ET.parse(path)
    except ET.ParseError as e:
        raise InputError(path, f"malformed MJCF XML ({e})") from None
    angle_scale = 1.0 if angle_unit == "radian" else math.pi / 180.0

    meshes = {}
    tendons = []
    for extra in (path, *asset_files):
        try:
            et = tree if extra == path else ET.parse(extra)
        except (ET.ParseError, OSError) as e:
            raise InputError(extra, f"cannot read MJCF asset file ({e})") from None
        for m in et.iter("mesh"):
            if m.get("name") and m.get("file"):
                scale = _floats(m.get("scale", "1 1 1"), 3, f"{extra}: mesh {m.get('name')}")
                meshes[m.get("name")] = (m.get("file"), scale)
        for t in et.iter("fixed"):
            tendons.append([(j.get("joint"), float(j.get("coef", "1"))) for j in t.findall("joint")]
                           + [(None, t.get("range"))])

    root = None
    for b in tree.iter("body"):
        if b.get("name") == root_body:
            root = b
            break
    if root is None:
        raise InputError(path, f"no body named '{root_body}'")

    link_names, parent, off_pos, off_quat, link_joint = [], [], [], [], []
    j_names, j_axis, j_pos, j_lo, j_hi = [], [], [], [], []
    g_names, g_link, g_type, g_pos, g_quat, g_size = [], [], [], [], [], []
    visuals, mesh_refs = [], []

    def visit(body, parent_idx, is_root):
        idx = len(link_names)
        name = body.get("name", f"body{idx}")
        where = f"{path}: body '{name}'"
        link_names.append(name)
        parent.append(parent_idx)
        if is_root:
            off_pos.append(np.zeros(3))
            off_quat.append(np.array([0.0, 0.0, 0.0, 1.0]))
        else:
            off_pos.append(_floats(body.get("pos", "0 0 0"), 3, where))
            off_quat.append(wxyz_to_xyzw(_orientation_wxyz(body, where, angle_scale)))
        joints = [] if is_root else [j for j in body.findall("joint")]
        joints = [j for j in joints if j.get("type", "hinge") == "hinge"]
        if len(joints) > 1:
            raise InputError(where, "bodies with more than one hinge joint are not supported")
        if joints:
            j = joints[0]
            jw = f"{path}: joint '{j.get('name')}'"
            axis = _floats(j.get("axis", "0 0 1"), 3, jw)
            n = np.linalg.norm(axis)
            if not np.isfinite(n) or n == 0:
                raise InputError(jw, "joint axis has zero length")
            if j.get("range") is None:
                raise InputError(jw, "joint has no range; grasp synthesis needs joint limits")
            lo, hi = _floats(j.get("range"), 2, jw) * angle_scale
            if not lo < hi:
                raise InputError(jw, f"joint range lower {lo} is not below upper {hi}")
            link_joint.append(len(j_names))
            j_names.append(j.get("name"))
            j_axis.append(axis / n)
            j_pos.append(_floats(j.get("pos", "0 0 0"), 3, jw))
            j_lo.append(lo)
            j_hi.append(hi)
        else:
            link_joint.append(-1)
        for g in body.findall("geom"):
            gcls = g.get("class")
            gtype = g.get("type", "sphere")
            gw = f"{path}: geom '{g.get('name')}'"
            no_contact = g.get("contype", "1") == "0" and g.get("conaffinity", "1") == "0"
            is_visual = (gcls == visual_class) if visual_class is not None else no_contact
            if is_visual and g.get("mesh"):
                visuals.append(dict(link=idx, name=g.get("name") or g.get("mesh"), mesh=g.get("mesh"),
                                    pos=_floats(g.get("pos", "0 0 0"), 3, gw),
                                    quat=_orientation_wxyz(g, gw, angle_scale)))
                continue
            is_coll = (gcls == collision_class) if collision_class is not None else (
                g.get("contype", "1") != "0" or g.get("conaffinity", "1") != "0")
            if is_coll and gtype == "mesh" and g.get("mesh"):
                mesh_refs.append(dict(link=idx, name=g.get("name") or g.get("mesh"), mesh=g.get("mesh"),
                                      pos=_floats(g.get("pos", "0 0 0"), 3, gw),
                                      quat=_orientation_wxyz(g, gw, angle_scale)))
                continue
            if not is_coll or gtype not in ("capsule", "box", "sphere"):
                continue
            if g.get("fromto") is not None:
                raise InputError(gw, "fromto geoms are not supported; use pos/quat/size")
            size = [float(v) for v in g.get("size", "").split()]
            if gtype == "capsule":
                t, s = GeomType.CAPSULE, [size[0], size[1], 0.0]
            elif gtype == "box":
                t, s = GeomType.BOX, size[:3]
            else:
                t, s = GeomType.SPHERE, [size[0], 0.0, 0.0]
            g_names.append(g.get("name") or f"geom{len(g_names)}")
            g_link.append(idx)
            g_type.append(int(t))
            g_pos.append(_floats(g.get("pos", "0 0 0"), 3, gw))
            g_quat.append(wxyz_to_xyzw(_orientation_wxyz(g, gw, angle_scale)))
            g_size.append(np.array(s, dtype=float))
        for child in body.findall("body"):
            visit(child, idx, False)

    visit(root, -1, True)

    mesh_dir = mesh_dir or os.path.dirname(path)
    for v in visuals + mesh_refs:
        if v["mesh"] not in meshes:
            raise InputError(path, f"geom '{v['name']}' uses unknown mesh '{v['mesh']}'")
        f, scale = meshes[v["mesh"]]
        v["file"] = os.path.join(mesh_dir, f)
        v["scale"] = scale

    # Fixed tendons of the form c0*q0 + c1*q1 in a narrow range couple two joints: q0 ~ -(c1/c0) q1, within a
    # tolerance set by the tendon's range.
    couplings = []
    for t in tendons:
        (*pairs, (_, rng)) = t
        if len(pairs) == 2 and all(p[0] in j_names for p in pairs) and rng is not None:
            lo, hi = (float(x) for x in rng.split())
            (ja, ca), (jb, cb) = pairs
            if hi - lo < 0.005 and ca * cb < 0:
                # |ca qa + cb qb| <= (hi - lo) / 2  <=>  |qa - ratio qb| <= tolerance
                couplings.append((j_names.index(ja), j_names.index(jb), -cb / ca, (hi - lo) / 2 / abs(ca)))

    return tree_arrays(link_names=link_names, parent=parent, off_pos=off_pos, off_quat=off_quat,
                       link_joint=link_joint, j_names=j_names, j_axis=j_axis, j_pos=j_pos, j_lo=j_lo, j_hi=j_hi,
                       g_names=g_names, g_link=g_link, g_type=g_type, g_pos=g_pos, g_quat=g_quat, g_size=g_size,
                       visuals=visuals, couplings=couplings) | dict(mesh_collision_refs=mesh_refs)
