"""Reading a dataset back: its grasps in DexGraspNet's layout, and its quality table and contact sheets."""

from __future__ import annotations

import enum
import os

from dgn_warp.dataset.job import cached_hand
from dgn_warp.dataset.records import finished_jobs
from dgn_warp.errors import InputError


class GraspSelection(str, enum.Enum):
    ALL = "all"  # every synthesized grasp
    PASSED = "passed"  # those that pass the energy filter
    VALIDATED = "validated"  # those that passed the filter and the strict simulation criterion


def _selected(grasps, which: GraspSelection):
    import numpy as np

    if which is GraspSelection.ALL:
        return grasps
    mask = np.asarray(grasps.passed_filter, dtype=bool)
    if which is GraspSelection.VALIDATED:
        mask &= np.asarray(grasps.sim_success_strict, dtype=bool)
    return grasps.subset(mask)


def export_dexgraspnet(out: str, folder: str, *, which: GraspSelection = GraspSelection.PASSED) -> list[str]:
    """DexGraspNet's layout: ``folder/<object-code>.npy``, each an object array of ``{"scale", "qpos"}`` dicts
    holding the ``which`` grasps of every finished scale of that object. Written atomically; returns the paths."""
    import numpy as np

    from dgn_warp.io_utils import atomic_path
    from dgn_warp.reference_format import to_reference
    from dgn_warp.stages import read_grasp_stage

    by_object: dict[str, list[dict]] = {}
    for r in finished_jobs(out):
        stage = read_grasp_stage(os.path.join(out, r["stage"]))
        by_object.setdefault(r["object"], []).extend(to_reference(_selected(stage.grasps, which), stage.obj.scale))
    os.makedirs(folder, exist_ok=True)
    paths = []
    for code, entries in by_object.items():
        path = os.path.join(folder, f"{code}.npy")
        with atomic_path(path) as tmp:
            with open(tmp, "wb") as f:  # a file object: np.save would append .npy to a bare path
                np.save(f, np.array(entries, dtype=object), allow_pickle=True)
        paths.append(path)
    return paths


def evaluate_dataset(out: str, *, sheets: bool = True, sheet_count: int = 12, mu: float = 1.0):
    """The quality table over a dataset, one row per object (all its scales) and a total row; Q1 is computed
    where validation did not store it, for the filter-passing grasps. With ``sheets``, one contact sheet per
    object (``out/sheets/<object>.png``, its best grasps at its largest scale). Returns (rows, sheet paths)."""
    import numpy as np

    from dgn_warp.grasps import GraspSet
    from dgn_warp.metrics import quality_row
    from dgn_warp.pipeline.validator import with_q1
    from dgn_warp.render import render_contact_sheet
    from dgn_warp.stages import read_grasp_stage

    jobs = finished_jobs(out)
    if not jobs:
        raise InputError(out, "holds no finished job")
    per_object: dict[str, list] = {}
    hand = None
    for r in jobs:
        stage = read_grasp_stage(os.path.join(out, r["stage"]))
        grasps, obj = stage.grasps, stage.obj
        hand = hand if hand is not None and hand.name == grasps.hand else cached_hand(r["settings"]["hand"])
        grasps = with_q1(hand, obj, grasps, grasps.passed_filter & ~np.isfinite(grasps.q1), friction=mu)
        per_object.setdefault(r["object"], []).append((grasps, obj))
    rows, paths = [], []
    everything = []
    for code, items in per_object.items():
        merged = GraspSet.concatenate([g for g, _ in items])
        everything.append(merged)
        rows.append((code, quality_row(merged, hand)))
        if sheets:
            grasps, obj = items[-1]  # the largest scale: the easiest to see
            q1 = np.nan_to_num(grasps.q1, nan=-1.0)
            order = np.lexsort((grasps.energy, -q1, ~grasps.passed_filter, ~grasps.sim_success,
                                ~grasps.sim_success_strict))
            paths.append(render_contact_sheet(os.path.join(out, "sheets", f"{code}.png"), hand, grasps, obj,
                                              indices=order[:sheet_count],
                                              title=f"{hand.name} / {code} at {obj.scale:g} m"))
    rows.append(("total", quality_row(GraspSet.concatenate(everything), hand)))
    return rows, paths
