"""End to end: object -> synthesized, filtered and Newton-validated grasps, timed per stage.

    python benchmarks/end_to_end.py --device cuda --num 16384 --steps 6000 --no-q1
    python benchmarks/end_to_end.py --device cpu --num 64 --steps 3000 --objects mug,bottle
    python benchmarks/end_to_end.py --device cuda --num 4096 --steps 6000 --no-q1 --fc-friction off

The pipeline as the CLI runs it (``dgn_warp.pipeline``: Synthesizer, then Validator with Q1). Prints one table,
one row per object: batch size; grasp-steps/s; synthesis s; filter %; validation s; Q1 s; world-steps/s
(simulated worlds x solver substeps per second of validation); validated grasps/s (grasps that pass strict
validation per second of synthesis + filter + validation + Q1); strict and paper success % of the filter-passing
grasps; mean Q1 of the strict successes; peak GPU memory; device bytes per grasp. The cold kernel compile is timed
separately (first, before any row), so the rows measure warm runs. Validation runs on the filter-passing grasps
only, as the pipeline does. ``--no-q1`` leaves Q1 out (0 s, and nan for its mean): Q1 runs on the host per
validated grasp (``benchmarks/q1_cost.py``), so on a GPU it would otherwise take most of a large row.
``--fc-friction MU|off`` sets E_fc's gravity form as ``dgn-warp synth --fc-friction`` does, through the same
``SynthesisConfig.from_settings``; ``--fc-push-force N`` and the other ``--fc-*`` flags set its other fields.
"""

from __future__ import annotations

import os
import time

from dgn_warp.cli.common import (Parser, add_force_closure_options, device_arg, force_closure_fields, positive_int,
                                 run_script, seed_arg)


def main() -> None:
    ap = Parser(description=__doc__.split("\n")[0])
    ap.add_argument("--device", default="cpu", type=device_arg)
    ap.add_argument("--objects", default="mug")
    ap.add_argument("--num", type=positive_int, default=64)
    ap.add_argument("--steps", type=positive_int, default=3000)
    ap.add_argument("--batch-size", type=positive_int, default=None)
    ap.add_argument("--seed", type=seed_arg, default=0)
    ap.add_argument("--no-validate", action="store_true")
    ap.add_argument("--no-q1", action="store_true",
                    help="skip Q1 (computed on the host per validated grasp, which dominates a large CUDA run)")
    ap.add_argument("--max-validate", type=positive_int, default=None, help="validate at most this many passing grasps")
    ap.add_argument("--worlds-per-batch", type=positive_int, default=None,
                    help="validation worlds per Newton model (default: ValidationConfig's)")
    add_force_closure_options(ap)
    a = ap.parse_args()

    import numpy as np
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    from dgn_warp.annealing import AnnealingConfig
    from dgn_warp.config import SynthesisConfig
    from dgn_warp.hands import load_hand
    from dgn_warp.objects import load_object
    from dgn_warp.pipeline.synthesizer import Synthesizer
    from dgn_warp.pipeline.validator import Validator
    from dgn_warp.validation import ValidationConfig
    from dgn_warp.warmup import compile_kernels

    objects = {name: load_object(name) for name in a.objects.split(",")}  # a bad object fails before any output
    device = wp.get_device(a.device)
    t = time.perf_counter()
    compile_kernels(device)
    compile_s = time.perf_counter() - t
    hand = load_hand("shadow", visuals=False)
    vcfg = ValidationConfig(worlds_per_batch=a.worlds_per_batch)
    name = device.name if device.is_cuda else f"cpu ({os.cpu_count()} cores)"
    e_fc = "reference" if a.fc_friction is None else f"gravity form, friction {a.fc_friction}"
    if a.fc_push_force is not None:
        e_fc += f", push force {a.fc_push_force} N"
    if a.fc_friction is not None and a.fc_min_thickness is not None:
        e_fc += f", on objects at least {a.fc_min_thickness} m thick"
    print(f"device: {name}   kernel load/compile: {compile_s:.1f} s   grasps: {a.num}   steps: {a.steps}   "
          f"E_fc: {e_fc}")
    # warm-up: a tiny run per code path, so compilation and graph capture are not timed below
    obj0 = next(iter(objects.values()))
    warm = Synthesizer(hand, obj0, SynthesisConfig(num_grasps=8, annealing=AnnealingConfig(steps=4)),
                       device=device).run(progress=False)
    if not a.no_validate:
        t = time.perf_counter()
        Validator(hand, obj0, vcfg, device=device).validate(warm.grasps.subset(np.arange(2)), progress=False)
        print(f"validation warm-up (Newton compile on first use): {time.perf_counter() - t:.1f} s")

    hdr = (f"{'object':>8} {'batch':>7} {'grasp-steps/s':>14} {'synth s':>8} {'filter %':>9} {'valid. s':>9} "
           f"{'Q1 s':>6} {'world-steps/s':>14} {'validated/s':>12} {'strict %':>9} {'paper %':>8} {'Q1 strict':>9} "
           f"{'peak GPU MB':>12} {'B/grasp':>8}")
    print(hdr)
    for name_obj, obj in objects.items():
        if device.is_cuda:
            wp.synchronize_device(device)
        cfg = SynthesisConfig.from_settings(num_grasps=a.num, steps=a.steps, seed=a.seed, batch_size=a.batch_size,
                                            fc_friction=a.fc_friction).with_term("E_fc", **force_closure_fields(a))
        t0 = time.perf_counter()
        res = Synthesizer(hand, obj, cfg, device=device).run(progress=False)
        synth_s = time.perf_counter() - t0
        g = res.grasps
        passed = np.flatnonzero(g.passed_filter)
        if a.max_validate is not None:
            passed = passed[: a.max_validate]
        val_s = q1_s = 0.0
        strict = paper = q1_strict = float("nan")
        n_valid = 0
        world_steps = float("nan")
        if not a.no_validate and len(passed):
            t1 = time.perf_counter()
            validator = Validator(hand, obj, vcfg, device=device, q1_friction=None if a.no_q1 else 1.0)
            checked = validator.validate(g, mask=np.isin(np.arange(len(g)), passed), progress=False)
            val_s = time.perf_counter() - t1 - checked.timings["q1"]  # Q1 is its own column
            q1_s = checked.timings["q1"]
            v = checked.grasps
            n_valid = int(v.sim_success_strict[passed].sum())
            strict = 100.0 * n_valid / len(passed)
            paper = 100.0 * float(v.sim_success[passed].mean())
            if n_valid and not a.no_q1:
                q1_strict = float(np.mean(v.q1[passed][v.sim_success_strict[passed]]))
            # simulated (grasp, direction) worlds x solver substeps each; penetrating grasps are not simulated
            n_sim = int(checked.simulated.sum())
            world_steps = n_sim * 6 * (vcfg.settle_steps + vcfg.steps) * vcfg.substeps / max(val_s, 1e-9)
        frac = len(passed) / max(len(g), 1)
        scale = (len(g) * frac) / max(len(passed), 1)  # validated share extrapolates when --max-validate caps it
        per_s = (n_valid * scale) / (synth_s + (val_s + q1_s) * scale) if not a.no_validate else float("nan")
        peak = wp.get_mempool_used_mem_high(device) / 2**20 if device.is_cuda else float("nan")
        print(f"{name_obj:>8} {res.batch_size:>7} {len(g) * a.steps / res.timings['optimize']:>14.0f} "
              f"{synth_s:>8.1f} {100 * g.passed_filter.mean():>9.1f} {val_s:>9.1f} {q1_s:>6.1f} {world_steps:>14.0f} "
              f"{per_s:>12.2f} {strict:>9.1f} {paper:>8.1f} {q1_strict:>9.3f} {peak:>12.0f} "
              f"{res.bytes_per_grasp:>8}", flush=True)


if __name__ == "__main__":
    run_script(main)
