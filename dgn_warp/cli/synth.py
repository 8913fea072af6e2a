"""``dgn-warp synth``: synthesize (and validate) grasps of a hand on an object and write a stage."""

from __future__ import annotations

import time

from dgn_warp.cli.common import (DEFAULT_NUM, DEFAULT_OBJECT, DEFAULT_STEPS, PROTOCOLS, check_out, default_out,
                                 fmt_table, friction_or_off, notice, positive_float, positive_int, protocol_config,
                                 seed_arg, warn)
from dgn_warp.cli.validate import validate_and_score, validation_rows
from dgn_warp.energy_terms import DEFAULT_FC_FRICTION
from dgn_warp.errors import InputError


def add_synth_parser(sub) -> None:
    """The ``synth`` subcommand's arguments."""
    s = sub.add_parser("synth", help="synthesize grasps of a hand on an object and write a USD stage")
    s.add_argument("--object", default=DEFAULT_OBJECT,
                   help="a built-in object name (see `dgn-warp info`) or a mesh file (OBJ, STL, PLY, OFF, GLB) "
                        "(default: %(default)s)")
    s.add_argument("--scale", type=positive_float, default=None,
                   help="object radius [m] after normalizing to the unit sphere (default: the hand's object_scale, "
                        "0.1 for the ShadowHand)")
    s.add_argument("--hand", default="shadow", help="a built-in hand name or a hand spec .json (default: %(default)s)")
    s.add_argument("--num", type=positive_int, default=DEFAULT_NUM, help="grasps to synthesize (default: %(default)s)")
    s.add_argument("--steps", type=positive_int, default=DEFAULT_STEPS,
                   help="optimizer steps (default: %(default)s, the paper's)")
    s.add_argument("--batch-size", type=positive_int, default=None,
                   help="grasps optimized together (default: all of them)")
    s.add_argument("--seed", type=seed_arg, default=0, help="random seed, a non-negative integer (default: %(default)s)")
    s.add_argument("--device", default="cpu", help="cpu, cuda or cuda:N (default: %(default)s)")
    s.add_argument("--out", default=None,
                   help="output stage (.usda, .usdc or .usd; missing folders are created) "
                        "(default: grasps_<object>.usda)")
    s.add_argument("--keep", choices=("all", "passed"), default="all",
                   help="write all grasps (flagged) or only those that pass the filter (default: %(default)s)")
    s.add_argument("--closure-friction", type=positive_float, default=None, metavar="MU",
                   help="filter also on force closure: the contacts of every link touching the object must have "
                        "Q1 > 0 at friction MU, e.g. 0.5 (fewer grasps kept, more of them hold; 20-50 ms per tested "
                        "grasp on the host; default: off, the reference's filter)")
    s.add_argument("--fc-friction", type=friction_or_off, default=DEFAULT_FC_FRICTION, metavar="MU|off",
                   help="E_fc also scores how well forces in friction cones (coefficient MU) hold the object "
                        "against gravity in 6 directions (ForceClosure.friction), on objects at least 3 cm thick: "
                        "more of the kept grasps hold, fewer are kept; ~1.5x the step time on the CPU, 1.3x on "
                        "CUDA (default: %(default)s; off: the reference's E_fc)")
    s.add_argument("--validate", action="store_true",
                   help="also validate the filter-passing grasps in Newton and store the results in the stage")
    s.add_argument("--protocol", choices=PROTOCOLS, default=None,
                   help="with --validate: the validation protocol, as for dgn-warp validate (default: dexgraspnet)")
    s.add_argument("--quiet", action="store_true", help="no progress bar")


def gravity_note(config, object_arrays) -> str:
    """How E_fc ran, for the summary: with its gravity loads, or not and why (off, or the object too thin)."""
    term = next(t for t in config.terms if t.name == "E_fc")
    if term.friction is None:
        return "; E_fc: the reference's"
    if not term.gravity_applies(object_arrays):
        return (f"; E_fc without gravity loads: the object is {100 * object_arrays.thickness:.1f} cm thick, under "
                f"{100 * term.min_thickness:g} cm")
    return f"; E_fc with gravity loads, friction {term.friction:g}"


def closure_rows(g, friction) -> list[tuple[str, str]]:
    """The summary row of the closure test (``--closure-friction``): none when it was off."""
    import numpy as np

    if friction is None:
        return []
    tested = np.isfinite(g.closure_q1)
    failed = int((tested & ~(g.closure_q1 > 0)).sum())
    return [(f"closure test (friction {friction:g})",
             f"{failed} of {int(tested.sum())} grasps passing the other tests have Q1 = 0: not kept")]


def cmd_synth(a) -> int:
    import numpy as np

    from dgn_warp.config import SynthesisConfig
    from dgn_warp.devices import resolve_device
    from dgn_warp.hands import load_hand
    from dgn_warp.objects import load_object
    from dgn_warp.pipeline.synthesizer import Synthesizer
    from dgn_warp.stages import write_grasp_stage
    from dgn_warp.warmup import compile_kernels, kernels_cached

    t_start = time.perf_counter()
    if a.protocol is not None and not a.validate:
        raise InputError("--protocol", "chooses the validation protocol, so it needs --validate")
    out = check_out(a.out or default_out(a.object))
    device = resolve_device(a.device)
    hand = load_hand(a.hand)
    obj = load_object(a.object, scale=hand.object_scale if a.scale is None else a.scale)
    t_load = time.perf_counter() - t_start
    cfg = SynthesisConfig.from_settings(num_grasps=a.num, steps=a.steps, seed=a.seed, batch_size=a.batch_size,
                                        closure_friction=a.closure_friction, fc_friction=a.fc_friction)
    t = time.perf_counter()
    if not kernels_cached(device):
        notice(f"compiling kernels, first run only ({device})")
    compile_kernels(device)
    t_compile = time.perf_counter() - t
    synthesizer = Synthesizer(hand, obj, cfg, device=device)
    result = synthesizer.run(progress=not a.quiet)
    g = result.grasps
    passed = g.passed_filter
    n_pass = int(passed.sum())
    v_rows, vconfig = [], None
    t_validate = 0.0
    if a.validate:
        t = time.perf_counter()
        vconfig = protocol_config(a.protocol or "dexgraspnet")
        if n_pass:
            g = validate_and_score(hand, obj, g, passed, device, progress=not a.quiet, config=vconfig).grasps
        t_validate = time.perf_counter() - t
        v_rows = validation_rows(g, passed, "passed the filter", t_validate, vconfig)
    if a.keep == "passed" and n_pass == 0:
        warn(f"no grasp passed the filter, so {out} holds no grasps (--keep all writes them all, flagged)")
    t = time.perf_counter()
    path = write_grasp_stage(out, g, hand=hand, obj=obj, keep=a.keep,
                             validation_protocol=vconfig.protocol.value if a.validate and n_pass else None)
    t_write = time.perf_counter() - t
    t_total = time.perf_counter() - t_start
    sel = passed if n_pass else np.ones(len(g), bool)
    which = "passed" if n_pass else "all"
    tm = result.timings  # [s]
    fc_note = gravity_note(cfg, synthesizer.object_arrays)
    rows = [
        ("hand / object", f"{hand.name} / {obj.name} (scale {obj.scale:g} m)"),
        ("device", str(result.device)),
        ("grasps synthesized", f"{len(g)} ({a.steps} steps{fc_note})"),
        ("passed filter", f"{n_pass} ({100.0 * n_pass / max(len(g), 1):.1f}%)"),
        *closure_rows(g, a.closure_friction),
        (f"mean E_fc ({which})", f"{float(np.mean(g.terms['E_fc'][sel])):.4f}"),
        (f"mean contact distance ({which})", f"{1000 * float(np.mean(g.contact_distance_max[sel])):.2f} mm (max over contacts)"),
        (f"max penetration ({which})", f"{1000 * float(np.max(g.max_penetration[sel])):.2f} mm"),
        *v_rows,
        ("time: load / compile / set-up / init",
         f"{t_load:.1f} s / {t_compile:.1f} s / {tm['setup']:.1f} s / {tm['init']:.1f} s"),
        ("time: optimize / evaluate" + (" / validate" if a.validate else "") + " / write",
         f"{tm['optimize']:.1f} s / {tm['evaluate']:.1f} s / " + (f"{t_validate:.1f} s / " if a.validate else "")
         + f"{t_write:.1f} s"),
        ("time: total", f"{t_total:.1f} s"),
        ("stage", f"{path}" + (" (passed grasps only)" if a.keep == "passed" else "")),
    ]
    print(fmt_table(rows))
    return 0
