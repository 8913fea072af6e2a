"""Get a Grip's "config dict" grasp files (the DexGraspNet fork behind Get a Grip, which works with the Allegro
hand; its README's "Saved Data Format (Last Updated 2023-09-05)").

One ``.npy`` per object and scale holds one dict of arrays, batch first (read with ``np.load(path,
allow_pickle=True).item()``):

- a *hand config dict*: ``trans`` (B, 3) [m] and ``rot`` (B, 3, 3), the root link's pose in the object frame,
  and ``joint_angles`` (B, J) [rad] in the hand's joint order (for the Allegro hand ``joint_0.0`` ...
  ``joint_15.0``, as dgn-warp's ``allegro`` orders them);
- an *evaled* config dict adds ``passed_eval``, ``passed_simulation``, ``passed_penetration_threshold`` and
  ``penetration`` (B,) each.

dgn-warp writes a hand config dict, plus the evaled keys when the grasps were validated: ``passed_simulation`` is
its strict criterion (the object moved < 2 cm and turned < 15 deg in all 6 directions), ``penetration`` the
deepest penetration [m] validation measured, ``passed_penetration_threshold`` that depth <= 1 mm, and
``passed_eval`` both. It does not write ``grasp_orientations`` (the per-finger approach frames of a *grasp* config
dict), which it has no source for. Beyond those keys it stores ``joint_names`` (J,), ``scale`` (B,) and every
per-grasp field that the qpos layout of :mod:`dgn_warp.reference_format` carries, under the same keys, so a round
trip keeps every number; readers ignore keys they do not use. A file without ``joint_names`` (Get a Grip's own)
is read in the given hand's joint order.
"""

from __future__ import annotations

import numpy as np

from dgn_warp.errors import InputError

__all__ = ["CONFIG_DICT_KEYS", "is_config_dict", "to_config_dict", "config_dict_entries"]

CONFIG_DICT_KEYS = ("trans", "rot", "joint_angles")  # a hand config dict's own keys
PENETRATION_THRESHOLD = 0.001  # [m] passed_penetration_threshold (validation's own penetration limit)


def is_config_dict(obj) -> bool:
    return isinstance(obj, dict) and all(k in obj for k in CONFIG_DICT_KEYS)


def to_config_dict(grasps, scale: float) -> dict:
    """The config dict of every grasp of a GraspSet (object scale ``scale`` [m])."""
    from dgn_warp.hands.kinematics import wxyz_to_matrix
    from dgn_warp.grasp_file_fields import EXTRA_FIELDS, field_values

    n = len(grasps)
    out = {
        "trans": np.asarray(grasps.root_position, dtype=np.float64).reshape(n, 3),
        "rot": wxyz_to_matrix(grasps.root_orientation).reshape(n, 3, 3),
        "joint_angles": np.asarray(grasps.joint_positions, dtype=np.float64).reshape(n, -1),
        "joint_names": np.array(grasps.joint_names),
        "scale": np.full(n, float(scale)),
    }
    validated = np.isfinite(grasps.object_displacement)
    if validated.any():
        pen = np.asarray(grasps.max_penetration, dtype=np.float64)
        passed_sim = np.asarray(grasps.sim_success_strict, dtype=bool) & validated
        passed_pen = np.nan_to_num(pen, nan=np.inf) <= PENETRATION_THRESHOLD
        out.update(passed_simulation=passed_sim.astype(np.float64), penetration=pen,
                   passed_penetration_threshold=passed_pen.astype(np.float64),
                   passed_eval=(passed_sim & passed_pen).astype(np.float64))
    for key, field, kind in EXTRA_FIELDS:
        out[key] = np.asarray(field_values(grasps, field)).astype(bool if kind is bool else np.float64)
    out["direction_outcome"] = np.asarray(grasps.direction_outcome, dtype=np.int64)
    return out


def config_dict_entries(d: dict, joint_names, *, what: str) -> list[dict]:
    """A config dict as the reference's list of ``{"scale", "qpos", ...}`` entries (see
    :func:`dgn_warp.reference_format.from_reference`), its joint angles named by the file's ``joint_names`` or, in
    a file without them, by ``joint_names`` (the hand's order)."""
    from dgn_warp.grasp_file_fields import EXTRA_FIELDS, ROTATION_KEYS, TRANSLATION_KEYS, matrix_to_euler_sxyz

    try:
        trans = np.asarray(d["trans"], dtype=np.float64)
        rot = np.asarray(d["rot"], dtype=np.float64)
        q = np.asarray(d["joint_angles"], dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise InputError(what, f"its trans, rot or joint_angles is not numeric ({e})") from None
    n = len(trans)
    if trans.shape != (n, 3) or rot.shape != (n, 3, 3) or q.ndim != 2 or len(q) != n:
        raise InputError(what, f"config dict shapes trans {trans.shape}, rot {rot.shape}, joint_angles {q.shape} "
                               "are not (B, 3), (B, 3, 3), (B, J)")
    names = [str(x) for x in d["joint_names"]] if "joint_names" in d else list(joint_names)
    if q.shape[1] != len(names):
        raise InputError(what, f"its joint_angles have {q.shape[1]} joints, the hand has {len(names)}")
    euler = matrix_to_euler_sxyz(rot)
    scale = np.asarray(d.get("scale", np.full(n, np.nan)), dtype=np.float64).reshape(-1)
    entries = []
    for i in range(n):
        qpos = dict(zip(TRANSLATION_KEYS, trans[i].tolist()))
        qpos.update(zip(ROTATION_KEYS, euler[i].tolist()))
        qpos.update(zip(names, q[i].tolist()))
        e = {"scale": float(scale[i]) if len(scale) == n else float("nan"), "qpos": qpos}
        for key, _, kind in EXTRA_FIELDS:
            if key in d:
                e[key] = kind(np.asarray(d[key]).reshape(-1)[i])
        if "sim_success_strict" not in d and "passed_simulation" in d:  # Get a Grip's own evaled files
            e["sim_success_strict"] = bool(np.asarray(d["passed_simulation"]).reshape(-1)[i] > 0.5)
        if "max_penetration" not in d and "penetration" in d:
            e["max_penetration"] = float(np.asarray(d["penetration"]).reshape(-1)[i])
        if "direction_outcome" in d:
            e["direction_outcome"] = np.asarray(d["direction_outcome"])[i].tolist()
        entries.append(e)
    return entries
