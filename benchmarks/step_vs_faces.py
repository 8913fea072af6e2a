"""Time per optimizer step against the object's face count: the built-in mug against 3k- and 30k-face meshes, in
one run.

    python benchmarks/step_vs_faces.py --device cpu --num 32 --steps 300 --rounds 3

The meshes are made here, all loaded at 0.1 m like the mug:

- ``mug``: the built-in mug (1 920 faces);
- ``mug x16``: the same mug, Loop-subdivided twice (30 720 faces): the same shape with 16x the faces, so the
  ratio to ``mug`` is the face count's cost alone;
- ``sphere 3k`` / ``sphere 30k``: UV spheres with 2 % radial noise (3 000 and 30 000 faces), other shapes of
  about the two sizes the issue names.

Each round runs ``synthesize`` once per mesh, in turn (so background load on a shared machine falls on every
mesh alike); a mesh's ms/step is the median over the rounds of the optimizer's wall time divided by the steps
(the whole batch per step; set-up, the final evaluation and the first-use kernel compile are not in it: a tiny
warm-up run comes first). "x mug" is that median over the mug's, from the same run; "x mug (min)" the same
ratio of the fastest rounds, the figure least disturbed by other jobs on a shared machine.
"""

from __future__ import annotations

import os
import statistics
import tempfile

from dgn_warp.cli.common import Parser, device_arg, positive_int, run_script, seed_arg


def noisy_sphere(faces: int, noise: float, seed: int):
    """(vertices (V, 3), faces (F, 3)) of a UV sphere of radius 1 with about ``faces`` faces and radial noise of
    relative amplitude ``noise`` (watertight: only the radii change)."""
    import numpy as np
    import trimesh

    rings = max(3, int(round((faces / 4) ** 0.5)))  # a UV sphere of count [r, r] has about 4 r^2 faces
    m = trimesh.creation.uv_sphere(radius=1.0, count=[rings, rings])
    r = 1.0 + noise * np.random.default_rng(seed).uniform(-1, 1, len(m.vertices))
    return np.asarray(m.vertices) * r[:, None], np.asarray(m.faces)


def meshes(folder: str):
    """[(label, ObjectAsset)] of the benchmark's meshes."""
    import numpy as np
    import trimesh

    from dgn_warp.objects import load_object

    mug = load_object("mug", scale=0.1)
    out = [("mug", mug)]
    v, f = np.asarray(mug.vertices, np.float64), np.asarray(mug.faces)
    for _ in range(2):
        v, f = trimesh.remesh.subdivide_loop(v, f, iterations=1)
    items = [("mug x16", v, f)]
    items += [(f"sphere {k}k", *noisy_sphere(1000 * k, 0.02, seed=k)) for k in (3, 30)]
    for label, v, f in items:
        path = os.path.join(folder, label.replace(" ", "_") + ".stl")
        trimesh.Trimesh(v, f, process=False).export(path)
        out.append((label, load_object(path, scale=0.1)))
    return out


def main() -> None:
    ap = Parser(description=__doc__.split("\n")[0])
    ap.add_argument("--device", default="cpu", type=device_arg)
    ap.add_argument("--num", type=positive_int, default=32)
    ap.add_argument("--steps", type=positive_int, default=300)
    ap.add_argument("--rounds", type=positive_int, default=3)
    ap.add_argument("--seed", type=seed_arg, default=0)
    a = ap.parse_args()

    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    from dgn_warp.annealing import AnnealingConfig
    from dgn_warp.config import SynthesisConfig
    from dgn_warp.hands import load_hand
    from dgn_warp.pipeline.synthesizer import synthesize

    hand = load_hand("shadow", visuals=False)
    with tempfile.TemporaryDirectory() as folder:
        objs = meshes(folder)
    cfg = SynthesisConfig(num_grasps=a.num, seed=a.seed, annealing=AnnealingConfig(steps=a.steps))
    warm = SynthesisConfig(num_grasps=2, annealing=AnnealingConfig(steps=2))
    for _, obj in objs:
        synthesize(hand, obj, warm, device=a.device, progress=False)
    name = wp.get_device(a.device).name if wp.get_device(a.device).is_cuda else f"cpu ({os.cpu_count()} cores)"
    print(f"device: {name}   grasps: {a.num}   steps: {a.steps}   rounds: {a.rounds}   seed: {a.seed}")
    times: dict[str, list[float]] = {label: [] for label, _ in objs}
    for _ in range(a.rounds):
        for label, obj in objs:
            r = synthesize(hand, obj, cfg, device=a.device, progress=False)
            times[label].append(1000.0 * r.timings["optimize"] / a.steps)
    base, base_min = statistics.median(times["mug"]), min(times["mug"])
    print(f"{'mesh':>11} {'faces':>7} {'ms/step':>8} {'min':>7} {'max':>7} {'x mug':>6} {'x mug (min)':>11}")
    for label, obj in objs:
        t = times[label]
        med = statistics.median(t)
        print(f"{label:>11} {len(obj.faces):>7} {med:>8.2f} {min(t):>7.2f} {max(t):>7.2f} {med / base:>6.2f} "
              f"{min(t) / base_min:>11.2f}",
              flush=True)


if __name__ == "__main__":
    run_script(main)
