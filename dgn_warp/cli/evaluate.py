"""``dgn-warp eval``: a stage's (or a dataset's) quality table, failure breakdown and contact sheet."""

from __future__ import annotations

import os

from dgn_warp.cli.common import (check_stage_input, is_dataset_folder, positive_float, positive_int, protocol_note,
                                 stage_inputs, warn)
from dgn_warp.errors import InputError


def add_eval_parser(sub) -> None:
    """The ``eval`` subcommand's arguments."""
    e = sub.add_parser("eval", help="print a stage's quality table and write a contact sheet of its best grasps")
    e.add_argument("stage", help="a grasp stage written by dgn-warp synth, or a dataset folder (dgn-warp dataset)")
    e.add_argument("--sheet", default=None,
                   help="contact-sheet PNG; missing folders are created (default: next to the stage, _sheet.png)")
    e.add_argument("--count", type=positive_int, default=12, help="grasps on the contact sheet (default: %(default)s)")
    e.add_argument("--hand", default=None, help="hand spec, when the stage's hand is not a built-in one")
    e.add_argument("--mu", type=positive_float, default=1.0, help="friction coefficient for Q1 (default: %(default)s)")


def _eval_dataset(a) -> int:
    from dgn_warp.dataset.export import evaluate_dataset
    from dgn_warp.io_utils import check_writable
    from dgn_warp.metrics import format_table

    if a.sheet is not None:
        raise InputError("--sheet", "a dataset gets one contact sheet per object, in DIR/sheets/; drop --sheet")
    check_writable(os.path.join(a.stage, "sheets", "probe.png"))
    rows, paths = evaluate_dataset(a.stage, sheet_count=a.count, mu=a.mu)
    print(format_table(rows))
    print(f"contact sheets: {len(paths)} in {os.path.join(a.stage, 'sheets')}")
    return 0


def cmd_eval(a) -> int:
    import numpy as np

    from dgn_warp.io_utils import check_writable
    from dgn_warp.metrics import failure_breakdown, format_breakdown, format_table, quality_table
    from dgn_warp.pipeline.validator import with_q1
    from dgn_warp.render import render_contact_sheet

    if is_dataset_folder(a.stage):
        return _eval_dataset(a)
    check_stage_input(a.stage)
    sheet = a.sheet or os.path.splitext(a.stage)[0] + "_sheet.png"
    if not sheet.lower().endswith(".png"):
        raise InputError(sheet, "the contact sheet must be a .png file")
    check_writable(sheet)
    stage, hand = stage_inputs(a.stage, a.hand)
    grasps, obj = stage.grasps, stage.obj
    # Q1 where validation has not stored it, for the grasps the table reports on (passed or validated)
    want = (grasps.passed_filter | np.isfinite(grasps.object_displacement)) & ~np.isfinite(grasps.q1)
    grasps = with_q1(hand, obj, grasps, want, friction=a.mu)
    print(format_table(quality_table(grasps, hand)))
    if np.isfinite(grasps.object_displacement).any():
        print(f"validation protocol: {protocol_note(stage.validation_protocol)}")
    print(format_breakdown(failure_breakdown(grasps)))
    if len(grasps) == 0:
        warn(f"{a.stage} holds no grasps, so no contact sheet was written")
        return 0
    # best first: strict success, then paper success, then passing the filter, then Q1, then low energy
    q1 = np.nan_to_num(grasps.q1, nan=-1.0)
    order = np.lexsort((grasps.energy, -q1, ~grasps.passed_filter, ~grasps.sim_success, ~grasps.sim_success_strict))
    path = render_contact_sheet(sheet, hand, grasps, obj, indices=order[: a.count],
                                title=f"{hand.name} / {obj.name}: best {min(a.count, len(grasps))} grasps")
    print(f"contact sheet: {path}")
    return 0
