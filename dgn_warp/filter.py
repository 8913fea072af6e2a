"""The filter: which synthesized grasps are kept for validation.

A grasp passes when its geometric quantities are within :class:`FilterConfig` and every energy term with a
threshold (``filter_max`` of :mod:`dgn_warp.energy_terms`) is at or below it, and, with
``FilterConfig.closure_friction`` set, when the contacts of all the links touching the object are in force closure
at that friction (:func:`dgn_warp.contacts.selected_q1` > 0; off by default, as the reference).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from dgn_warp.energy_terms import DEFAULT_TERMS, EnergyTerm
from dgn_warp.field_ranges import POSITIVE_OR_NONE, check_fields, checked

CLOSURE = "closure"  # the closure test's name among filter_terms()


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
    # [1] friction coefficient of the closure test, None: off (the reference's filter). With it set, a grasp that
    # passes every other test also needs the contacts of all its links within 1 mm of the object (the links
    # validation squeezes, not only the n sampled contacts) to be in force closure with this friction: Ferrari-Canny
    # Q1 > 0 (GraspSet.closure_q1). The sampled contacts' E_fc does not tell held from lost grasps; this Q1 does
    # (at 0.5, over seven ShadowHand shapes: 76 of 117 kept, 43 of the 46 that hold; benchmarks/RESULTS.md, "Which
    # kept grasps hold: the closure test"). It costs 20-50 ms per tested grasp on the host (benchmarks/q1_cost.py).
    closure_friction: float | None = checked(None, POSITIVE_OR_NONE)

    def __post_init__(self):
        check_fields(self)  # the fields declared with a range (dgn_warp.field_ranges)


def filter_terms(terms: tuple[EnergyTerm, ...] = DEFAULT_TERMS) -> tuple[str, ...]:
    """The filter's terms, in the order reports list them: the two geometric ones, the energy terms that have a
    threshold, then the closure test (counted only where it ran)."""
    return ("contact distance", "penetration", *(t.name for t in terms if t.filter_max is not None), CLOSURE)


def filter_term_failures(terms: dict[str, np.ndarray], contact_distance_max: np.ndarray, penetration: np.ndarray,
                         config: FilterConfig = FilterConfig(),
                         energy_terms: tuple[EnergyTerm, ...] = DEFAULT_TERMS,
                         closure: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Which term stops each grasp passing the filter: name in :func:`filter_terms` (plus ``"not evaluated"``: NaN
    E_fc, a grasp whose energies were never computed) -> (N,) bool, True where that term is over its threshold.

    ``terms`` maps energy term names to (N,) values, the distances are (N,) [m]. A grasp can fail several terms. A
    NaN value fails its own term (a NaN compares False), so a grasp passes the filter exactly when no entry is
    True. ``closure`` is ``GraspSet.closure_q1``: the closure test fails where it ran (finite) and found Q1 = 0;
    it runs only on grasps that pass every other test, so they fail it alone. Its entry is there only when it ran.
    """
    cd = np.asarray(contact_distance_max, dtype=np.float64)
    pen = np.asarray(penetration, dtype=np.float64)
    out = {"not evaluated": ~np.isfinite(np.asarray(terms["E_fc"], dtype=np.float64)),
           "contact distance": ~(cd <= config.max_contact_distance),
           "penetration": ~(pen <= config.max_penetration)}
    for t in energy_terms:
        if t.filter_max is not None:
            out[t.name] = ~(np.asarray(terms[t.name], dtype=np.float64) <= t.filter_max)
    q = None if closure is None else np.asarray(closure, dtype=np.float64)
    if q is not None and np.isfinite(q).any():  # the closure test ran: an entry only then
        out[CLOSURE] = np.isfinite(q) & ~(q > 0)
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
