"""The grasp set: every per-grasp quantity dgn-warp produces, as host arrays with the grasp as leading dimension.

This is what synthesis returns, what the USD stage stores under ``/World/Grasps`` and what reading a stage gives
back. Validation and evaluation fill the ``sim_*`` fields, ``max_penetration`` and ``q1``; fields not yet
computed hold NaN (numbers) or False (flags).
"""

from __future__ import annotations

import dataclasses

import numpy as np

# ``GraspSet.direction_outcome``: per grasp and test direction (+x, -x, +y, -y, +z, -z of the object frame), -1 when
# that run was not simulated (or not recorded: stages written before the field existed), else a bit set of
DIRECTION_NOT_RUN = -1
DIRECTION_TOUCHING = 1  # the object still touched the hand at the end (the paper criterion, in this direction)
DIRECTION_STEADY = 2  # it moved and turned less than the protocol's thresholds (the strict criterion, here)


@dataclasses.dataclass(kw_only=True)
class GraspSet:
    """N grasps of one hand on one object. Shapes and units per field; the object frame is the world frame."""

    hand: str  # hand name, e.g. "shadow"
    joint_names: tuple[str, ...]  # (J,)
    root_position: np.ndarray  # (N, 3) float32 [m], palm position
    root_orientation: np.ndarray  # (N, 4) float32, palm orientation quaternion, real part first (w, x, y, z)
    joint_positions: np.ndarray  # (N, J) float32 [rad]
    energy: np.ndarray  # (N,) float32, weighted total energy
    terms: dict[str, np.ndarray]  # name in dgn_warp.energy_terms.ENERGY_TERMS -> (N,) float32, unweighted
    passed_filter: np.ndarray  # (N,) bool
    sim_success: np.ndarray | None = None  # (N,) bool, the paper's criterion
    sim_success_strict: np.ndarray | None = None  # (N,) bool
    object_displacement: np.ndarray | None = None  # (N,) float32 [m], worst of the 6 gravity directions
    object_rotation: np.ndarray | None = None  # (N,) float32 [deg], worst of the 6
    max_penetration: np.ndarray | None = None  # (N,) float32 [m]
    q1: np.ndarray | None = None  # (N,) float32, Ferrari-Canny epsilon
    contact_distance_max: np.ndarray | None = None  # (N,) float32 [m], max |d| of the final contact points
    direction_outcome: np.ndarray | None = None  # (N, 6) int8, per test direction: DIRECTION_* bits, -1 not run
    # (N,) float32, the filter's closure test (FilterConfig.closure_friction): Q1 of the contacts of the links
    # touching the object, at that friction; NaN where it was not computed (test off, or another test failed first)
    closure_q1: np.ndarray | None = None

    def __post_init__(self):
        n = len(self.root_position)
        for name in ("sim_success", "sim_success_strict"):
            if getattr(self, name) is None:
                setattr(self, name, np.zeros(n, dtype=bool))
        for name in ("object_displacement", "object_rotation", "max_penetration", "q1", "contact_distance_max",
                     "closure_q1"):
            if getattr(self, name) is None:
                setattr(self, name, np.full(n, np.nan, dtype=np.float32))
        if self.direction_outcome is None:
            self.direction_outcome = np.full((n, 6), DIRECTION_NOT_RUN, dtype=np.int8)

    def __len__(self) -> int:
        return len(self.root_position)

    def subset(self, mask_or_index) -> "GraspSet":
        """A new GraspSet with the grasps selected by a boolean mask or an index array."""
        sel = np.asarray(mask_or_index)
        out = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name == "terms":
                out[f.name] = {k: a[sel] for k, a in v.items()}
            elif isinstance(v, np.ndarray):
                out[f.name] = v[sel]
            else:
                out[f.name] = v
        return GraspSet(**out)

    @classmethod
    def concatenate(cls, sets: "list[GraspSet]") -> "GraspSet":
        """One GraspSet holding the grasps of ``sets`` (same hand) in order."""
        if len(sets) == 1:
            return sets[0]
        out = {}
        for f in dataclasses.fields(cls):
            v = getattr(sets[0], f.name)
            if f.name == "terms":
                out[f.name] = {k: np.concatenate([s.terms[k] for s in sets]) for k in v}
            elif isinstance(v, np.ndarray):
                out[f.name] = np.concatenate([getattr(s, f.name) for s in sets])
            else:
                out[f.name] = v
        return cls(**out)
