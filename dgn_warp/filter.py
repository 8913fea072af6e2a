"""The filter: which synthesized grasps are kept for validation.

A grasp passes when its geometric quantities are within :class:`FilterConfig` and every energy term with a
threshold (``filter_max`` of :mod:`dgn_warp.energy_terms`) is at or below it.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from dgn_warp.energy_terms import DEFAULT_TERMS, EnergyTerm


@dataclasses.dataclass(frozen=True, kw_only=True)
class FilterConfig:
    """The geometric thresholds, in metres so they mean the same on every object scale (the energy terms'
    thresholds are the terms' own ``filter_max``)."""

    # [m] largest |signed distance| of the n contacts to the surface. Validation squeezes only links within 1 mm of
    # the object; grasps whose contacts sit 2-5 mm off pass strict validation far less often (measured: about 40%
    # against 65-75% under 1 mm on the mug), so the filter keeps contacts within 2 mm.
    max_contact_distance: float = 0.002
    # [m] deepest object point in the hand, or hand sphere in the object (GraspEnergy.penetration_depth): the
    # validation's own 1 mm limit, so the filter does not pass grasps that physics would fail for penetration alone
    max_penetration: float = 0.001
    # also measure the depth of the hand's collision-surface samples (3 mm apart) in the object, which see a rim or
    # edge pressed into a flat link between the object's points (2000 on the mug, ~7 mm apart). Off: the
    # reference's measure (object points in the hand). On it keeps the ShadowHand's grasps but rejects most of the
    # other hands' kept grasps, which reach 1-3 mm into the object by their primitives (benchmarks/RESULTS.md).
    hand_surface_samples: bool = False


def filter_terms(terms: tuple[EnergyTerm, ...] = DEFAULT_TERMS) -> tuple[str, ...]:
    """The filter's terms, in the order reports list them: the two geometric ones, then the energy terms that have
    a threshold."""
    return ("contact distance", "penetration", *(t.name for t in terms if t.filter_max is not None))



def filter_term_failures(terms: dict[str, np.ndarray], contact_distance_max: np.ndarray, penetration: np.ndarray,
                         config: FilterConfig = FilterConfig(),
                         energy_terms: tuple[EnergyTerm, ...] = DEFAULT_TERMS) -> dict[str, np.ndarray]:
    """Which term stops each grasp passing the filter: name in :func:`filter_terms` (plus ``"not evaluated"``: NaN
    E_fc, a grasp whose energies were never computed) -> (N,) bool, True where that term is over its threshold.

    ``terms`` maps energy term names to (N,) values, the distances are (N,) [m]. A grasp can fail several terms. A
    NaN value fails its own term (a NaN compares False), so a grasp passes the filter exactly when no entry is
    True.
    """
    cd = np.asarray(contact_distance_max, dtype=np.float64)
    pen = np.asarray(penetration, dtype=np.float64)
    out = {"not evaluated": ~np.isfinite(np.asarray(terms["E_fc"], dtype=np.float64)),
           "contact distance": ~(cd <= config.max_contact_distance),
           "penetration": ~(pen <= config.max_penetration)}
    for t in energy_terms:
        if t.filter_max is not None:
            out[t.name] = ~(np.asarray(terms[t.name], dtype=np.float64) <= t.filter_max)
    return out


def passes_filter(terms: dict[str, np.ndarray], contact_distance_max: np.ndarray, penetration: np.ndarray,
                  config: FilterConfig = FilterConfig(),
                  energy_terms: tuple[EnergyTerm, ...] = DEFAULT_TERMS) -> np.ndarray:
    """(N,) bool, the grasps that fail none of :func:`filter_term_failures`' entries."""
    ok = np.isfinite(terms["E_fc"])
    ok &= contact_distance_max <= config.max_contact_distance
    ok &= penetration <= config.max_penetration
    for t in energy_terms:
        if t.filter_max is not None:
            ok &= terms[t.name] <= t.filter_max
    return ok
