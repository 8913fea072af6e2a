"""The ``dgn-warp hand check`` and ``dgn-warp hand show`` commands (their parsers are in ``dgn_warp.cli.hand``, beside ``hand add``)."""

from __future__ import annotations

import sys


def cmd_hand_check(a) -> int:
    """Print the table of :mod:`dgn_warp.hands.check`; 1 when a check fails."""
    from dgn_warp.hands.check import check_hand, format_checks
    from dgn_warp.hands.check_config import CheckConfig

    hand, results = check_hand(a.hand, CheckConfig(fk_poses=a.poses, seed=a.seed))
    print(f"hand {hand.name}: {hand.num_joints} joints, {hand.num_links} links, {len(hand.geom_names)} primitives, "
          f"{len(hand.contact_link)} contact candidates, {len(hand.sphere_radius)} penetration spheres")
    print(format_checks(results))
    failed = [r.name for r in results if not r.passed]
    if failed:
        print(f"dgn-warp: {len(failed)} check(s) failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


def cmd_hand_show(a) -> int:
    """Write the three-view PNG of :mod:`dgn_warp.hand_view`."""
    import os

    from dgn_warp.errors import InputError
    from dgn_warp.hand_view import render_hand_sheet
    from dgn_warp.hands import load_hand
    from dgn_warp.io_utils import check_writable

    out = a.out
    if out is None:
        stem = os.path.splitext(os.path.basename(a.hand))[0] if a.hand.lower().endswith(".json") else a.hand
        out = f"{stem}_hand.png"
    if not out.lower().endswith(".png"):
        raise InputError(out, "the picture must be a .png file")
    check_writable(out)
    hand = load_hand(a.hand, visuals=False)
    path = render_hand_sheet(out, hand, tile=a.tile)
    print(f"hand {hand.name}: {len(hand.contact_link)} contact candidates (red), {len(hand.sphere_radius)} "
          f"penetration spheres (purple), palm normal (green), in the canonical pose -> {path}")
    return 0


def run(a) -> int:
    """Run ``dgn-warp hand check`` or ``show`` (``hand add`` is ``dgn_warp.cli.hand.cmd_hand``)."""
    commands = {"check": cmd_hand_check, "show": cmd_hand_show}
    return commands[a.hand_command](a)
