"""What Q1 costs per grasp on the host, and what its signed distances cost with Warp against trimesh, in one run.

    python benchmarks/q1_cost.py --objects mug,bottle,box --num 24

Q1 (``dgn_warp.contacts.grasp_q1``: the touching links' contacts, then Qhull) runs on the host for every validated
grasp (``dgn-warp validate``, ``eval``) and for every grasp the filter's closure test sees. Its contact search
asks for the signed distance of each candidate link's surface samples; these are answered by
``dgn_warp.mesh_query.MeshQuery`` (Warp's BVH query, on the CPU). The table gives, per object, on the grasps of
a short synthesis (``--steps``): Q1's time per grasp as it runs; the signed distances of the same posed samples
through trimesh's ``ProximityQuery`` (the baseline, what the search used before) and through ``MeshQuery``; and
their ratio. Q1 with trimesh's signed distances costs about "Q1 ms" + "trimesh ms" - "Warp ms".
"""

from __future__ import annotations

import time

from dgn_warp.cli.common import Parser, positive_int, run_script, seed_arg


def posed_samples(hand, grasps, obj, local, link_of):
    """Per grasp, the link surface samples (M, 3) [m] in the object frame that lie in the object's box padded by
    1 cm: the points the contact search asks signed distances of."""
    import numpy as np

    from dgn_warp.contacts import grasp_root_pose
    from dgn_warp.hands.kinematics import link_transforms

    lo, hi = obj.vertices.min(axis=0) - 0.011, obj.vertices.max(axis=0) + 0.011
    out = []
    for i in range(len(grasps)):
        R0, p0 = grasp_root_pose(grasps, i)
        R, p = link_transforms(hand, np.asarray(grasps.joint_positions[i], np.float64), R0, p0)
        world = np.einsum("mij,mj->mi", R[link_of], local) + p[link_of]
        out.append(world[np.all((world >= lo) & (world <= hi), axis=1)])
    return out


def main() -> None:
    ap = Parser(description=__doc__.split("\n")[0])
    ap.add_argument("--objects", default="mug,bottle,box")
    ap.add_argument("--hand", default="shadow")
    ap.add_argument("--num", type=positive_int, default=24, help="grasps per object")
    ap.add_argument("--steps", type=positive_int, default=1500, help="annealing steps of the synthesis")
    ap.add_argument("--seed", type=seed_arg, default=3)
    a = ap.parse_args()

    import numpy as np
    import warp as wp
    from trimesh.proximity import ProximityQuery

    wp.config.log_level = wp.LOG_WARNING
    from dgn_warp.annealing import AnnealingConfig
    from dgn_warp.config import SynthesisConfig
    from dgn_warp.contacts import grasp_q1, link_surface_samples
    from dgn_warp.devices import init_warp
    from dgn_warp.hands import load_hand
    from dgn_warp.mesh_query import MeshQuery
    from dgn_warp.objects import load_object
    from dgn_warp.pipeline.synthesizer import synthesize

    init_warp()
    hand = load_hand(a.hand)
    objects = {name: load_object(name) for name in a.objects.split(",")}
    local, link_of = link_surface_samples(hand)
    print(f"hand: {a.hand}   grasps per object: {a.num}   synthesis steps: {a.steps}   seed: {a.seed}   host: cpu")
    print(f"{'object':>8} {'faces':>6} {'points/grasp':>13} {'Q1 ms':>7} {'trimesh ms':>11} {'Warp ms':>8} "
          f"{'trimesh / Warp':>15}")
    for name, obj in objects.items():
        cfg = SynthesisConfig(num_grasps=a.num, seed=a.seed, annealing=AnnealingConfig(steps=a.steps))
        grasps = synthesize(hand, obj, cfg, device="cpu", progress=False).grasps
        grasp_q1(hand, grasps.subset(np.arange(1)), obj)  # first use: kernel load, trimesh caches
        t = time.perf_counter()
        grasp_q1(hand, grasps, obj)
        q1_ms = 1e3 * (time.perf_counter() - t) / len(grasps)
        pts = posed_samples(hand, grasps, obj, local, link_of)
        mesh = obj.trimesh
        pq, mq = ProximityQuery(mesh), MeshQuery(mesh.vertices, mesh.faces)
        pq.signed_distance(pts[0][:4]), mq.signed_distance(pts[0][:4])
        t = time.perf_counter()
        ref = [pq.signed_distance(x) for x in pts]
        tri_ms = 1e3 * (time.perf_counter() - t) / len(grasps)
        t = time.perf_counter()
        got = [mq.signed_distance(x) for x in pts]
        warp_ms = 1e3 * (time.perf_counter() - t) / len(grasps)
        worst = max((float(np.abs(r - g).max()) for r, g in zip(ref, got) if len(r)), default=0.0)
        print(f"{name:>8} {len(obj.faces):>6} {np.mean([len(x) for x in pts]):>13.0f} {q1_ms:>7.1f} {tri_ms:>11.1f} "
              f"{warp_ms:>8.1f} {tri_ms / max(warp_ms, 1e-9):>14.1f}x   (largest difference {1e6 * worst:.1f} um)",
              flush=True)


if __name__ == "__main__":
    run_script(main)
