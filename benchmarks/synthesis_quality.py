"""Synthesis quality per object: share passing the filter, mean E_fc, contact distance and penetration.

    python benchmarks/synthesis_quality.py --device cpu --objects mug,bottle --num 64 --steps 3000

Figures are over the grasps that pass the filter (the ones a dataset keeps); "all" columns cover every grasp.
Contact distance is each grasp's largest |signed distance| over its contacts; penetration is each grasp's deepest
object point inside the hand (or hand sphere inside the object).
"""

from __future__ import annotations

import argparse
import time


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--objects", default="mug,bottle")
    ap.add_argument("--num", type=int, default=64)
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()

    import numpy as np
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    from dgn_warp.annealing import AnnealingConfig
    from dgn_warp.config import SynthesisConfig
    from dgn_warp.hands import load_hand
    from dgn_warp.objects import load_object
    from dgn_warp.synthesis import synthesize

    hand = load_hand("shadow", visuals=False)
    print(f"device: {a.device}   grasps: {a.num}   steps: {a.steps}   seed: {a.seed}")
    print(f"{'object':>8} {'pass %':>7} {'E_fc':>7} {'contact mm':>11} {'max pen mm':>11} {'mean pen mm':>12} "
          f"{'E_fc all':>9} {'time s':>7}")
    for name in a.objects.split(","):
        obj = load_object(name)
        cfg = SynthesisConfig(num_grasps=a.num, seed=a.seed, annealing=AnnealingConfig(steps=a.steps))
        t = time.perf_counter()
        g = synthesize(hand, obj, cfg, device=a.device, progress=False).grasps
        dt = time.perf_counter() - t
        p = g.passed_filter
        sel = p if p.any() else np.zeros_like(p)
        f = lambda x: float(np.mean(x[sel])) if sel.any() else float("nan")  # noqa: E731
        mx = float(np.max(g.max_penetration[sel])) if sel.any() else float("nan")
        print(f"{name:>8} {100 * p.mean():>7.1f} {f(g.terms['E_fc']):>7.3f} {1000 * f(g.contact_distance_max):>11.2f} "
              f"{1000 * mx:>11.2f} {1000 * f(g.max_penetration):>12.2f} {float(np.mean(g.terms['E_fc'])):>9.3f} "
              f"{dt:>7.1f}")


if __name__ == "__main__":
    main()
