"""Read and write DexGraspNet's own grasp files, so users can bring their existing data and take ours back.

The reference stores one ``.npy`` per object: an object array of dicts ``{"scale": float, "qpos": {...}}``. The
``qpos`` keys are ``WRJTx``, ``WRJTy``, ``WRJTz`` (palm translation [m]), ``WRJRx``, ``WRJRy``, ``WRJRz`` (palm
rotation as static-axis x-y-z Euler angles, "sxyz": R = Rz(z) Ry(y) Rx(x)) and the 22 joint names
(``robot0:FFJ3`` ...) in radians. Poses are in the frame of the object mesh normalized and scaled by ``scale``,
the same frame as a dgn-warp stage.

Beyond ``scale`` and ``qpos`` the reference's synthesis results carry ``energy`` and the unweighted terms ``E_fc``,
``E_dis``, ``E_pen``, ``E_spen``, ``E_joints`` under those keys; dgn-warp writes them too, plus every other per-grasp
field of a :class:`~dgn_warp.grasps.GraspSet` under its field name (``passed_filter``, ``sim_success``, ...), so a
stage -> ``.npy`` -> stage round trip keeps every number. Readers of the reference ignore keys they do not know.
What the file cannot hold is the object mesh (only its scale): converting back needs ``--object``. A file without
the extra keys (the reference's own) reads back with those fields NaN / False, i.e. "not computed".

Other hands use the same layout with their own joint names. For ``allegro`` this is the layout of the reference's
allegro branch (its ``grasp_generation/main.py`` saves ``qpos`` with ``WRJT*``, ``WRJR*`` and ``joint_0.0`` ...
``joint_15.0``, next to ``qpos_st``, the initial pose, which dgn-warp does not keep and so does not write): the
branch's ``allegro_hand_description_right.urdf`` has the same joints, origins, axes and limits as
example-robot-data's ``allegro_right_hand.urdf``, and its root ``base_link`` is our ``palm_link``, so the
branch's tools read the poses as they are. ``leap`` is not the LEAP hand of those tools: ghand's KAIZEN hand names
its joints ``id0`` ... ``id15``, with other limits and zero angles than the LEAP URDF's ``0`` ... ``15``, and no
mapping between them is known, so its files carry its own names. Get a Grip's own layout, one dict of batched
arrays, is :class:`ReferenceLayout` ``CONFIG_DICT`` (:mod:`dgn_warp.config_dict_format`).
"""

from __future__ import annotations

import enum

import numpy as np

from dgn_warp.errors import InputError
from dgn_warp.grasp_file_fields import (EXTRA_FIELDS, ROTATION_KEYS, TRANSLATION_KEYS, euler_sxyz_to_matrix, field_values,
                                       matrix_to_euler_sxyz)
from dgn_warp.grasps import DIRECTION_NOT_RUN, GraspSet
from dgn_warp.hands.kinematics import matrix_to_wxyz, wxyz_to_matrix
from dgn_warp.io_utils import atomic_path

class ReferenceLayout(str, enum.Enum):
    """The layouts of a grasp ``.npy`` that dgn-warp reads and writes."""

    DEXGRASPNET = "dexgraspnet"  # a list of {"scale", "qpos", ...} dicts (DexGraspNet, its allegro branch)
    CONFIG_DICT = "config-dict"  # one dict of batched arrays (Get a Grip; dgn_warp.config_dict_format)


def to_reference(grasps: GraspSet, scale: float) -> list[dict]:
    """The reference's list of ``{"scale", "qpos", "energy", "E_fc", ...}`` dicts for every grasp."""
    R = wxyz_to_matrix(grasps.root_orientation).reshape(-1, 3, 3)
    eul = matrix_to_euler_sxyz(R)
    columns = [(key, np.asarray(field_values(grasps, field)), kind) for key, field, kind in EXTRA_FIELDS]
    out = []
    for i in range(len(grasps)):
        qpos = {k: float(v) for k, v in zip(TRANSLATION_KEYS, grasps.root_position[i])}
        qpos.update({k: float(v) for k, v in zip(ROTATION_KEYS, eul[i])})
        qpos.update({n: float(v) for n, v in zip(grasps.joint_names, grasps.joint_positions[i])})
        entry = {"scale": float(scale), "qpos": qpos}
        entry.update({key: kind(values[i]) for key, values, kind in columns})
        entry["direction_outcome"] = [int(v) for v in grasps.direction_outcome[i]]  # 6 per-direction results
        out.append(entry)
    return out


def from_reference(entries, hand, *, what: str = "grasps") -> tuple[GraspSet, np.ndarray]:
    """A GraspSet and the per-grasp scales (N,) from the reference's dicts. Fields an entry lacks are NaN / False
    (not computed); :func:`absent_fields` says which keys were missing."""
    entries = list(entries)
    n = len(entries)
    names = list(hand.joint_names)
    pos = np.zeros((n, 3))
    eul = np.zeros((n, 3))
    joints = np.zeros((n, len(names)))
    scales = np.zeros(n)
    extra = {key: np.full(n, False if kind is bool else np.nan) for key, _, kind in EXTRA_FIELDS}
    outcome = np.full((n, 6), DIRECTION_NOT_RUN, np.int8)
    for i, e in enumerate(entries):
        try:
            qpos = e["qpos"]
            scales[i] = float(e.get("scale", np.nan))
            pos[i] = [qpos[k] for k in TRANSLATION_KEYS]
            eul[i] = [qpos[k] for k in ROTATION_KEYS]
            joints[i] = [qpos[k] for k in names]
            for key, _, kind in EXTRA_FIELDS:
                if key in e:
                    extra[key][i] = kind(e[key])
            if "direction_outcome" in e:
                row = np.asarray(e["direction_outcome"], dtype=np.int64).reshape(6)
                if not np.all((row >= -1) & (row <= 3)):
                    raise ValueError("direction_outcome")
                outcome[i] = row
        except (KeyError, TypeError, ValueError, AttributeError) as err:
            raise InputError(what, f"entry {i} is not a DexGraspNet grasp (missing or bad {err})") from None
    if not (np.isfinite(pos).all() and np.isfinite(eul).all() and np.isfinite(joints).all()):
        raise InputError(what, "grasps hold NaN or infinite values")
    values = {field: extra[key].astype(bool if kind is bool else np.float32) for key, field, kind in EXTRA_FIELDS}
    g = GraspSet(hand=hand.name, joint_names=tuple(names), root_position=pos.astype(np.float32),
                 root_orientation=matrix_to_wxyz(euler_sxyz_to_matrix(eul)).astype(np.float32),
                 joint_positions=joints.astype(np.float32), direction_outcome=outcome,
                 terms={f[len("terms."):]: values.pop(f) for f in list(values) if f.startswith("terms.")}, **values)
    return g, scales


def absent_fields(entries) -> list[str]:
    """The EXTRA_FIELDS keys that no entry carries (the reference's own files lack all but the energies)."""
    entries = list(entries)
    return [key for key, _, _ in EXTRA_FIELDS if not any(isinstance(e, dict) and key in e for e in entries)]


def save_reference(path: str, grasps: GraspSet, scale: float,
                   layout: ReferenceLayout = ReferenceLayout.DEXGRASPNET) -> str:
    """Write the grasps as a ``.npy`` in ``layout``, atomically: the reference's object array of dicts, or Get a
    Grip's config dict (:mod:`dgn_warp.config_dict_format`)."""
    if not str(path).lower().endswith(".npy"):
        raise InputError(path, "DexGraspNet files end in .npy")
    if ReferenceLayout(layout) is ReferenceLayout.CONFIG_DICT:
        from dgn_warp.config_dict_format import to_config_dict

        data = np.array(to_config_dict(grasps, scale), dtype=object)
    else:
        data = np.array(to_reference(grasps, scale), dtype=object)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            np.save(f, data, allow_pickle=True)
    return path


def read_reference_entries(path: str, joint_names=None) -> list:
    """The entries of a reference ``.npy`` (a list of dicts), or InputError naming the file. A config dict
    (Get a Grip's layout) is turned into entries; ``joint_names`` (the hand's) name its joint angles when the file
    does not."""
    import os

    from dgn_warp.config_dict_format import config_dict_entries, is_config_dict

    if not os.path.isfile(path):
        raise InputError(path, "file not found" if not os.path.isdir(path) else "is a directory, not a .npy file")
    if os.path.getsize(path) == 0:
        raise InputError(path, "empty file (0 bytes), not a .npy file")
    try:
        data = np.load(path, allow_pickle=True)
    except Exception as e:  # numpy raises several types for non-npy input
        raise InputError(path, f"not a .npy file, or a truncated one ({type(e).__name__})") from None
    if not isinstance(data, np.ndarray):
        raise InputError(path, "holds several arrays (an .npz?), not DexGraspNet grasps")
    entries = data.tolist() if data.ndim else [data.item()]
    if not isinstance(entries, list):
        entries = [entries]
    if len(entries) == 1 and is_config_dict(entries[0]):
        if joint_names is None and "joint_names" not in entries[0]:
            raise InputError(path, "a config dict without joint_names needs the hand to name its joint angles")
        entries = config_dict_entries(entries[0], joint_names, what=path)
    if len(entries) == 0:
        raise InputError(path, "holds no grasps (an empty array)")
    return entries


def load_reference(path: str, hand) -> tuple[GraspSet, np.ndarray]:
    """Read a reference ``.npy``; returns the grasps and their scales (N,)."""
    return from_reference(read_reference_entries(path, hand.joint_names), hand, what=path)
