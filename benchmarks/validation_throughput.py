"""Validation throughput and fidelity: world-steps/s over worlds per model and solver substeps, with each setting's
agreement with a reference setting on the same grasps.

    python benchmarks/validation_throughput.py --stage grasps_mug.usda --device cpu --worlds 96,384 --substeps 2,1
    python benchmarks/validation_throughput.py --object mug --num 4096 --steps 3000 --device cuda \
        --worlds 1536,6144,24576 --substeps 2,1

Grasps come from a stage (its filter-passing ones) or are synthesized first (``--object``). The reference is the
first (worlds, substeps) pair unless ``--reference mujoco_cpu`` asks for MuJoCo's C library (one world at a time,
the protocol's original backend). A world-step is one world advanced by one solver substep. Each row is timed
after a warm-up validation of the same model size, so compilation and graph capture are not in it.
"""

from __future__ import annotations

import dataclasses
import os
import time

from dgn_warp.cli.common import Parser, device_arg, positive_int, positive_int_list, run_script, seed_arg


def main() -> None:
    ap = Parser(description=__doc__.split("\n")[0])
    ap.add_argument("--device", default="cpu", type=device_arg)
    ap.add_argument("--stage", help="validate this stage's filter-passing grasps")
    ap.add_argument("--object", default="mug", help="without --stage: synthesize on this object first")
    ap.add_argument("--num", type=positive_int, default=256)
    ap.add_argument("--steps", type=positive_int, default=3000)
    ap.add_argument("--seed", type=seed_arg, default=0)
    ap.add_argument("--max-grasps", type=positive_int, default=None, help="validate at most this many grasps")
    ap.add_argument("--worlds", type=positive_int_list, default="96,384", help="worlds per Newton model (6 per grasp)")
    ap.add_argument("--substeps", type=positive_int_list, default="2,1")
    ap.add_argument("--reference", default="first", choices=["first", "mujoco_cpu"])
    a = ap.parse_args()

    import numpy as np
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    from dgn_warp.hands import load_hand
    from dgn_warp.pipeline.validator import validate_grasps
    from dgn_warp.validation import ValidationConfig

    device = wp.get_device(a.device)
    if a.stage:
        from dgn_warp.stages import read_grasp_stage

        stage = read_grasp_stage(a.stage)
        grasps, obj = stage.grasps, stage.obj
        hand = load_hand(grasps.hand, visuals=False)
    else:
        from dgn_warp.annealing import AnnealingConfig
        from dgn_warp.config import SynthesisConfig
        from dgn_warp.objects import load_object
        from dgn_warp.pipeline.synthesizer import synthesize

        hand = load_hand("shadow", visuals=False)
        obj = load_object(a.object)
        cfg = SynthesisConfig(num_grasps=a.num, seed=a.seed, annealing=AnnealingConfig(steps=a.steps))
        grasps = synthesize(hand, obj, cfg, device=device, progress=False).grasps
    grasps = grasps.subset(np.flatnonzero(grasps.passed_filter)[: a.max_grasps])
    n = len(grasps)
    name = device.name if device.is_cuda else f"cpu ({os.cpu_count()} cores)"
    print(f"device: {name}   grasps: {n} (filter-passing)   source: {a.stage or a.object}")
    if n == 0:
        print("no filter-passing grasps to validate")
        return
    base = ValidationConfig(solver="mujoco_warp")
    settings = [(w, s) for w in a.worlds for s in a.substeps]

    def run(cfg, dev):
        t = time.perf_counter()
        out = validate_grasps(hand, obj, grasps, config=cfg, device=dev, progress=False)
        if wp.get_device(dev).is_cuda:
            wp.synchronize_device(dev)
        return out, time.perf_counter() - t

    ref = None
    if a.reference == "mujoco_cpu":
        ref, ref_s = run(dataclasses.replace(base, solver="mujoco_cpu"), "cpu")
        print(f"reference: MuJoCo C, 1 world at a time, substeps {base.substeps}: {ref_s:.1f} s, "
              f"strict {100 * ref.sim_success_strict.mean():.1f} %")
    print(f"{'worlds':>7} {'substeps':>8} {'seconds':>8} {'world-steps/s':>14} {'grasps/s':>9} {'strict %':>9} "
          f"{'paper %':>8} {'same strict %':>14} {'same paper %':>13}")
    for worlds, substeps in settings:
        cfg = dataclasses.replace(base, worlds_per_batch=worlds, substeps=substeps)
        warm = grasps.subset(np.arange(min(n, 2)))
        validate_grasps(hand, obj, warm, config=cfg, device=device, progress=False)  # compile, capture
        out, secs = run(cfg, device)
        if ref is None:
            ref = out
        simulated = int(np.isfinite(out.object_displacement).sum())
        world_steps = simulated * 6 * (cfg.settle_steps + cfg.steps) * substeps / secs
        same_strict = 100 * float((out.sim_success_strict == ref.sim_success_strict).mean())
        same_paper = 100 * float((out.sim_success == ref.sim_success).mean())
        print(f"{worlds:>7} {substeps:>8} {secs:>8.2f} {world_steps:>14.0f} {n / secs:>9.1f} "
              f"{100 * out.sim_success_strict.mean():>9.1f} {100 * out.sim_success.mean():>8.1f} "
              f"{same_strict:>14.1f} {same_paper:>13.1f}", flush=True)


if __name__ == "__main__":
    run_script(main)
