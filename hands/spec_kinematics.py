"""A hand spec's kinematics: its URDF or MJCF read (asset paths resolved against the spec, an installed
distribution or a package), links attached by fixed joints collapsed into their parents, and the spec's fitted
collision primitives added. The loader (``load_hand``), onboarding (``onboard.py``) and the generator
(``generate.py``) all read a spec's kinematics through :func:`read_spec_kinematics`.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import os

import numpy as np

from dgn_warp.errors import InputError

from .kinematics import matrix_to_quat, quat_to_matrix
from .mjcf import quat_mul_wxyz, read_mjcf
from .model import GeomType


def missing_extra(spec: dict) -> str | None:
    """Why a spec's asset package is not usable (a one-line message with the pip command), or None."""
    dist = spec.get("distribution")
    if not dist:
        return None
    try:
        importlib.metadata.distribution(dist)
    except importlib.metadata.PackageNotFoundError:
        extra = spec.get("extra")
        how = spec.get("install") or (f"pip install 'dgn-warp[{extra}]'" if extra else f"pip install {dist}")
        return f"needs the optional package '{dist}', which is not installed: {how}"
    return None


def resolve_path(spec: dict, rel: str, spec_path: str) -> str:
    """A path in the spec: relative to an installed distribution's root (``distribution``, e.g. site-packages for
    a wheel), a Python package (``package``) or the spec file."""
    pkg = spec.get("package")
    if spec.get("distribution"):
        why = missing_extra(spec)
        if why:
            raise InputError(f"hand '{spec.get('name', spec_path)}'", why)
        base = str(importlib.metadata.distribution(spec["distribution"]).locate_file(""))
    elif pkg:
        s = importlib.util.find_spec(pkg)
        if s is None or not s.submodule_search_locations:
            raise InputError(spec_path, f"hand assets need the Python package '{pkg}', which is not installed")
        base = list(s.submodule_search_locations)[0]
    else:
        base = os.path.dirname(os.path.abspath(spec_path))
    return os.path.normpath(os.path.join(base, rel))


def read_spec_kinematics(spec: dict, spec_path: str) -> dict:
    """The spec's kinematics: its URDF or MJCF, with fixed links collapsed (``collapse_fixed``) and the
    ``fitted_collision`` primitives added (below)."""
    kin = _read_file_kinematics(spec, spec_path)
    if spec.get("collapse_fixed"):
        kin = collapse_fixed(kin)
    if spec.get("fitted_collision"):
        kin = add_fitted_collision(kin, spec["fitted_collision"], spec_path)
    return kin


def _read_file_kinematics(spec: dict, spec_path: str) -> dict:
    u = spec.get("urdf")
    if u is not None:  # {"file": ..., "root_link": ..., "mesh_dir": ..., "mimic_tolerance": ...}; see hands/urdf.py
        if not isinstance(u, dict) or "file" not in u:
            raise InputError(spec_path, "hand spec's 'urdf' block needs a 'file'")
        from .urdf import DEFAULT_MIMIC_TOLERANCE, read_urdf

        return read_urdf(resolve_path(spec, u["file"], spec_path), root_link=u.get("root_link"),
                         mesh_dir=resolve_path(spec, u["mesh_dir"], spec_path) if u.get("mesh_dir") else None,
                         mimic_tolerance=float(u.get("mimic_tolerance", DEFAULT_MIMIC_TOLERANCE)),
                         fit_mesh_capsules=not u.get("fit_collision_per_link", False))
    m = spec.get("mjcf")
    if not isinstance(m, dict) or "file" not in m or "root_body" not in m:
        raise InputError(spec_path, "hand spec needs an 'mjcf' block with 'file' and 'root_body' (or a 'urdf' block)")
    return read_mjcf(
        resolve_path(spec, m["file"], spec_path),
        root_body=m["root_body"],
        collision_class=m.get("collision_class"),
        visual_class=m.get("visual_class"),
        mesh_dir=resolve_path(spec, m["mesh_dir"], spec_path) if m.get("mesh_dir") else None,
        asset_files=tuple(resolve_path(spec, a, spec_path) for a in m.get("asset_files", [])),
        angle_unit=m.get("angle", "radian"),
    )


def _xyzw_to_wxyz(q):
    return np.array([q[3], q[0], q[1], q[2]])


def collapse_fixed(kin: dict) -> dict:
    """Merge every link attached by a fixed joint into its parent (recursively); joints are unchanged.

    Returns a new kinematics dict with the merged links' collision geoms and visual references expressed in the
    frame of the link they were merged into, and ``merged_into`` mapping each removed link's name to it.
    """
    names = kin["link_names"]
    L = len(names)
    target = np.arange(L)
    T_R = [np.eye(3)] * L  # link frame in its target's frame
    T_p = [np.zeros(3)] * L
    for i in range(1, L):
        par = int(kin["link_parent"][i])
        Ro = quat_to_matrix(kin["link_offset_quat"][i])
        if kin["link_joint"][i] < 0 and par >= 0:
            target[i] = target[par]
            T_R[i] = T_R[par] @ Ro
            T_p[i] = T_R[par] @ kin["link_offset_pos"][i] + T_p[par]
    keep = [i for i in range(L) if target[i] == i]
    new_index = {old: k for k, old in enumerate(keep)}
    out = dict(kin)
    out["link_names"] = tuple(names[i] for i in keep)
    parent, off_pos, off_quat = [], [], []
    for i in keep:
        par = int(kin["link_parent"][i])
        if par < 0:
            parent.append(-1)
            off_pos.append(kin["link_offset_pos"][i])
            off_quat.append(kin["link_offset_quat"][i])
            continue
        Ro = quat_to_matrix(kin["link_offset_quat"][i])
        parent.append(new_index[int(target[par])])
        off_pos.append(T_R[par] @ kin["link_offset_pos"][i] + T_p[par])
        off_quat.append(matrix_to_quat(T_R[par] @ Ro))
    out["link_parent"] = np.array(parent, dtype=np.int32)
    out["link_offset_pos"] = np.array(off_pos, dtype=np.float64).reshape(-1, 3)
    out["link_offset_quat"] = np.array(off_quat, dtype=np.float64).reshape(-1, 4)
    out["link_joint"] = np.array([kin["link_joint"][i] for i in keep], dtype=np.int32)
    g_link = np.asarray(kin["geom_link"], dtype=np.int64)
    g_pos = np.array(kin["geom_pos"], dtype=np.float64).reshape(-1, 3)
    g_quat = np.array(kin["geom_quat"], dtype=np.float64).reshape(-1, 4)
    for g in range(len(g_link)):
        li = int(g_link[g])
        R, p = T_R[li], T_p[li]
        g_pos[g] = R @ g_pos[g] + p
        g_quat[g] = matrix_to_quat(R @ quat_to_matrix(g_quat[g]))
        g_link[g] = new_index[int(target[li])]
    out["geom_link"] = g_link.astype(np.int32)
    out["geom_pos"], out["geom_quat"] = g_pos, g_quat

    def moved(refs):  # mesh references re-expressed in the frame of the link they merge into
        out_refs = []
        for v in refs:
            li = int(v["link"])
            R, p = T_R[li], T_p[li]
            v = dict(v)
            v["pos"] = R @ np.asarray(v["pos"], dtype=np.float64) + p
            v["quat"] = quat_mul_wxyz(_xyzw_to_wxyz(matrix_to_quat(R)), np.asarray(v["quat"], dtype=np.float64))
            v["link"] = new_index[int(target[li])]
            out_refs.append(v)
        return out_refs

    out["visual_refs"] = moved(kin["visual_refs"])
    if "mesh_collision_refs" in kin:
        out["mesh_collision_refs"] = moved(kin["mesh_collision_refs"])
    out["merged_into"] = {names[i]: names[int(target[i])] for i in range(L) if target[i] != i}
    return out


# --- primitive fitting ----------------------------------------------------------------------------------------


def add_fitted_collision(kin: dict, entries: list, where: str) -> dict:
    """The kinematics dict with the spec's ``fitted_collision`` primitives appended."""
    if not entries:
        return kin
    kin = dict(kin)
    names = list(kin["link_names"])
    g_names, g_link, g_type = list(kin["geom_names"]), list(kin["geom_link"]), list(kin["geom_type"])
    g_pos, g_quat, g_size = list(kin["geom_pos"]), list(kin["geom_quat"]), list(kin["geom_size"])
    for k, e in enumerate(entries):
        try:
            li = names.index(e["link"])
            t = GeomType[str(e["type"]).upper()]
            pos, quat, size = (np.asarray(e[f], dtype=np.float64) for f in ("pos", "quat", "size"))
        except (KeyError, ValueError, TypeError) as err:
            raise InputError(where, f"fitted_collision entry {k} is malformed ({err})") from None
        if pos.shape != (3,) or quat.shape != (4,) or size.shape != (3,) or not np.all(np.isfinite(size)):
            raise InputError(where, f"fitted_collision entry {k} needs pos (3), quat (4, xyzw) and size (3)")
        g_names.append(str(e.get("name", f"{e['link']}_fitted")))
        g_link.append(li)
        g_type.append(int(t))
        g_pos.append(pos)
        g_quat.append(quat / np.linalg.norm(quat))
        g_size.append(size)
    kin["geom_names"] = tuple(g_names)
    kin["geom_link"] = np.array(g_link, dtype=np.int32)
    kin["geom_type"] = np.array(g_type, dtype=np.int32)
    kin["geom_pos"] = np.array(g_pos, dtype=np.float64).reshape(-1, 3)
    kin["geom_quat"] = np.array(g_quat, dtype=np.float64).reshape(-1, 4)
    kin["geom_size"] = np.array(g_size, dtype=np.float64).reshape(-1, 3)
    return kin
