"""Every built-in hand on built-in objects: filter pass rate, strict validation, E_fc, penetration and time.

    python benchmarks/hands.py                                   # every built-in hand, mug and bottle, 64 x 6000
    python benchmarks/hands.py --hands allegro,leap --num 16 --steps 2000
    python benchmarks/hands.py --hands ability --scales 0.06,0.08,0.1    # objects at several sizes
    python benchmarks/hands.py --hands allegro --pen-surface-weight 1    # E_pen sees the hand surface samples
    python benchmarks/hands.py --hands leap --surface-gate               # the gate measures them too
    python benchmarks/hands.py --hands ability --fc-friction off         # the reference's E_fc
    python benchmarks/hands.py --hands ability --seed 0,1,2              # three runs and their pooled row
    python benchmarks/hands.py --closure-friction 0.5                    # each row also with the closure test

One row per (hand, object, size, seed): the share of grasps passing the filter ("filter %"); of those, the share
passing strict validation in Newton ("strict % kept": the object moves < 2 cm and turns < 15 deg under gravity
along all 6 axes, penetration <= 1 mm) and the same count over every grasp ("strict % all", the dataset's yield);
the mean E_fc and the deepest penetration [mm] (Newton validation's measurement) over the kept grasps; synthesis
and validation wall time [s]. "kept" counts the filter-passing grasps, and "95 % interval" is the Wilson score
interval of "strict % kept" (``dgn_warp.metrics.success_interval``): a 64-grasp run may keep 8, and 4 of 8 is
anywhere from 22 to 78 %. ``--seed`` takes several seeds (comma-separated): one row per seed, then a pooled row
("all": counts summed, times added) per (hand, object, size). ``--scales`` runs every object at each radius [m]
(``load_object``'s ``scale``), one row each; by default each hand runs at its own ``HandModel.object_scale``
(0.1 m, DexGraspNet's middle scale, for the hands of the ShadowHand's reach and larger; 0.07 m for ability,
schunk_svh, inspire and inspire_left), as ``dgn-warp synth`` does. ``--scales 0.1`` runs every hand at the
ShadowHand's size. Validation runs on the filter-passing grasps only, as the pipeline does. The kernels are
compiled and warmed up before the first row, so rows time warm runs. Hands whose optional package is missing are
listed and skipped. ``--pen-surface-weight W`` sets ``Penetration(surface_weight=W)`` and ``--surface-gate`` sets
``hand_surface_samples`` in both ``FilterConfig`` and ``ValidationConfig`` (both off by default).
``--fc-friction MU|off``, ``--fc-load``, ``--fc-push-force``, ``--fc-weight`` and ``--fc-filter-max`` set the
``ForceClosure`` fields of those names (``friction`` 0.5 by default, the gravity form; ``off``: the reference's
E_fc). ``--closure-friction MU`` prints, under each row (filter
"reference"), the same grasps under the filter with ``FilterConfig(closure_friction=MU)`` (filter "closure@MU"): the
kept grasps whose touching links' contacts have Q1 = 0 at friction MU are dropped (``dgn_warp.contacts.selected_q1``,
the function the synthesizer calls), their validation outcomes read from the one validation of the reference's kept
grasps (each world is simulated on its own), and the test's time added to "synth s". So a closure row's "valid s"
is that one validation's time, the reference row's, not the time its own smaller set would take.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import os
import sys
import time

from dgn_warp.cli.common import (Parser, add_force_closure_options, add_penetration_options, device_arg,
                                 force_closure_fields, positive_float, positive_int, run_script, seed_arg)


def _radii(text: str) -> tuple[float, ...]:
    """--scales, read as ``dgn-warp dataset --scales`` reads it; its error becomes argparse's usage line (exit 2)."""
    from dgn_warp.dataset.inputs import parse_scales
    from dgn_warp.errors import InputError

    try:
        return parse_scales(text)
    except InputError as e:
        raise argparse.ArgumentTypeError(e.reason) from None


def _seeds(text: str) -> tuple[int, ...]:
    """--seed: one seed or several, comma-separated and distinct (each a non-negative integer)."""
    seeds = tuple(seed_arg(part) for part in text.split(","))
    if len(set(seeds)) != len(seeds):
        raise argparse.ArgumentTypeError(f"'{text}' repeats a seed")
    return seeds


def main() -> None:
    ap = Parser(description=__doc__.split("\n")[0])
    ap.add_argument("--device", default="cpu", type=device_arg)
    ap.add_argument("--hands", default=None, help="comma-separated (default: every built-in hand)")
    ap.add_argument("--objects", default="mug,bottle")
    ap.add_argument("--num", type=positive_int, default=64)
    ap.add_argument("--steps", type=positive_int, default=6000)
    ap.add_argument("--seed", type=_seeds, default=(0,), help="one seed or several, comma-separated (default: 0)")
    ap.add_argument("--scales", type=_radii, default=None,
                    help="comma-separated object radii [m] (default: each hand's own object_scale)")
    ap.add_argument("--object-points", type=positive_int, default=None, metavar="P",
                    help="E_pen's object surface samples (SynthesisConfig.object_points; default 2000)")
    ap.add_argument("--closure-friction", type=positive_float, default=None, metavar="MU",
                    help="also print each row under the filter's closure test at this friction (default: off)")
    add_penetration_options(ap)
    add_force_closure_options(ap)
    a = ap.parse_args()

    import numpy as np
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    from dgn_warp.annealing import AnnealingConfig
    from dgn_warp.config import SynthesisConfig
    from dgn_warp.devices import init_warp
    from dgn_warp.energy_terms import DEFAULT_TERMS, ForceClosure, Penetration
    from dgn_warp.contacts import selected_q1
    from dgn_warp.filter import FilterConfig
    from dgn_warp.validation import ValidationConfig
    from dgn_warp.errors import InputError
    from dgn_warp.hands import builtin_hands, load_hand
    from dgn_warp.metrics import success_interval
    from dgn_warp.objects import load_object
    from dgn_warp.pipeline.synthesizer import synthesize
    from dgn_warp.pipeline.validator import validate_grasps
    from dgn_warp.warmup import compile_kernels

    options = {Penetration: {"surface_weight": a.pen_surface_weight}, ForceClosure: force_closure_fields(a)}
    try:  # a term's own checks (e.g. --fc-friction with a field it conflicts with) are a usage error
        terms = tuple(dataclasses.replace(t, **options.get(type(t), {})) for t in DEFAULT_TERMS)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)  # one line, exit status 2 as for a usage error
        sys.exit(2)
    # the objects first: a bad --objects is one line and exit 2 (run_script), before any compile or compute
    from dgn_warp.hands.model import DEFAULT_OBJECT_SCALE

    object_names = a.objects.split(",")
    objects = {(o, s): load_object(o, scale=s) for o in object_names for s in a.scales or (DEFAULT_OBJECT_SCALE,)}
    init_warp()  # holds back Warp's "no CUDA driver" warning on CPU-only machines
    device = wp.get_device(a.device)
    compile_kernels(device)
    names = a.hands.split(",") if a.hands else builtin_hands()
    machine = device.name if device.is_cuda else f"cpu ({os.cpu_count()} cores)"
    object_points = a.object_points or SynthesisConfig().object_points
    print(f"device: {machine}   grasps: {a.num}   steps: {a.steps}   seed: {','.join(map(str, a.seed))}   "
          f"object points: {object_points}")
    print(f"{'hand':>13} {'object':>7} {'scale m':>7} {'seed':>4} {'filter':>11} {'filter %':>9} {'kept':>5} "
          f"{'strict % kept':>14} "
          f"{'95 % interval':>13} {'strict % all':>13} {'E_fc':>7} {'max pen mm':>11} {'synth s':>8} {'valid s':>8}",
          flush=True)

    def row(name, oname, scale, seed, label, runs, kept, strict, e_fc, pen, t_synth, t_valid):
        """One printed row from ``runs`` runs of ``a.num`` grasps: ``kept`` of them pass the filter and ``strict``
        of those hold; ``e_fc`` and ``pen`` [m] are the kept grasps' values."""
        num = runs * a.num
        lo, hi = success_interval(strict, kept)
        e_fc = f"{float(np.mean(e_fc)):.3f}" if kept else "-"
        pen = f"{1000 * float(np.max(pen)):.2f}" if kept else "-"
        kept_pct = f"{100 * strict / kept:.1f}" if kept else "-"
        interval = f"{100 * lo:.0f}-{100 * hi:.0f}" if kept else "-"
        print(f"{name:>13} {oname:>7} {scale:>7.3g} {seed:>4} {label:>11} {100 * kept / num:>9.1f} {kept:>5} "
              f"{kept_pct:>14} "
              f"{interval:>13} {100 * strict / num:>13.1f} {e_fc:>7} {pen:>11} {t_synth:>8.1f} {t_valid:>8.1f}",
              flush=True)

    warmed = False
    for name in names:
        try:
            hand = load_hand(name, visuals=False)
        except InputError as e:
            print(f"{name:>13} skipped: {e.reason}", flush=True)
            continue
        for oname, scale in itertools.product(object_names, a.scales or (hand.object_scale,)):
            if (oname, scale) not in objects:  # a hand's own size, first needed here
                objects[(oname, scale)] = load_object(oname, scale=scale)
            obj = objects[(oname, scale)]
            if not warmed:  # compile the validation path too, outside the timed rows
                w = synthesize(hand, obj, SynthesisConfig(num_grasps=2, annealing=AnnealingConfig(steps=4)),
                               device=device, progress=False).grasps
                validate_grasps(hand, obj, w, device=device, progress=False, mask=np.array([True, False]))
                warmed = True
            labels = ("reference",) + (() if a.closure_friction is None else (f"closure@{a.closure_friction:g}",))
            pooled = {label: [] for label in labels}  # per seed: kept, strict, E_fc and max pen of the kept, times
            for seed in a.seed:
                cfg = SynthesisConfig(num_grasps=a.num, seed=seed, annealing=AnnealingConfig(steps=a.steps),
                                      object_points=object_points, terms=terms, filter=FilterConfig(hand_surface_samples=a.surface_gate))
                t = time.perf_counter()
                g = synthesize(hand, obj, cfg, device=device, progress=False).grasps
                t_synth = time.perf_counter() - t
                kept = g.passed_filter
                t = time.perf_counter()
                if kept.any():
                    g = validate_grasps(hand, obj, g, config=ValidationConfig(hand_surface_samples=a.surface_gate),
                                        device=device, progress=False, mask=kept)
                t_valid = time.perf_counter() - t
                sets = {"reference": (kept, t_synth)}
                if a.closure_friction is not None:
                    t = time.perf_counter()
                    closed = kept & (selected_q1(hand, obj, g, kept, a.closure_friction) > 0)
                    sets[labels[1]] = (closed, t_synth + time.perf_counter() - t)
                for label, (sel, t_s) in sets.items():
                    strict = g.sim_success_strict & sel
                    pooled[label].append((int(sel.sum()), int(strict.sum()), g.terms["E_fc"][sel],
                                          g.max_penetration[sel], t_s, t_valid))
                    row(name, oname, scale, seed, label, 1, *pooled[label][-1])  # each seed's rows when done
            for label, runs in pooled.items():
                if len(runs) > 1:  # then the pooled rows: counts and times summed over the seeds
                    n, k, e_fc, pen, t_synth, t_valid = zip(*runs)
                    row(name, oname, scale, "all", label, len(runs), sum(n), sum(k), np.concatenate(e_fc),
                        np.concatenate(pen), sum(t_synth), sum(t_valid))


if __name__ == "__main__":
    run_script(main)
