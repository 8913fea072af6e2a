"""``dgn-warp info``: the built-in hands (and whether their extras are installed), objects and devices."""

from __future__ import annotations


def add_info_parser(sub) -> None:
    """The ``info`` subcommand (no arguments)."""
    sub.add_parser("info", help="list built-in hands, objects and devices")


def cmd_info(a) -> int:
    import warp as wp

    from dgn_warp.devices import init_warp
    from dgn_warp.hands import builtin_hands
    from dgn_warp.hands.builtin import extra_status, stated_object_scale
    from dgn_warp.objects import builtin_objects

    init_warp()
    hands = []
    for name in builtin_hands():
        need, ok = extra_status(name)
        notes = [] if need is None else ["installed" if ok else f"needs {need}"]
        notes.append(f"objects {stated_object_scale(name):g} m")  # the --scale synth defaults to for it
        hands.append(f"{name} ({', '.join(notes)})")
    print("hands:   " + ", ".join(hands))
    print("objects: " + ", ".join(builtin_objects()))
    print("devices: " + ", ".join(str(d) for d in wp.get_devices()))
    return 0
