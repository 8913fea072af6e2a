"""Synthesis configuration: one frozen dataclass composed of each stage's own config."""

from __future__ import annotations

import dataclasses

from dgn_warp.annealing import AnnealingConfig
from dgn_warp.energy_terms import DEFAULT_FC_FRICTION, DEFAULT_TERMS, EnergyTerm, check_terms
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
    # the energy's terms with their weights and filter thresholds, in the order of the weighted sum
    # (dgn_warp.energy_terms); e.g. (ForceClosure(), ContactDistance(), Penetration(weight=50.0), ...)
    terms: tuple[EnergyTerm, ...] = DEFAULT_TERMS
    filter: FilterConfig = FilterConfig()  # the geometric filter thresholds (the energy's are the terms')
    progress_interval: int = 25  # steps between progress-bar refreshes (each synchronizes the device); CUDA: >= 250

    def __post_init__(self):
        object.__setattr__(self, "terms", check_terms(self.terms))

    @classmethod
    def from_settings(cls, *, num_grasps: int, steps: int, seed: int, batch_size: int | None = None,
                      closure_friction: float | None = None,
                      fc_friction: float | None = DEFAULT_FC_FRICTION) -> "SynthesisConfig":
        """The config of ``dgn-warp synth``'s settings, built here for synth and for every ``dgn-warp dataset``
        job alike, so that a job's grasps are exactly synth's: ``closure_friction`` is
        FilterConfig.closure_friction, ``fc_friction`` E_fc's ForceClosure.friction (None: the gravity form off,
        the reference's E_fc)."""
        config = cls(num_grasps=num_grasps, batch_size=batch_size, seed=seed, annealing=AnnealingConfig(steps=steps),
                     filter=FilterConfig(closure_friction=closure_friction))
        return config.with_term("E_fc", friction=fc_friction)

    def replace(self, **changes) -> "SynthesisConfig":
        return dataclasses.replace(self, **changes)

    def with_term(self, name: str, **changes) -> "SynthesisConfig":
        """This config with the fields ``changes`` of its energy term ``name`` replaced, e.g.
        ``with_term("E_fc", friction=0.5)``; ValueError for a name it has not (or a term's own check)."""
        if name not in {t.name for t in self.terms}:
            raise ValueError(f"no energy term {name!r}; the terms are {', '.join(t.name for t in self.terms)}")
        return self.replace(terms=tuple(dataclasses.replace(t, **changes) if t.name == name else t
                                        for t in self.terms))
