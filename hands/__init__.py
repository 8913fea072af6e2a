"""Hand descriptions as data.

Installed as ``dgn_warp.hands``: pyproject.toml's ``package-dir`` maps this folder (``hands/``) there.

A hand is a JSON spec (``hands/<name>/hand.json``) that points at an MJCF for its kinematics and collision
primitives, and carries a canonical open pose, the palm frame and the *generated* contact candidates and
self-penetration spheres (see :mod:`dgn_warp.hands.generate`). Built-in hands: ``shadow`` and, with their optional
asset packages installed, the hands of :mod:`dgn_warp.hands.builtin`.
"""

from __future__ import annotations

import functools
import json
import os

import numpy as np

from dgn_warp.errors import InputError

from .model import DEFAULT_OBJECT_SCALE, GeomType, HandModel, VisualMesh
from .spec import check_spec
from .spec_kinematics import read_spec_kinematics, resolve_path

__all__ = ["GeomType", "HandModel", "VisualMesh", "load_hand", "builtin_hands"]

_HERE = os.path.dirname(os.path.abspath(__file__))


def builtin_hands() -> list[str]:
    return sorted(d for d in os.listdir(_HERE) if os.path.isfile(os.path.join(_HERE, d, "hand.json")))


def _load_visuals(kin: dict, spec_path: str) -> tuple[VisualMesh, ...]:
    from dgn_warp.mesh_files import load_trimesh

    from .kinematics import quat_to_matrix

    out = []
    for v in kin["visual_refs"]:
        mesh = load_trimesh(v["file"], what="visual mesh", force="mesh")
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
        source=resolve_path(spec, (spec.get("urdf") or spec["mjcf"])["file"], path),
        couplings=kin["couplings"] if spec.get("use_tendon_couplings", True) else (),
        object_scale=float(spec.get("object_scale", DEFAULT_OBJECT_SCALE)),
    )
