"""The roofline floor of one grasp-step: floating-point operations and bytes, counted per kernel.

    python benchmarks/floor.py --measured 2.1e6 --peak-tflops 67 --bandwidth-tbs 3.35   # an H100 SXM

Counts are analytic, from the hand description and the problem sizes (2000 object points, the hand's primitives,
spheres and sphere pairs), with three measured fractions as parameters (on the mug, 64 grasps, steps 300 to 5000):
the (point, primitive) pairs inside the primitive's bounding sphere (--near-fraction, 1.0-1.1 %: E_pen's kernel
visits only those, found in a BVH over the points), the hand spheres that make a mesh query (--query-fraction,
2.8 % at step 5000: the sign grid proves 60 % clear and the clearances of earlier queries most of the rest), and the
sphere partners in runs on one link that E_spen's broad phase visits (--spen-visit-fraction, 7.7 %: 616 of 7988
list entries, 6.9 % of the 1403 runs). BVH queries, of the mesh and of the points, are counted as a fixed cost
per query (node visits x flops per visit), which makes them a lower bound. The floor is
max(flops / peak, bytes / bandwidth); the ratio is measured time over floor.
"""

from __future__ import annotations

import argparse

from dgn_warp.pose import pose_dim


def counts(hand, points: int = 2000, near_fraction: float = 0.01, n_contact: int = 4, bvh_visits: int = 24,
           query_fraction: float = 0.03, spen_visit_fraction: float = 0.077):
    from dgn_warp.hand_arrays import sphere_partner_groups, sphere_partners

    G = len(hand.geom_names)
    S = len(hand.sphere_radius)
    P2 = len(hand.sphere_pairs)
    L = hand.num_links
    J = hand.num_joints
    D = pose_dim(J)
    per = {}
    # forward kinematics: per link ~4 chain steps of (3x3 @ 3x3 = 45, Rodrigues ~40, mat-vec 15); backward ~2x
    per["forward_kinematics"] = (L * 4 * 100 * 3, L * (9 + 3) * 4 * 3)
    per["geom_frames+points"] = ((G * 60 + S * 18) * 3, (G + S) * 12 * 4 * 3)
    # reverse penetration, fused: per primitive one BVH box query over the object points; the points it returns (at
    # least the near ones) get the bound test (9 flops), transform (15), distance (~15) and gradient (~30)
    per["reverse_penetration"] = (G * (bvh_visits * 20 + points * near_fraction * 69), G * (48 + 48))
    # sphere penetration: per sphere the grid and clearance tests (~30 flops); for the few that query, one bounded
    # BVH closest-point query (visits x ~20 flops) and the gradient
    per["sphere_penetration"] = (S * (30 + query_fraction * (bvh_visits * 20 + 30)), S * (12 + 12 + 16 + 4))
    per["contact_points+distance"] = (n_contact * (bvh_visits * 20 + 60) * 3, n_contact * 40 * 3)
    # fused: each run of partners on one link tested against its bound (~10 flops), the pairs of the runs it
    # reaches tested from both of their spheres (~10 flops, the square root only for overlaps); the partner lists
    # are shared by all grasps (cached)
    start, partner = sphere_partners(hand.sphere_pairs, S)
    runs = len(sphere_partner_groups(start, partner, hand.sphere_link, hand.sphere_center, hand.sphere_radius)[1])
    per["self_penetration"] = (runs * 10 + P2 * 2 * spen_visit_fraction * 10, S * 12 * 2)
    per["joints+sum+optimizer"] = (J * 8 + D * 12, D * 4 * 8)
    return per


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--measured", type=float, default=None, help="measured grasp-steps per second")
    ap.add_argument("--peak-tflops", type=float, default=67.0, help="FP32 peak (H100 SXM: 67)")
    ap.add_argument("--bandwidth-tbs", type=float, default=3.35, help="memory bandwidth (H100 SXM: 3.35)")
    ap.add_argument("--near-fraction", type=float, default=0.01)
    ap.add_argument("--query-fraction", type=float, default=0.03)
    ap.add_argument("--spen-visit-fraction", type=float, default=0.077)
    a = ap.parse_args()
    from dgn_warp.hands import load_hand

    per = counts(load_hand("shadow", visuals=False), near_fraction=a.near_fraction, query_fraction=a.query_fraction,
                 spen_visit_fraction=a.spen_visit_fraction)
    flops = sum(f for f, _ in per.values())
    nbytes = sum(b for _, b in per.values())
    print(f"{'kernel':<24} {'flop':>10} {'bytes':>8}")
    for k, (f, b) in per.items():
        print(f"{k:<24} {f:>10.0f} {b:>8.0f}")
    print(f"{'total':<24} {flops:>10.0f} {nbytes:>8.0f}")
    t_c = flops / (a.peak_tflops * 1e12)
    t_m = nbytes / (a.bandwidth_tbs * 1e12)
    floor = max(t_c, t_m)
    print(f"floor: {floor * 1e9:.1f} ns per grasp-step ({'compute' if t_c >= t_m else 'memory'} bound), "
          f"i.e. {1 / floor:.3g} grasp-steps/s")
    if a.measured:
        print(f"measured: {a.measured:.3g} grasp-steps/s = {1e9 / a.measured:.1f} ns; "
              f"measured / floor = {1 / a.measured / floor:.1f}x")


if __name__ == "__main__":
    main()
