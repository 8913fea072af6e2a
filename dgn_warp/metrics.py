"""Grasp quality metrics: the Ferrari-Canny epsilon (Q1), joint-angle entropy (diversity), the evaluation table and
the confidence interval of a success rate.

Q1 works on contacts already extracted from a grasp (see :mod:`dgn_warp.contacts`); the table reads the per-grasp
fields a :class:`~dgn_warp.grasps.GraspSet` carries after validation and evaluation.

Wrench construction used by :func:`q1_epsilon` (all in the object frame, whose origin is the object centre):

- each contact i has a point p_i [m] and an inward unit normal n_i (the direction of the force the hand applies);
- its Coulomb cone of half-angle atan(mu) is linearized by ``num_edges`` unit forces
  f_ik = normalize(n_i + mu (cos θ_k t1_i + sin θ_k t2_i)), θ_k = 2πk / num_edges, with the tangent basis
  t1 = normalize(n × a), t2 = n × t1, where a is the coordinate axis least aligned with n (first such axis on ties);
- the wrench of an edge is w_ik = (f_ik, (p_i × f_ik) / L): torques divided by a length L [m] so that force and
  torque parts are both dimensionless and comparable. Default L = max_i ‖p_i‖, the radius of the contact set about
  the object centre (a stand-in for the object radius, which this function does not see);
- Q1 is the radius of the largest origin-centred 6D ball inside the convex hull of all w_ik (0 if the origin is not
  strictly inside). Unit edge forces mean Q1 is the worst-case resisted wrench per unit of total contact force.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from statistics import NormalDist

import numpy as np
from scipy.spatial import ConvexHull, QhullError

__all__ = ["friction_cone_wrenches", "q1_epsilon", "joint_entropy", "success_interval", "format_rate",
           "QualityTable", "quality_row", "quality_table", "format_table", "TABLE_COLUMNS", "FailureBreakdown",
           "failure_breakdown", "format_breakdown"]

# The evaluation table: row label ("all", "validated") -> column key (see TABLE_COLUMNS) -> value, NaN = not computed.
QualityTable = dict[str, dict[str, float]]


def _tangent_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit tangents (K, 3) orthogonal to unit normals n (K, 3); deterministic so Q1 is reproducible."""
    axis = np.eye(3)[np.argmin(np.abs(n), axis=1)]
    t1 = np.cross(n, axis)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(n, t1)
    return t1, t2


def friction_cone_wrenches(points: np.ndarray, normals: np.ndarray, *, mu: float = 1.0, num_edges: int = 8,
                           torque_length: float | None = None) -> np.ndarray:
    """The (K * num_edges, 6) edge wrenches of K contacts; see the module docstring for the construction."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    n = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    length = float(np.max(np.linalg.norm(p, axis=1))) if torque_length is None else float(torque_length)
    if not length > 0:
        length = 1.0  # all contacts at the origin: torques are zero anyway
    t1, t2 = _tangent_basis(n)
    theta = 2 * np.pi * np.arange(num_edges) / num_edges
    f = n[:, None] + mu * (np.cos(theta)[None, :, None] * t1[:, None] + np.sin(theta)[None, :, None] * t2[:, None])
    f /= np.linalg.norm(f, axis=2, keepdims=True)
    tau = np.cross(p[:, None], f) / length
    return np.concatenate([f, tau], axis=2).reshape(-1, 6)


def q1_epsilon(points: np.ndarray, normals: np.ndarray, *, mu: float = 1.0, num_edges: int = 8,
               torque_length: float | None = None) -> float:
    """Ferrari-Canny epsilon of contacts at ``points`` (K, 3) [m] with inward unit ``normals`` (K, 3).

    ``mu`` is the friction coefficient, ``torque_length`` [m] the torque normalization L (default max ‖p‖).
    Returns 0 for fewer than 2 contacts, a wrench set that does not span 6D, or an origin outside the hull.
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(p) < 2:
        return 0.0
    w = friction_cone_wrenches(p, normals, mu=mu, num_edges=num_edges, torque_length=torque_length)
    # An origin strictly inside the hull needs a full-dimensional hull; a flat wrench set (e.g. frictionless
    # contacts, or all normals through one line) cannot resist every wrench, so its epsilon is 0 by definition.
    # Checking the rank first also keeps Qhull away from the degenerate input it rejects.
    centred = w - w.mean(axis=0)
    sv = np.linalg.svd(centred, compute_uv=False)
    if sv[-1] <= 1e-9 * max(sv[0], 1e-30):
        return 0.0
    try:
        hull = ConvexHull(w)
    except QhullError:
        return 0.0
    # Qhull facets: normal . x + offset <= 0 inside, unit normals; so -offset is the origin's distance to the facet
    # plane, positive for every facet exactly when the origin is inside.
    dist = -hull.equations[:, -1]
    return float(max(dist.min(), 0.0))


def joint_entropy(joint_positions: np.ndarray, lower: np.ndarray, upper: np.ndarray, bins: int = 100) -> np.ndarray:
    """Shannon entropy [bits] (J,) of each joint's histogram over its range [lower, upper] in ``bins`` bins.

    ``joint_positions`` is (N, J) [rad]. Values outside the limits are clipped into the end bins (a grasp slightly
    past a limit still counts). The mean over joints is the diversity metric: log2(bins) for uniformly spread
    angles (6.644 bits for 100 bins), 0 for a constant joint; DexGraspNet's dataset reports 5.962 bits.
    """
    q = np.asarray(joint_positions, dtype=np.float64)
    lo = np.asarray(lower, dtype=np.float64)
    hi = np.asarray(upper, dtype=np.float64)
    out = np.zeros(q.shape[1] if q.ndim == 2 else len(lo))
    if q.ndim != 2 or len(q) == 0:
        return out
    for j in range(q.shape[1]):
        span = max(hi[j] - lo[j], 1e-12)
        idx = np.clip(((q[:, j] - lo[j]) / span * bins).astype(np.int64), 0, bins - 1)
        counts = np.bincount(idx, minlength=bins)
        prob = counts[counts > 0] / len(idx)
        out[j] = float(-(prob * np.log2(prob)).sum()) + 0.0  # + 0.0 turns -0.0 into 0.0
    return out


# (key, header, format) of the evaluation table; values are floats, NaN printed as "-".
TABLE_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("n", "N", "{:.0f}"),
    ("filter_pass_pct", "filter %", "{:.1f}"),
    ("sim_success_pct", "sim %", "{:.1f}"),
    ("sim_success_strict_pct", "strict %", "{:.1f}"),
    ("pen_mean_mm", "pen mean mm", "{:.2f}"),
    ("pen_max_mm", "pen max mm", "{:.2f}"),
    ("q1_mean", "Q1 mean", "{:.4f}"),
    ("q1_top10_mean", "Q1 top10%", "{:.4f}"),
    ("entropy_mean", "H bits", "{:.3f}"),
)


def success_interval(successes: int, trials: int, *, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval (lo, hi), as fractions in [0, 1], for a success rate measured as ``successes`` of
    ``trials``; (0, 1) when ``trials`` is 0.

    Benchmark rates rest on few grasps (a 64-grasp run may keep 8), where the normal approximation's interval
    leaves [0, 1] and collapses to a point at 0 or 1 successes; Wilson's stays inside and keeps its width.
    """
    if trials < 0 or not 0 <= successes <= trials:
        raise ValueError(f"success_interval: need 0 <= successes <= trials, got {successes} of {trials}")
    if not 0 < confidence < 1:
        raise ValueError(f"success_interval: confidence must be in (0, 1), got {confidence}")
    if trials == 0:
        return 0.0, 1.0
    z = NormalDist().inv_cdf(0.5 + confidence / 2)
    p = successes / trials
    denom = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denom
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denom
    # exact ends at 0 and at every trial (the formula gives them up to round-off)
    lo = 0.0 if successes == 0 else max(0.0, centre - half)
    hi = 1.0 if successes == trials else min(1.0, centre + half)
    return lo, hi


def format_rate(successes: int, trials: int, *, counted: str = "") -> str:
    """``"k of n<counted>, p % (95 % interval lo-hi %)"``, the one way the CLI prints a success rate (``counted``
    names what n counts, e.g. ``" simulated"``); a rate from a few grasps is read with its spread."""
    lo, hi = success_interval(successes, trials)
    pct = f"{100 * successes / trials:.1f} %" if trials else "-"
    return f"{successes} of {trials}{counted}, {pct} (95 % interval {100 * lo:.0f}-{100 * hi:.0f} %)"


def _finite(a) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64).ravel()
    return a[np.isfinite(a)]


def quality_row(grasps, hand, *, validated: np.ndarray | None = None) -> dict[str, float]:
    """One table row for a GraspSet. NaN marks a quantity that was not computed for any of its grasps.

    ``validated`` (N,) bool says which grasps went through simulation (default: finite ``object_displacement``).
    Success percentages count unvalidated grasps as failures, so on a full set they are the end-to-end yield and on
    the validated subset the simulation success rate; NaN when no grasp was validated.
    """
    n = len(grasps)
    val = np.isfinite(np.asarray(grasps.object_displacement, dtype=np.float64)) if validated is None else validated
    row: dict[str, float] = {"n": float(n)}
    row["filter_pass_pct"] = 100.0 * float(np.mean(grasps.passed_filter)) if n else math.nan
    for key, field in (("sim_success_pct", "sim_success"), ("sim_success_strict_pct", "sim_success_strict")):
        ok = np.asarray(getattr(grasps, field), dtype=bool) & val
        row[key] = 100.0 * float(ok.sum()) / n if n and val.any() else math.nan
    pen = _finite(grasps.max_penetration) * 1000.0  # m -> mm
    row["pen_mean_mm"] = float(pen.mean()) if len(pen) else math.nan
    row["pen_max_mm"] = float(pen.max()) if len(pen) else math.nan
    q1 = _finite(grasps.q1)
    row["q1_mean"] = float(q1.mean()) if len(q1) else math.nan
    top = np.sort(q1)[::-1][:max(1, math.ceil(0.1 * len(q1)))] if len(q1) else q1
    row["q1_top10_mean"] = float(top.mean()) if len(top) else math.nan
    row["entropy_mean"] = (float(joint_entropy(grasps.joint_positions, hand.joint_lower, hand.joint_upper).mean())
                           if n else math.nan)
    return row


def quality_table(grasps, hand) -> QualityTable:
    """The evaluation table of a GraspSet: rows ``"all"`` and ``"validated"`` (finite ``object_displacement``)."""
    val = np.isfinite(np.asarray(grasps.object_displacement, dtype=np.float64))
    return {
        "all": quality_row(grasps, hand, validated=val),
        "validated": quality_row(grasps.subset(val), hand, validated=np.ones(int(val.sum()), dtype=bool)),
    }


def format_table(rows: Mapping[str, Mapping[str, float]] | Sequence[tuple[str, Mapping[str, float]]]) -> str:
    """A plain-text table, one line per row (label first), columns as in TABLE_COLUMNS; NaN or missing -> "-"."""
    items = list(rows.items()) if isinstance(rows, Mapping) else list(rows)
    header = [""] + [h for _, h, _ in TABLE_COLUMNS]
    body = []
    for label, row in items:
        cells = [str(label)]
        for key, _, fmt in TABLE_COLUMNS:
            v = row.get(key, math.nan)
            cells.append("-" if v is None or not np.isfinite(v) else fmt.format(v))
        body.append(cells)
    widths = [max(len(r[i]) for r in [header] + body) for i in range(len(header))]

    def line(cells):
        return "  ".join(c.ljust(widths[0]) if i == 0 else c.rjust(widths[i]) for i, c in enumerate(cells)).rstrip()

    return "\n".join([line(header), line(["-" * w for w in widths])] + [line(r) for r in body])


# ------------------------------------------------------------------------------------------------ why grasps fail

DIRECTION_NAMES = ("+x", "-x", "+y", "-y", "+z", "-z")  # the test directions of validation, in their order


@dataclasses.dataclass(frozen=True, kw_only=True)
class FailureBreakdown:
    """Why a grasp set's grasps fail: filter terms, and validation directions.

    ``filter_terms``: for the grasps that fail the filter, how many fail each term (``filter.filter_terms()``, plus
    ``"not evaluated"``); a grasp may fail several, so the counts can add up to more than ``failed_filter``.
    For the validated grasps (finite ``object_displacement``) that fail a criterion: ``failed_paper`` /
    ``failed_strict`` grasps, and per test direction (``DIRECTION_NAMES``) how many of them fail that direction
    (``paper_directions``: the object no longer touches the hand; ``strict_directions``: it moved or turned past
    the thresholds). A grasp that failed the penetration gate was never simulated and is in neither count.
    ``directions_available`` is False when some failed validated grasp has no per-direction record (a stage
    written before it was stored): the direction counts are then None.
    """

    grasps: int
    failed_filter: int
    filter_terms: dict[str, int]
    validated: int
    failed_paper: int
    failed_strict: int
    directions_available: bool
    paper_directions: tuple[int, ...] | None
    strict_directions: tuple[int, ...] | None


def failure_breakdown(grasps, filter_config=None) -> FailureBreakdown:
    """The :class:`FailureBreakdown` of a GraspSet under ``filter_config`` (default ``FilterConfig()``)."""
    from dgn_warp.filter import FilterConfig, filter_term_failures
    from dgn_warp.grasps import DIRECTION_NOT_RUN, DIRECTION_STEADY, DIRECTION_TOUCHING

    config = FilterConfig() if filter_config is None else filter_config
    failed = ~np.asarray(grasps.passed_filter, dtype=bool)
    per_term = filter_term_failures(grasps.terms, grasps.contact_distance_max, grasps.max_penetration, config,
                                    closure=grasps.closure_q1)
    if failed.any() and per_term["not evaluated"][failed].all():
        terms = {"not evaluated": int(failed.sum())}  # nothing else can be said about never-evaluated grasps
    else:
        terms = {k: int((v & failed & ~per_term["not evaluated"]).sum()) if k != "not evaluated"
                 else int((v & failed).sum()) for k, v in per_term.items()}
    simulated = np.isfinite(np.asarray(grasps.object_displacement, dtype=np.float64))
    outcome = np.asarray(grasps.direction_outcome)
    bad_paper = simulated & ~np.asarray(grasps.sim_success, dtype=bool)
    bad_strict = simulated & ~np.asarray(grasps.sim_success_strict, dtype=bool)
    either = bad_paper | bad_strict
    available = not np.any(outcome[either] == DIRECTION_NOT_RUN)
    paper = strict = None
    if available:
        paper = tuple(int(v) for v in ((outcome[bad_paper] & DIRECTION_TOUCHING) == 0).sum(0))
        strict = tuple(int(v) for v in ((outcome[bad_strict] & DIRECTION_STEADY) == 0).sum(0))
    return FailureBreakdown(grasps=len(grasps), failed_filter=int(failed.sum()), filter_terms=terms,
                            validated=int(simulated.sum()), failed_paper=int(bad_paper.sum()),
                            failed_strict=int(bad_strict.sum()), directions_available=available,
                            paper_directions=paper, strict_directions=strict)


def format_breakdown(b: FailureBreakdown) -> str:
    """The breakdown as the lines ``dgn-warp eval`` prints."""
    lines = [f"failed the filter: {b.failed_filter} of {b.grasps}"]
    if b.failed_filter:
        lines.append("  by term (a grasp may fail several): "
                     + ", ".join(f"{k} {v}" for k, v in b.filter_terms.items() if v or k != "not evaluated"))
    if not b.validated:
        lines.append("validation: no grasp validated, so no direction breakdown")
        return "\n".join(lines)
    lines.append(f"failed validation: paper criterion {b.failed_paper} of {b.validated}, strict {b.failed_strict} "
                 f"of {b.validated}")
    lines.append(f"  held: paper criterion {format_rate(b.validated - b.failed_paper, b.validated)}; "
                 f"strict {format_rate(b.validated - b.failed_strict, b.validated)}")
    if b.failed_paper or b.failed_strict:
        if not b.directions_available:
            lines.append("  by direction: unavailable (the stage was validated before per-direction results were "
                         "stored; run dgn-warp validate again)")
        else:
            for label, counts in (("paper", b.paper_directions), ("strict", b.strict_directions)):
                lines.append(f"  {label} criterion, failed per direction: "
                             + ", ".join(f"{d} {c}" for d, c in zip(DIRECTION_NAMES, counts)))
    return "\n".join(lines)
