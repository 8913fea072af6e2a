"""The schema of a grasp stage, which the writer and the reader share (the checker through the reader): the
per-grasp array table, the file formats a stage path may have, and how a stage file is opened (the contract is
``stages/FORMAT.md``).

``pxr`` is imported only inside the functions, so importing this module stays cheap.
"""

from __future__ import annotations

import os

import numpy as np

from dgn_warp.errors import InputError
from dgn_warp.energy_terms import ENERGY_TERMS
from dgn_warp.grasps import GraspSet

FORMAT_VERSION = 1

# Per-grasp arrays on /World/Grasps: (USD attribute, GraspSet field or "terms.<name>", USD type, numpy dtype,
# values per grasp (0 = one scalar, -1 = J joints, k > 0: k values; flat scalar types hold them row-major)).
# Reader, writer and checker all walk this one table.
GRASP_ARRAYS = (
    ("dgn:rootPosition", "root_position", "point3f[]", np.float32, 3),
    ("dgn:rootOrientation", "root_orientation", "quatf[]", np.float32, 4),
    ("dgn:jointPositions", "joint_positions", "float[]", np.float32, -1),
    ("dgn:energy", "energy", "float[]", np.float32, 0),
    *((f"dgn:{t}", f"terms.{t}", "float[]", np.float32, 0) for t in ENERGY_TERMS),
    ("dgn:passedFilter", "passed_filter", "bool[]", np.bool_, 0),
    ("dgn:simSuccess", "sim_success", "bool[]", np.bool_, 0),
    ("dgn:simSuccessStrict", "sim_success_strict", "bool[]", np.bool_, 0),
    ("dgn:objectDisplacement", "object_displacement", "float[]", np.float32, 0),
    ("dgn:objectRotation", "object_rotation", "float[]", np.float32, 0),
    ("dgn:maxPenetration", "max_penetration", "float[]", np.float32, 0),
    ("dgn:q1", "q1", "float[]", np.float32, 0),
    ("dgn:contactDistanceMax", "contact_distance_max", "float[]", np.float32, 0),
    ("dgn:directionOutcome", "direction_outcome", "int[]", np.int8, 6),
    ("dgn:closureQ1", "closure_q1", "float[]", np.float32, 0),
)

# Attributes a reader accepts as absent (stages written before they existed); the GraspSet default stands in.
OPTIONAL_ARRAYS = frozenset({"dgn:directionOutcome", "dgn:closureQ1"})
# USD array types stored flat (one scalar per value): k values per grasp are k consecutive entries.
FLAT_TYPES = frozenset({"float[]", "int[]", "bool[]"})

# What validation/evaluation computes; write_validation rewrites exactly these. contact_distance_max is left alone:
# synthesis computes it, and a GraspSet rebuilt for validation may not carry it.
VALIDATION_FIELDS = ("sim_success", "sim_success_strict", "object_displacement", "object_rotation",
                     "max_penetration", "q1", "direction_outcome")

_FORMATS = {".usda": "usda", ".usdc": "usdc", ".usd": "usdc"}  # a new .usd is written as crate


def stage_format(path: str) -> str:
    """The USD file format ("usda" or "usdc") a stage path implies; InputError for other extensions."""
    ext = os.path.splitext(str(path))[1].lower()
    if ext not in _FORMATS:
        raise InputError(path, "a grasp stage must end in .usda (text), .usdc or .usd (binary crate)")
    return _FORMATS[ext]


def get_field(grasps: GraspSet, field: str) -> np.ndarray:
    if field.startswith("terms."):
        return grasps.terms[field[len("terms."):]]
    return getattr(grasps, field)


def tf_reason(e: Exception) -> str:
    """The human part of a Tf.ErrorException (its text is a multi-line C++ diagnostic ending in 'reason')."""
    text = str(e).strip()
    last = text.rstrip("'").rsplit(" : '", 1)
    return " ".join((last[-1] if len(last) == 2 else text).split())


def open_stage(path: str):
    """(stage, None) or (None, reason). The stage is built on a private copy of the file's layer, so a layer another
    stage of this process holds (possibly stale after an atomic rename) is never reused."""
    from pxr import Sdf, Tf, Usd

    if not os.path.isfile(path):
        return None, "no such file"
    try:
        layer = Sdf.Layer.OpenAsAnonymous(path)
    except Tf.ErrorException as e:
        return None, f"not a USD stage ({tf_reason(e)})"
    if layer is None:
        return None, "not a USD stage"
    return Usd.Stage.Open(layer), None
