"""Where a synthesis step's time goes: each kernel's share of the step.

    python benchmarks/step_profile.py --device cuda --batch 16384 --steps 20
    python benchmarks/step_profile.py --device cpu --batch 64 --steps 100 --warmup 3000

The batch first runs warm-up steps (on CUDA as a graph), so the hands reach the object and the work per kernel is
that of a real run. Then ``--steps`` steps are launched kernel by kernel and each launch is timed: on CUDA by
``wp.timing_begin`` (CUDA events), on the CPU by a wall-clock timer around ``wp.launch`` (a CPU launch runs to
completion before it returns; an adjoint launch is listed as "(adjoint)"). Kernels are summed by name over the timed
steps and printed per step, largest first, with each one's share of the kernel time and the step's wall time
measured in the same run beside it.
"""

from __future__ import annotations

import time

from dgn_warp.cli.common import Parser, device_arg, non_negative_int, positive_int, run_script


def timed_cpu_launches(wp, per_kernel: dict[str, list[float]]):
    """Wrap ``wp.launch`` so that every launch adds its wall time [ms] and a count to ``per_kernel[name]``; returns
    the function that undoes it."""
    launch = wp.launch

    def timed(kernel, *args, **kwargs):
        t = time.perf_counter()
        out = launch(kernel, *args, **kwargs)
        row = per_kernel.setdefault(kernel.key + (" (adjoint)" if kwargs.get("adjoint") else ""), [0.0, 0])
        row[0] += (time.perf_counter() - t) * 1e3
        row[1] += 1
        return out

    wp.launch = timed
    return lambda: setattr(wp, "launch", launch)


def main() -> None:
    ap = Parser(description=__doc__.split("\n")[0])
    ap.add_argument("--device", default="cuda", type=device_arg)
    ap.add_argument("--object", default="mug")
    ap.add_argument("--batch", type=positive_int, default=16384)
    ap.add_argument("--steps", type=positive_int, default=20, help="timed steps, launched kernel by kernel")
    ap.add_argument("--warmup", type=non_negative_int, default=300,
                    help="graph-replayed steps first, so the hands reach the object")
    a = ap.parse_args()

    import numpy as np
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    device = wp.get_device(a.device)
    from dgn_warp.annealing import Annealer, AnnealingConfig
    from dgn_warp.grasp_energy import GraspEnergy
    from dgn_warp.hand_arrays import HandArrays
    from dgn_warp.hands import load_hand
    from dgn_warp.initialization import PalmAnchors, initial_poses
    from dgn_warp.object_arrays import ObjectArrays
    from dgn_warp.objects import load_object
    from dgn_warp.random_streams import GraspKeys, Stream
    from dgn_warp.sampling import sample_surface_points
    from dgn_warp.warmup import compile_kernels

    hand = load_hand("shadow", visuals=False)
    obj = load_object(a.object)
    compile_kernels(device)
    n = a.batch
    energy = GraspEnergy(HandArrays.upload(hand, device),
                         ObjectArrays.upload(obj, sample_surface_points(obj, 2000), device), n)
    opt = Annealer(energy, AnnealingConfig(steps=6000))
    keys = GraspKeys.of(0, np.arange(n))
    opt.reset(initial_poses(hand, PalmAnchors.build(obj, n, seed=0), keys),
              keys.integers(Stream.INITIAL_CONTACTS, 4, len(hand.contact_link)), keys)
    for _ in range(a.warmup + 1):
        opt.step()
    wp.synchronize_device(device)
    t = time.perf_counter()
    for _ in range(a.steps):
        opt.step()
    wp.synchronize_device(device)
    graph_ms = (time.perf_counter() - t) / a.steps * 1e3

    opt.step(captured=False)  # the first eager launch of each kernel outside a graph, untimed
    wp.synchronize_device(device)
    per_kernel: dict[str, list[float]] = {}  # name: [ms summed over the timed steps, launches]
    if device.is_cuda:
        wp.timing_begin(cuda_filter=wp.TIMING_ALL)
    else:
        undo = timed_cpu_launches(wp, per_kernel)
    t = time.perf_counter()
    for _ in range(a.steps):
        opt.step(captured=False)
    wp.synchronize_device(device)
    eager_ms = (time.perf_counter() - t) / a.steps * 1e3
    if device.is_cuda:
        for r in wp.timing_end():
            row = per_kernel.setdefault(r.name, [0.0, 0])
            row[0] += r.elapsed
            row[1] += 1
    else:
        undo()
    per_kernel = {k: [ms / a.steps, count] for k, (ms, count) in per_kernel.items()}  # [ms] per step
    total = sum(ms for ms, _ in per_kernel.values())
    print(f"device: {device.name}   object: {a.object}   batch: {n}   warm-up steps: {a.warmup}   "
          f"timed steps: {a.steps}")
    graph = "as a CUDA graph" if device.is_cuda else "in the annealer's own loop"
    print(f"step wall time: {graph_ms:.2f} ms {graph}, {eager_ms:.2f} ms launched one by one; "
          f"timed activity: {total:.2f} ms per step")
    print(f"{'activity':<48} {'launches/step':>13} {'ms/step':>9} {'share':>7} {'ns/grasp':>9}")
    for name, (ms, count) in sorted(per_kernel.items(), key=lambda kv: -kv[1][0]):
        print(f"{name[:48]:<48} {count / a.steps:>13.1f} {ms:>9.3f} {100 * ms / total:>6.1f}% "
              f"{ms * 1e6 / n:>9.1f}")


if __name__ == "__main__":
    run_script(main)
