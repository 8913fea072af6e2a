"""The golden run: a short, fixed-seed CPU synthesis whose arrays are stored in tests/data/golden_mug.npz.

``python tests/golden.py`` rewrites the file; do that only for a change that is meant to alter results, and say so
in the commit. Refactors must leave the arrays bit-identical (tests/test_golden.py).

Bit-identity holds for one toolchain: the annealer is chaotic (a last-bit difference in one energy flips a
Metropolis decision and the trajectories part), and another Warp compiler or another trimesh sampler changes last
bits. The file therefore records the versions of the packages that produce the numbers (``TOOLCHAIN``).
"""

import os

import numpy as np

PATH = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data", "golden_mug.npz")
TOOLCHAIN = ("warp-lang", "numpy", "trimesh", "scipy")  # the packages whose versions the stored bits depend on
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


def toolchain() -> str:
    """``name==version`` of every package in TOOLCHAIN, one string."""
    import importlib.metadata

    return " ".join(f"{name}=={importlib.metadata.version(name)}" for name in TOOLCHAIN)


if __name__ == "__main__":
    os.makedirs(os.path.dirname(PATH), exist_ok=True)
    np.savez(PATH, toolchain=np.array(toolchain()), **golden_run())
    print(f"wrote {PATH}")
