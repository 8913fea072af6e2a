"""Dataset throughput against the number of workers: the same small dataset built from scratch once per count.

    python benchmarks/dataset_throughput.py                                   # CPU: 1 and 2 workers
    python benchmarks/dataset_throughput.py --device cuda --workers 1,2,4,8 --validate

Each row is a fresh `dgn-warp dataset` run (library call, same code path as the CLI) into an empty folder, timed
from the call to the last job, worker start-up included. Objects: the built-in ones, then trimesh primitives, to
``--objects``. The last column checks that every row wrote the same stages as the first (bit-identical on the
CPU; on CUDA, atomics make the sums order-dependent, so there it can say no). "cores got" is the worker processes'
CPU time over the wall time: on a machine shared with other work it shows how much of the asked-for parallelism
the run actually received, and "load" is the 1-minute load average when the row ended.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import resource
import sys
import tempfile
import time

from dgn_warp.cli.common import Parser, device_arg, positive_int, positive_int_list, run_script, seed_arg


def _objects(count: int, folder: str) -> list[str]:
    import trimesh

    from dgn_warp.objects import builtin_objects

    names = list(builtin_objects())[:count]
    extra = [("capsule", lambda: trimesh.creation.capsule(height=1.0, radius=0.4)),
             ("cone", lambda: trimesh.creation.cone(radius=0.6, height=1.0)),
             ("icosphere", lambda: trimesh.creation.icosphere(subdivisions=2)),
             ("brick", lambda: trimesh.creation.box(extents=(1.0, 0.5, 0.3))),
             ("annulus", lambda: trimesh.creation.annulus(r_min=0.3, r_max=0.6, height=0.3))]
    for name, make in extra[: max(0, count - len(names))]:
        path = os.path.join(folder, f"{name}.obj")
        make().export(path)
        names.append(path)
    if len(names) < count:
        sys.exit(f"only {len(names)} objects available")
    return names


def _stage_digest(run) -> str:
    h = hashlib.sha256()
    for rid in sorted(run.records):
        h.update(str(run.records[rid].get("stage_sha256")).encode())
    return h.hexdigest()


def main() -> None:
    ap = Parser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--device", default="cpu", type=device_arg, help="cpu or cuda (one worker per GPU up to the count)")
    ap.add_argument("--workers", type=positive_int_list, default="1,2", help="worker counts, comma-separated")
    ap.add_argument("--objects", type=positive_int, default=8)
    ap.add_argument("--scales", default="0.06,0.1")
    ap.add_argument("--grasps", type=positive_int, default=32, help="grasps per (object, scale)")
    ap.add_argument("--steps", type=positive_int, default=1000)
    ap.add_argument("--validate", action="store_true", help="validate in Newton; then validated grasps/s is the rate")
    ap.add_argument("--seed", type=seed_arg, default=0)
    a = ap.parse_args()

    import warp as wp

    wp.config.quiet = True
    wp.config.log_level = wp.LOG_WARNING
    from dgn_warp.dataset.build import build_dataset
    from dgn_warp.dataset.config import DatasetConfig, RunnerConfig
    from dgn_warp.dataset.inputs import parse_scales
    from dgn_warp.devices import resolve_device
    from dgn_warp.warmup import compile_kernels

    device = resolve_device(a.device)
    compile_kernels(device)  # a cold kernel cache would otherwise be charged to the first row
    counts = list(a.workers)
    config = DatasetConfig(scales=parse_scales(a.scales), grasps=a.grasps, steps=a.steps, seed=a.seed,
                           validate=a.validate)
    rows = []
    with tempfile.TemporaryDirectory(prefix="dgn-dataset-bench-") as tmp:
        objects = _objects(a.objects, tmp)
        for workers in counts:
            out = os.path.join(tmp, f"w{workers}")
            cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
            t = time.perf_counter()
            run = build_dataset(objects, config, out, RunnerConfig(workers=workers, device=a.device, progress=False))
            wall = time.perf_counter() - t
            cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)  # the pool's workers, joined by now
            cpu = (cpu1.ru_utime - cpu0.ru_utime) + (cpu1.ru_stime - cpu0.ru_stime)
            done = [r for r in run.ran if r["status"] == "done"]
            failed = [r for r in run.ran if r["status"] != "done"]
            if failed:
                sys.exit(f"{len(failed)} jobs failed, e.g. {failed[0]['job']}: {failed[0].get('reason')}")
            rows.append(dict(workers=workers, wall=wall, jobs=len(done), grasps=sum(r["grasps"] for r in done),
                             kept=sum(r["kept"] for r in done),
                             valid=sum(r["validated_strict"] or 0 for r in done),
                             job_s=sum(r["seconds"] for r in done) / max(len(done), 1), digest=_stage_digest(run),
                             cores=cpu / wall, load=os.getloadavg()[0]))
            print(f"  {workers} workers: {wall:.1f} s", file=sys.stderr, flush=True)

    rate_key = "valid" if a.validate else "kept"
    name = device.name if device.is_cuda else f"cpu ({len(os.sched_getaffinity(0))} cores)"
    print(f"device: {name}   {a.objects} objects x {len(config.scales)} scales x {a.grasps} grasps, "
          f"{a.steps} steps{', validated' if a.validate else ''}")
    print(f"{'workers':>7} {'wall s':>8} {'s/job':>6} {'grasps/s':>9} {rate_key + ' grasps/s':>15} "
          f"{'vs ' + str(counts[0]) + ' worker':>12} {'cores got':>9} {'load':>5} {'same stages':>12}")
    # the ratio compares the rate of kept (or validated) grasps; where the first row kept none, that of all grasps
    ratio_key = rate_key if rows[0][rate_key] else "grasps"
    for r in rows:
        rate = r[rate_key] / r["wall"]
        ratio = (r[ratio_key] / r["wall"]) / (rows[0][ratio_key] / rows[0]["wall"])
        print(f"{r['workers']:>7} {r['wall']:>8.1f} {r['job_s']:>6.2f} {r['grasps'] / r['wall']:>9.2f} {rate:>15.3f} "
              f"{ratio:>11.2f}x {r['cores']:>9.2f} {r['load']:>5.1f} "
              f"{'yes' if r['digest'] == rows[0]['digest'] else 'NO':>12}")


if __name__ == "__main__":
    run_script(main)
