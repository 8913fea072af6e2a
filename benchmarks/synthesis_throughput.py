"""Synthesis throughput: grasp-steps per second over a sweep of batch sizes, on the device given.

    python benchmarks/synthesis_throughput.py --device cpu --batches 8,16,32,64 --steps 60
    python benchmarks/synthesis_throughput.py --device cpu --batches 64 --compare-reference   # the gravity form's cost

Prints one table. With ``--compare-reference`` every batch is also timed with the reference's E_fc (the gravity
form off: ``dgn-warp synth --fc-friction off``) from the same initial state, and the default energy's step time
is given against it, measured just before it in the same run. The cold kernel compile time is
measured separately, in a subprocess with an empty Warp kernel cache; the timed steps run after warm-up, so they
exclude compilation (and, on CUDA, graph capture). Speed-ups are reported against the smallest batch measured in
the same run.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time

from dgn_warp.cli.common import (Parser, device_arg, non_negative_int, positive_int, positive_int_list,
                                 run_script)


def cold_compile_seconds(device: str) -> float:
    code = ("import time, warp as wp; wp.config.log_level = wp.LOG_WARNING; wp.init(); "
            "from dgn_warp.warmup import compile_kernels; t=time.perf_counter(); compile_kernels(%r); "
            "print(time.perf_counter()-t)" % device)
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, WARP_CACHE_PATH=cache)
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = Parser(description=__doc__.split("\n")[0])
    ap.add_argument("--device", default="cpu", type=device_arg)
    ap.add_argument("--object", default="mug")
    ap.add_argument("--batches", type=positive_int_list, default="8,16,32,64")
    ap.add_argument("--steps", type=positive_int, default=60, help="timed steps per batch size")
    ap.add_argument("--warmup", type=non_negative_int, default=300,
                    help="untimed steps first, so the hands reach the object")
    ap.add_argument("--no-cold", action="store_true", help="skip the cold-compile measurement")
    ap.add_argument("--compare-reference", action="store_true",
                    help="also time each batch with the reference's E_fc (ForceClosure.friction off)")
    a = ap.parse_args()

    import numpy as np
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    from dgn_warp.annealing import Annealer, AnnealingConfig
    from dgn_warp.config import SynthesisConfig
    from dgn_warp.grasp_energy import GraspEnergy
    from dgn_warp.object_arrays import ObjectArrays
    from dgn_warp.hand_arrays import HandArrays
    from dgn_warp.hands import load_hand
    from dgn_warp.initialization import PalmAnchors, initial_poses
    from dgn_warp.objects import load_object
    from dgn_warp.sampling import sample_surface_points
    from dgn_warp.random_streams import GraspKeys, Stream
    from dgn_warp.warmup import compile_kernels

    hand = load_hand("shadow", visuals=False)
    obj = load_object(a.object)  # a bad object fails here, before any output
    cold = None if a.no_cold else cold_compile_seconds(a.device)
    device = wp.get_device(a.device)
    t = time.perf_counter()
    compile_kernels(device)
    print(f"kernel load/compile: {time.perf_counter() - t:.1f} s", flush=True)
    obj_arrays = ObjectArrays.upload(obj, sample_surface_points(obj, 2000), device)
    hand_arrays = HandArrays.upload(hand, device)
    name = device.name if device.is_cuda else f"cpu ({os.cpu_count()} cores)"
    print(f"device: {name}   object: {a.object}   warm-up steps: {a.warmup}   timed steps: {a.steps}")
    if cold is not None:
        print(f"cold kernel compile: {cold:.1f} s (empty cache, measured in a subprocess)")
    default_terms = SynthesisConfig().terms
    reference_terms = SynthesisConfig().with_term("E_fc", friction=None).terms if a.compare_reference else None

    def time_batch(n, terms):
        """(first step [s], seconds per step) of n grasps with these energy terms, after the warm-up."""
        opt = Annealer(GraspEnergy(hand_arrays, obj_arrays, n, 4, terms), AnnealingConfig(steps=6000))
        keys = GraspKeys.of(0, np.arange(n))
        opt.reset(initial_poses(hand, PalmAnchors.build(obj, n, seed=0), keys),
                  keys.integers(Stream.INITIAL_CONTACTS, 4, len(hand.contact_link)), keys)
        t = time.perf_counter()
        opt.step()  # on CUDA: graph capture
        wp.synchronize_device(device)
        first = time.perf_counter() - t
        for _ in range(a.warmup):
            opt.step()
        wp.synchronize_device(device)
        t = time.perf_counter()
        for _ in range(a.steps):
            opt.step()
        wp.synchronize_device(device)
        return first, (time.perf_counter() - t) / a.steps

    base = None
    for n in a.batches:
        first, dt = time_batch(n, default_terms)
        if base is None:
            base = (n, dt / n)  # seconds per grasp-step at the first batch
            extra = "" if reference_terms is None else f" {'reference ms/step':>18} {'default x reference':>20}"
            print(f"{'batch':>6} {'first step s':>13} {'ms/step':>9} {'grasp-steps/s':>14} "
                  f"{'vs batch ' + str(n):>12}{extra}")
        line = f"{n:>6} {first:>13.2f} {dt * 1000:>9.2f} {n / dt:>14.0f} {base[1] / (dt / n):>11.2f}x"
        if reference_terms is not None:
            dt_reference = time_batch(n, reference_terms)[1]
            line += f" {dt_reference * 1000:>18.2f} {dt / dt_reference:>19.2f}x"
        print(line, flush=True)


if __name__ == "__main__":
    run_script(main)
