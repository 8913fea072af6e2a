"""Hand descriptions as data.

Installed as ``dgn_warp.hands``: pyproject.toml's ``package-dir`` maps this folder (``hands/``) there.

A hand is a JSON spec (``hands/<name>/hand.json``) that points at an MJCF for its kinematics and collision
primitives, and carries a canonical open pose, the palm frame and the *generated* contact candidates and
self-penetration spheres (see :mod:`dgn_warp.hands.generate`). Built-in hands: ``shadow`` and, with their optional
asset packages installed, the hands of :mod:`dgn_warp.hands.builtin`.
"""

from __future__ import annotations

import functools
import importlib.metadata
import importlib.util
import json
import os

import numpy as np

from dgn_warp.errors import InputError

from .mjcf import read_mjcf
from .model import GeomType, HandModel, VisualMesh
from .spec import check_spec

__all__ = ["GeomType", "HandModel", "VisualMesh", "load_hand", "builtin_hands"]

_HERE = os.path.dirname(os.path.abspath(__file__))


def builtin_hands() -> list[str]:
    return sorted(d for d in os.listdir(_HERE) if os.path.isfile(os.path.join(_HERE, d, "hand.json")))


def missing_extra(spec: dict) -> str | None:
    """Why a spec's asset package is not usable (a one-line message with the pip command), or None."""
    dist = spec.get("distribution")
    if not dist:
        return None
    try:
        importlib.metadata.distribution(dist)
    except importlib.metadata.PackageNotFoundError:
        extra = spec.get("extra")
        how = f"pip install 'dgn-warp[{extra}]'" if extra else f"pip install {dist}"
        return f"needs the optional package '{dist}', which is not installed: {how}"
    return None


def _resolve(spec: dict, rel: str, spec_path: str) -> str:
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
    ``fitted_collision`` primitives added (see :mod:`dgn_warp.hands.onboard`)."""
    kin = _read_file_kinematics(spec, spec_path)
    if spec.get("collapse_fixed"):
        from .onboard import collapse_fixed

        kin = collapse_fixed(kin)
    if spec.get("fitted_collision"):
        from .onboard import add_fitted_collision

        kin = add_fitted_collision(kin, spec["fitted_collision"], spec_path)
    return kin


def _read_file_kinematics(spec: dict, spec_path: str) -> dict:
    u = spec.get("urdf")
    if u is not None:  # {"file": ..., "root_link": ..., "mesh_dir": ..., "mimic_tolerance": ...}; see hands/urdf.py
        if not isinstance(u, dict) or "file" not in u:
            raise InputError(spec_path, "hand spec's 'urdf' block needs a 'file'")
        from .urdf import DEFAULT_MIMIC_TOLERANCE, read_urdf

        return read_urdf(_resolve(spec, u["file"], spec_path), root_link=u.get("root_link"),
                         mesh_dir=_resolve(spec, u["mesh_dir"], spec_path) if u.get("mesh_dir") else None,
                         mimic_tolerance=float(u.get("mimic_tolerance", DEFAULT_MIMIC_TOLERANCE)),
                         fit_mesh_capsules=not u.get("fit_collision_per_link", False))
    m = spec.get("mjcf")
    if not isinstance(m, dict) or "file" not in m or "root_body" not in m:
        raise InputError(spec_path, "hand spec needs an 'mjcf' block with 'file' and 'root_body' (or a 'urdf' block)")
    return read_mjcf(
        _resolve(spec, m["file"], spec_path),
        root_body=m["root_body"],
        collision_class=m.get("collision_class"),
        visual_class=m.get("visual_class"),
        mesh_dir=_resolve(spec, m["mesh_dir"], spec_path) if m.get("mesh_dir") else None,
        asset_files=tuple(_resolve(spec, a, spec_path) for a in m.get("asset_files", [])),
        angle_unit=m.get("angle", "radian"),
    )


def _load_visuals(kin: dict, spec_path: str) -> tuple[VisualMesh, ...]:
    import trimesh

    from .kinematics import quat_to_matrix

    out = []
    for v in kin["visual_refs"]:
        try:
            mesh = trimesh.load(v["file"], force="mesh")
        except Exception as e:  # trimesh raises many types
            raise InputError(v["file"], f"cannot read visual mesh ({e})") from None
        R = quat_to_matrix(np.roll(v["quat"], -1))
        verts = (np.asarray(mesh.vertices) * v["scale"]) @ R.T + v["pos"]
        out.append(VisualMesh(link=v["link"], name=v["name"], vertices=verts.astype(np.float32),
                              faces=np.asarray(mesh.faces, dtype=np.int32)))
    return tuple(out)


def read_spec(name_or_path: str) -> tuple[dict, str]:
    """The parsed JSON of a built-in hand (by name) or of a hand spec file (by path), and the file's path.

    Raises InputError for an unknown name, a missing file or malformed JSON; the fields are not checked here
    (:func:`~dgn_warp.hands.spec.check_spec` does that).
    """
    if os.path.isfile(os.path.join(_HERE, str(name_or_path), "hand.json")):
        path = os.path.join(_HERE, name_or_path, "hand.json")
    elif str(name_or_path).endswith(".json"):
        path = name_or_path
        if not os.path.isfile(path):
            raise InputError(path, "hand spec file not found")
    else:
        raise InputError(f"hand '{name_or_path}'",
                         f"unknown hand; built-in hands are {', '.join(builtin_hands())}, or pass a hand spec .json")
    try:
        with open(path, encoding="utf-8") as f:
            spec = json.load(f)
    except json.JSONDecodeError as e:
        raise InputError(path, f"malformed hand spec JSON ({e})") from None
    except UnicodeDecodeError:
        raise InputError(path, "malformed hand spec JSON (not UTF-8 text)") from None
    except OSError as e:
        raise InputError(path, f"cannot read hand spec ({e.strerror or e})") from None
    return spec, path


@functools.lru_cache(maxsize=8)
def load_hand(name_or_path: str = "shadow", *, visuals: bool = True) -> HandModel:
    """Load a built-in hand by name (``"shadow"``) or a hand spec JSON by path."""
    spec, path = read_spec(name_or_path)
    check_spec(spec, path)
    kin = read_spec_kinematics(spec, path)
    gen = spec.get("generated")
    if not gen:
        raise InputError(path, "hand spec has no 'generated' block; run python -m dgn_warp.hands.generate on it")
    names = kin["link_names"]

    def link_ids(lst):
        try:
            return np.array([names.index(n) for n in lst], dtype=np.int32)
        except ValueError as e:
            raise InputError(path, f"generated data names a link the MJCF lacks ({e})") from None

    try:
        canon = np.array([spec["canonical_pose"][j] for j in kin["joint_names"]], dtype=np.float64)
    except KeyError as e:
        raise InputError(path, f"canonical_pose lacks joint {e}") from None
    lo, hi = kin["joint_lower"], kin["joint_upper"]
    if np.any(canon < lo - 1e-9) or np.any(canon > hi + 1e-9):
        raise InputError(path, "canonical_pose lies outside the joint limits")
    pn = np.asarray(spec["palm_normal"], dtype=np.float64)
    return HandModel(
        name=spec.get("name", os.path.basename(os.path.dirname(path))),
        link_names=names,
        link_parent=kin["link_parent"],
        link_offset_pos=kin["link_offset_pos"],
        link_offset_quat=kin["link_offset_quat"],
        link_joint=kin["link_joint"],
        joint_names=kin["joint_names"],
        joint_axis=kin["joint_axis"],
        joint_pos=kin["joint_pos"],
        joint_lower=lo,
        joint_upper=hi,
        geom_names=kin["geom_names"],
        geom_link=kin["geom_link"],
        geom_type=kin["geom_type"],
        geom_pos=kin["geom_pos"],
        geom_quat=kin["geom_quat"],
        geom_size=kin["geom_size"],
        contact_link=link_ids(gen["contact_links"]),
        contact_point=np.array(gen["contact_points"], dtype=np.float64),
        contact_normal=np.array(gen["contact_normals"], dtype=np.float64),
        sphere_link=link_ids(gen["sphere_links"]),
        sphere_center=np.array(gen["sphere_centers"], dtype=np.float64),
        sphere_radius=np.array(gen["sphere_radii"], dtype=np.float64),
        sphere_pairs=np.array(gen["sphere_pairs"], dtype=np.int32).reshape(-1, 2),
        canonical_joints=canon,
        palm_normal=pn / np.linalg.norm(pn),
        palm_center=np.asarray(spec["palm_center"], dtype=np.float64),
        visuals=_load_visuals(kin, path) if visuals else (),
        source=_resolve(spec, (spec.get("urdf") or spec["mjcf"])["file"], path),
        couplings=kin["couplings"] if spec.get("use_tendon_couplings", True) else (),
    )
