"""Peak memory of synthesis on big meshes (CPU): peak RSS after each stage for closed spheres of 100k and 1M faces.

Each size runs in a fresh child process (peak RSS only grows, so a child per size keeps the sizes apart); the child
reports its peak after importing, after ``load_object`` (read, clean, repair checks, normalize), after
``synthesize`` (set-up: surface samples and the Warp mesh; initialization: the convex hull; a 2-step optimization)
and after writing the stage. The stage is the one ``dgn-warp synth`` writes.

    python benchmarks/mesh_memory.py                 # 100k and 1M faces
    python benchmarks/mesh_memory.py --faces 300000
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))


def _peak_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: KiB


def child(path: str) -> None:
    marks = {"import": _peak_mib()}
    t0 = time.perf_counter()
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    from dgn_warp.annealing import AnnealingConfig
    from dgn_warp.config import SynthesisConfig
    from dgn_warp.devices import init_warp
    from dgn_warp.hands import load_hand
    from dgn_warp.objects import load_object
    from dgn_warp.stages import write_grasp_stage
    from dgn_warp.pipeline.synthesizer import synthesize

    init_warp()
    hand = load_hand("shadow")
    marks["import"] = _peak_mib()
    obj = load_object(path, scale=0.1)
    marks["load_object"] = _peak_mib()
    result = synthesize(hand, obj, SynthesisConfig(num_grasps=2, annealing=AnnealingConfig(steps=2)), device="cpu",
                        progress=False)
    marks["synthesize"] = _peak_mib()
    out = os.path.join(os.path.dirname(path), "grasps.usda")
    write_grasp_stage(out, result.grasps, hand=hand, obj=obj)
    marks["write"] = _peak_mib()
    print(json.dumps({"faces": int(len(obj.faces)), "marks": marks, "seconds": time.perf_counter() - t0}))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--faces", type=int, nargs="+", default=[100_000, 1_000_000])
    ap.add_argument("--child", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        child(a.child)
        return
    sys.path.insert(0, os.path.join(HERE, "..", "tests"))
    import mesh_corpus

    print(f"{'faces':>9}  {'import':>8}  {'load_object':>11}  {'synthesize':>10}  {'write':>8}  {'wall':>7}"
          "   (peak RSS, MiB)")
    for n in a.faces:
        with tempfile.TemporaryDirectory() as d:
            path = mesh_corpus.large_sphere(d, n, "sphere.ply")
            p = subprocess.run([sys.executable, __file__, "--child", path], capture_output=True, text=True,
                               env=dict(os.environ))
            if p.returncode != 0:
                sys.exit(f"child for {n} faces failed:\n{p.stderr}")
            r = json.loads(p.stdout.strip().splitlines()[-1])
        m = r["marks"]
        print(f"{r['faces']:>9}  {m['import']:>8.0f}  {m['load_object']:>11.0f}  {m['synthesize']:>10.0f}  "
              f"{m['write']:>8.0f}  {r['seconds']:>6.1f}s", flush=True)


if __name__ == "__main__":
    main()
