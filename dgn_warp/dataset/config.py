"""What a dataset run computes (DatasetConfig), how it runs (RunnerConfig), and its unit of work (Job).

Standard library only (with dgn_warp.field_ranges, itself standard library only), so the CLI's parser can read the
default scales cheaply.
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import os

from dgn_warp.energy_terms import DEFAULT_FC_FRICTION
from dgn_warp.field_ranges import POSITIVE_OR_NONE, check_fields, checked

DEXGRASPNET_SCALES = (0.06, 0.08, 0.1, 0.12, 0.15)  # [m] the reference dataset's object scales


def scales_for_hand(object_scale: float) -> tuple[float, ...]:
    """[m] DexGraspNet's scales, chosen for the ShadowHand (middle 0.1 m), resized to a hand whose
    ``HandModel.object_scale`` is ``object_scale`` [m]: the default of ``dgn-warp dataset --scales``."""
    return tuple(round(s * object_scale / DEXGRASPNET_SCALES[2], 4) for s in DEXGRASPNET_SCALES)


class JobStatus(str, enum.Enum):
    DONE = "done"  # stage written
    FAILED = "failed"  # the input is at fault (a broken mesh): recorded, and not retried
    ERROR = "error"  # anything else went wrong: recorded, and retried by the next run


@dataclasses.dataclass(frozen=True, kw_only=True)
class DatasetConfig:
    """What every job computes. Two runs into one folder must agree on all of it (see :meth:`settings`)."""

    # [m] object radius after normalization; None: sized for the hand, scales_for_hand(its object_scale) (for the
    # ShadowHand DexGraspNet's own)
    scales: tuple[float, ...] | None = None
    grasps: int = 64  # grasps per (object, scale)
    steps: int = 6000  # optimizer steps (the reference's 6000)
    seed: int = 0
    batch_size: int | None = None  # grasps optimized together; None: all of a job at once. Results do not change.
    validate: bool = False  # simulate the filter-passing grasps in Newton and store the results
    hand: str = "shadow"  # a built-in hand name or a hand spec .json
    # the filter's closure test (FilterConfig.closure_friction): keep a grasp only if the contacts of every link
    # touching the object have Q1 > 0 at this friction coefficient; None: off, the reference's filter
    closure_friction: float | None = checked(None, POSITIVE_OR_NONE)
    # E_fc's gravity-load form (ForceClosure.friction): the friction coefficient of the contacts' cones; None: off,
    # the reference's E_fc
    fc_friction: float | None = checked(DEFAULT_FC_FRICTION, POSITIVE_OR_NONE)

    def __post_init__(self):
        check_fields(self)

    def object_scales(self) -> tuple[float, ...]:
        """[m] the scales the jobs run at: ``scales``, or when None the hand's (a bad ``hand`` is its InputError).
        The hand is loaded as the jobs load it (``load_hand(hand)``, cached), so planning reads it once."""
        if self.scales is not None:
            return tuple(self.scales)
        from dgn_warp.hands import load_hand

        return scales_for_hand(load_hand(self.hand).object_scale)

    def settings(self) -> dict:
        """The settings a job's result depends on, as recorded in its record (the batch size is not one)."""
        from dgn_warp import __version__

        hand, spec_hash = self.hand, None
        if hand.endswith(".json") and os.path.isfile(hand):  # a spec file: its content decides the hand
            with open(hand, "rb") as f:
                hand, spec_hash = os.path.abspath(hand), hashlib.sha256(f.read()).hexdigest()
        settings = {"grasps": self.grasps, "steps": self.steps, "seed": self.seed, "validate": self.validate,
                    "hand": hand, "hand_sha256": spec_hash, "dgn_warp_version": __version__}
        if self.closure_friction is not None:  # recorded only when on, so datasets made without it still resume
            settings["closure_friction"] = self.closure_friction
        if self.fc_friction is not None:  # likewise (datasets made before it was the default had it off)
            settings["fc_friction"] = self.fc_friction
        return settings


@dataclasses.dataclass(frozen=True, kw_only=True)
class RunnerConfig:
    """How the jobs are run. None of this changes the results."""

    workers: int = 1  # worker processes (ignored with Ray, which places tasks itself)
    device: str = "cpu"  # cpu, cuda (one worker per visible GPU, round robin) or cuda:N
    ray_address: str | None = None  # None: the local process pool; "local", "auto" or a cluster address
    progress: bool = True
    retry_failed: bool = False  # redo jobs recorded as FAILED too (ERROR jobs are always redone)


@dataclasses.dataclass(frozen=True, kw_only=True)
class Job:
    object_code: str  # the mesh file's name without extension (keys its random streams)
    mesh: str  # absolute mesh path, or a built-in object name
    scale: float  # [m]

    @property
    def id(self) -> str:
        return f"{self.object_code}_scale{self.scale:g}"

    @property
    def stage_path(self) -> str:
        """Relative to the dataset folder."""
        return f"stages/{self.object_code}/{self.id}.usda"

    @property
    def record_path(self) -> str:
        return f"jobs/{self.id}.json"
