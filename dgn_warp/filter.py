"""The energy-threshold filter: which synthesized grasps are kept for validation."""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True, kw_only=True)
class FilterConfig:
    """A grasp passes when every quantity is at or below its threshold.

    max_contact_distance and max_penetration are geometric (metres) so they mean the same on every object
    scale; the energy thresholds are in the energy terms' own units.
    """

    # [m] largest |signed distance| of the n contacts to the surface. Validation squeezes only links within 1 mm of
    # the object; grasps whose contacts sit 2-5 mm off pass strict validation far less often (measured: about 40%
    # against 65-75% under 1 mm on the mug), so the filter keeps contacts within 2 mm.
    max_contact_distance: float = 0.002
    # [m] deepest object point in the hand, or hand sphere in the object: the validation's own 1 mm limit, so the
    # filter does not pass grasps that physics would fail for penetration alone
    max_penetration: float = 0.001
    # force-closure residual ||Gc||^2 (4 unit normals: 0 is perfect, 16 the worst). Measured on the mug and bottle:
    # grasps above 0.1 pass strict validation about half as often as those below 0.02.
    max_e_fc: float = 0.2
    max_e_spen: float = 0.005  # [m] summed self-penetration of the hand's spheres
    max_e_joints: float = 0.02  # [rad] summed joint-limit and tendon-coupling violation


def passes_filter(terms: dict[str, np.ndarray], contact_distance_max: np.ndarray, penetration: np.ndarray,
                  config: FilterConfig = FilterConfig()) -> np.ndarray:
    """(N,) bool. ``terms`` maps energy term names to (N,) arrays; distances are (N,) [m]."""
    ok = np.isfinite(terms["E_fc"])
    ok &= contact_distance_max <= config.max_contact_distance
    ok &= penetration <= config.max_penetration
    ok &= terms["E_fc"] <= config.max_e_fc
    ok &= terms["E_spen"] <= config.max_e_spen
    ok &= terms["E_joints"] <= config.max_e_joints
    return ok


# The filter's terms, in the order reports list them: (name, what is compared with which FilterConfig threshold).
FILTER_TERMS = ("contact distance", "penetration", "E_fc", "E_spen", "E_joints")


def filter_term_failures(terms: dict[str, np.ndarray], contact_distance_max: np.ndarray, penetration: np.ndarray,
                         config: FilterConfig = FilterConfig()) -> dict[str, np.ndarray]:
    """Which term stops each grasp passing the filter: name in ``FILTER_TERMS`` (plus ``"not evaluated"``: NaN
    E_fc, a grasp whose energies were never computed) -> (N,) bool, True where that term is over its threshold.

    A grasp can fail several terms. A NaN value fails its own term (as in :func:`passes_filter`, where a NaN
    compares False), so a grasp passes the filter exactly when no entry is True.
    """
    cd = np.asarray(contact_distance_max, dtype=np.float64)
    pen = np.asarray(penetration, dtype=np.float64)
    t = {k: np.asarray(terms[k], dtype=np.float64) for k in ("E_fc", "E_spen", "E_joints")}
    return {
        "not evaluated": ~np.isfinite(t["E_fc"]),
        "contact distance": ~(cd <= config.max_contact_distance),
        "penetration": ~(pen <= config.max_penetration),
        "E_fc": ~(t["E_fc"] <= config.max_e_fc),
        "E_spen": ~(t["E_spen"] <= config.max_e_spen),
        "E_joints": ~(t["E_joints"] <= config.max_e_joints),
    }
