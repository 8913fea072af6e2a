"""The settings and the result row of ``dgn-warp hand check`` (:mod:`dgn_warp.hands.check`, with the FK check in
:mod:`dgn_warp.hands.check_fk`), in a module of their own so both checkers import them without importing each other."""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True, kw_only=True)
class CheckConfig:
    fk_poses: int = 16  # random joint vectors compared with the reference
    fk_tolerance: float = 1e-6  # [m] for positions; the same number bounds rotation-matrix entries
    surface_tolerance: float = 1e-5  # [m] candidate distance from its primitive's surface (specs round to 1 um)
    normal_min_cos: float = 0.95  # stored normal vs the surface normal
    penetration_tolerance: float = 1e-3  # [m] allowed depth between primitives of non-adjacent links
    penetration_spacing: float = 1e-3  # [m] surface sample spacing of the penetration measurement
    seed: int = 0


@dataclasses.dataclass(frozen=True, kw_only=True)
class CheckResult:
    name: str
    passed: bool
    detail: str
