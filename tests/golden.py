"""The golden run: a short, fixed-seed CPU synthesis whose arrays are stored in tests/data/golden_mug.npz.

``python tests/golden.py`` rewrites the file; do that only for a change that is meant to alter results, and say so
in the commit. Refactors must leave the arrays bit-identical (tests/test_golden.py).
"""

import os

import numpy as np

PATH = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data", "golden_mug.npz")
ARRAYS = ("root_position", "root_orientation", "joint_positions", "energy", "passed_filter", "contact_distance_max",
          "max_penetration")


def golden_run() -> dict[str, np.ndarray]:
    """8 ShadowHand grasps on the built-in mug, 300 steps, seed 3, on the CPU: every stored array and energy term."""
    import dgn_warp as dgn

    hand = dgn.load_hand("shadow", visuals=False)
    obj = dgn.load_object("mug", scale=0.1)
    config = dgn.SynthesisConfig(num_grasps=8, seed=3, annealing=dgn.AnnealingConfig(steps=300))
    g = dgn.synthesize(hand, obj, config, device="cpu", progress=False).grasps
    out = {name: np.asarray(getattr(g, name)) for name in ARRAYS}
    out.update({f"terms.{k}": np.asarray(v) for k, v in g.terms.items()})
    return out


if __name__ == "__main__":
    os.makedirs(os.path.dirname(PATH), exist_ok=True)
    np.savez(PATH, **golden_run())
    print(f"wrote {PATH}")
