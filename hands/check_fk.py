"""The FK check of ``dgn-warp hand check``: a hand spec's kinematics against an independent reader of its file,
MuJoCo's compiled model for an MJCF and yourdfpy for a URDF (see :mod:`dgn_warp.hands.check`)."""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET

import numpy as np

from .spec_kinematics import resolve_path as _resolve
from .check_config import CheckConfig, CheckResult
from .kinematics import link_transforms, quat_to_matrix
from .model import GeomType, HandModel

__all__ = ["check_fk"]


# --- FK against the reference -------------------------------------------------------------------------------


def _random_joints(hand: HandModel, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    q = rng.uniform(hand.joint_lower, hand.joint_upper, size=(n, hand.num_joints))
    for f, l, ratio, _ in hand.couplings:  # a follower as its leader moves it (mimic joints need this)
        q[:, f] = ratio * q[:, l]
    return q


def _mujoco_model(spec: dict, spec_path: str):
    import mujoco

    m = spec["mjcf"]
    file = _resolve(spec, m["file"], spec_path)
    try:
        if ET.parse(file).getroot().find("worldbody") is not None:
            return mujoco.MjModel.from_xml_path(file)
        # a body fragment: MuJoCo compiles it inside a wrapper naming the spec's asset files and mesh folder
        mesh_dir = _resolve(spec, m["mesh_dir"], spec_path) if m.get("mesh_dir") else os.path.dirname(file)
        includes = []
        for a in m.get("asset_files", []):
            path = _resolve(spec, a, spec_path)
            tags = {c.tag for c in ET.parse(path).getroot()}
            asset_only = tags <= {"mesh", "texture", "material", "hfield", "skin"}
            includes.append(f'<asset><include file="{path}"/></asset>' if asset_only else f'<include file="{path}"/>')
        xml = (f'<mujoco><compiler angle="{m.get("angle", "radian")}" meshdir="{mesh_dir}"/>{"".join(includes)}'
               f'<worldbody><include file="{file}"/></worldbody></mujoco>')
        return mujoco.MjModel.from_xml_string(xml)
    except (ValueError, ET.ParseError, OSError) as e:  # mujoco raises ValueError for XML and compile errors
        raise _ReferenceFailed(f"MuJoCo cannot compile {os.path.basename(file)}: {' '.join(str(e).split())}")


class _ReferenceFailed(Exception):
    """The reference could not load the hand's file: the FK check fails with this message."""


def _worst(err: dict) -> str:
    name, value = max(err.items(), key=lambda kv: kv[1])
    return f"{value:.2e} at {name}"


def _fk_mujoco(hand: HandModel, spec: dict, spec_path: str, q: np.ndarray, tol: float) -> CheckResult:
    import mujoco

    model = _mujoco_model(spec, spec_path)
    data = mujoco.MjData(model)

    def ident(kind, name):
        return mujoco.mj_name2id(model, kind, name)

    bodies = [ident(mujoco.mjtObj.mjOBJ_BODY, n) for n in hand.link_names]
    joints = [ident(mujoco.mjtObj.mjOBJ_JOINT, n) for n in hand.joint_names]
    missing = [n for n, b in zip(hand.link_names, bodies) if b < 0] + [n for n, j in zip(hand.joint_names, joints)
                                                                       if j < 0]
    if missing:
        return CheckResult(name="FK vs MuJoCo", passed=False, detail=f"MuJoCo's model lacks {', '.join(missing[:4])}")
    fitted = {str(e.get("name")) for e in spec.get("fitted_collision", []) if isinstance(e, dict)}
    geoms = [(g, ident(mujoco.mjtObj.mjOBJ_GEOM, n)) for g, n in enumerate(hand.geom_names) if n not in fitted]
    geoms = [(g, m) for g, m in geoms if m >= 0]
    err_link, err_geom = {}, {}
    for qi in q:
        data.qpos[:] = model.qpos0
        data.qpos[[model.jnt_qposadr[j] for j in joints]] = qi
        mujoco.mj_kinematics(model, data)
        R0, p0 = data.xmat[bodies[0]].reshape(3, 3), data.xpos[bodies[0]]
        R, p = link_transforms(hand, qi)
        for i, b in enumerate(bodies):
            e = max(np.abs(R0.T @ data.xmat[b].reshape(3, 3) - R[i]).max(),
                    np.abs(R0.T @ (data.xpos[b] - p0) - p[i]).max())
            err_link[hand.link_names[i]] = max(err_link.get(hand.link_names[i], 0.0), e)
        for g, m in geoms:
            li = hand.geom_link[g]
            Rg = R[li] @ quat_to_matrix(hand.geom_quat[g])
            Rm = R0.T @ data.geom_xmat[m].reshape(3, 3)
            e = np.abs(R0.T @ (data.geom_xpos[m] - p0) - (R[li] @ hand.geom_pos[g] + p[li])).max()
            t = int(hand.geom_type[g])
            if t == GeomType.BOX:
                e = max(e, np.abs(Rm - Rg).max())
            elif t == GeomType.CAPSULE:  # only the axis matters
                e = max(e, 1.0 - abs(float(Rm[:, 2] @ Rg[:, 2])))
            n_size = {GeomType.BOX: 3, GeomType.CAPSULE: 2, GeomType.SPHERE: 1}[GeomType(t)]
            e = max(e, np.abs(model.geom_size[m][:n_size] - hand.geom_size[g][:n_size]).max())
            err_geom[hand.geom_names[g]] = max(err_geom.get(hand.geom_names[g], 0.0), e)
    worst = max([*err_link.values(), *err_geom.values()])
    detail = (f"{len(q)} poses, {len(bodies)} links, {len(geoms)} file primitives: worst link {_worst(err_link)}"
              + (f", worst primitive {_worst(err_geom)}" if err_geom else ""))
    return CheckResult(name="FK vs MuJoCo", passed=bool(worst <= tol), detail=detail)


def _fk_yourdfpy(hand: HandModel, spec: dict, spec_path: str, q: np.ndarray, tol: float) -> CheckResult:
    import yourdfpy

    file = _resolve(spec, spec["urdf"]["file"], spec_path)
    try:
        robot = yourdfpy.URDF.load(file, load_meshes=False, build_collision_scene_graph=False,
                                   load_collision_meshes=False)
    except (ValueError, KeyError, OSError, ET.ParseError) as e:
        raise _ReferenceFailed(f"yourdfpy cannot load {os.path.basename(file)}: {' '.join(str(e).split())}")
    actuated = set(robot.actuated_joint_names)
    missing = [n for n in hand.link_names if n not in robot.link_map]
    if missing:
        return CheckResult(name="FK vs yourdfpy", passed=False, detail=f"yourdfpy lacks links {', '.join(missing[:4])}")
    err = {}
    for qi in q:
        robot.update_cfg({n: v for n, v in zip(hand.joint_names, qi) if n in actuated})
        R, p = link_transforms(hand, qi)
        for i, link in enumerate(hand.link_names):
            T = robot.get_transform(frame_to=link, frame_from=hand.link_names[0])
            err[link] = max(err.get(link, 0.0), np.abs(T[:3, :3] - R[i]).max(), np.abs(T[:3, 3] - p[i]).max())
    return CheckResult(name="FK vs yourdfpy", passed=bool(max(err.values()) <= tol),
                       detail=f"{len(q)} poses, {len(err)} links: worst {_worst(err)}")


def check_fk(hand: HandModel, spec: dict, spec_path: str, config: CheckConfig = CheckConfig()) -> CheckResult:
    q = _random_joints(hand, config.fk_poses, config.seed)
    urdf = "urdf" in spec
    try:
        return (_fk_yourdfpy if urdf else _fk_mujoco)(hand, spec, spec_path, q, config.fk_tolerance)
    except _ReferenceFailed as e:
        return CheckResult(name="FK vs yourdfpy" if urdf else "FK vs MuJoCo", passed=False, detail=str(e))
