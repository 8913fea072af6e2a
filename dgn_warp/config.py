"""Synthesis configuration: one frozen dataclass composed of each stage's own config."""

from __future__ import annotations

import dataclasses

from dgn_warp.annealing import AnnealingConfig
from dgn_warp.energy import EnergyWeights
from dgn_warp.filter import FilterConfig
from dgn_warp.initialization import InitConfig


@dataclasses.dataclass(frozen=True, kw_only=True)
class SynthesisConfig:
    """Everything ``synthesize`` needs besides the hand and the object."""

    num_grasps: int = 64  # grasps to synthesize
    batch_size: int | None = None  # grasps optimized together; None: all at once (split to fit GPU memory)
    seed: int = 0
    object_points: int = 2000  # object surface samples for E_pen (the reference's count)
    annealing: AnnealingConfig = AnnealingConfig()
    init: InitConfig = InitConfig()
    weights: EnergyWeights = EnergyWeights()
    filter: FilterConfig = FilterConfig()
    progress_interval: int = 25  # steps between progress-bar refreshes (each synchronizes the device); CUDA: >= 250

    def replace(self, **changes) -> "SynthesisConfig":
        return dataclasses.replace(self, **changes)
