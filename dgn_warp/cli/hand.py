"""``dgn-warp hand add|check|show``: onboard a hand from its URDF or MJCF (dgn_warp.hands.onboard), check a hand spec
(dgn_warp.hands.check) or draw it (dgn_warp.hand_view); check and show run through dgn_warp.cli.hand_inspect."""

from __future__ import annotations

import argparse
import math

from dgn_warp.cli.common import fmt_table, positive_int, seed_arg
from dgn_warp.errors import InputError


def add_hand_parser(sub) -> None:
    from dgn_warp.hands.onboard import FitShape, OnboardConfig

    d = OnboardConfig()
    h = sub.add_parser("hand", help="onboard a hand from its URDF or MJCF, check it or show it")
    hs = h.add_subparsers(dest="hand_command", required=True)
    a = hs.add_parser("add", help="write a hand spec for a URDF or MJCF hand (use it with --hand SPEC.json)",
                      formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    a.add_argument("file", help="the hand's URDF (.urdf) or MJCF (.xml)")
    a.add_argument("--name", required=True, help="the hand's name (stored in the spec and in grasp stages)")
    a.add_argument("--out", default=None, help="the spec to write (default: NAME.json)")
    a.add_argument("--fit-shape", choices=[f.value for f in FitShape], default=d.fit_shape.value,
                   help="primitive fitted to each collision mesh (and to the visual meshes of a link without "
                        "collision geometry)")
    a.add_argument("--open-fraction", type=float, default=d.open_fraction,
                   help="canonical flexion of the closing joints, as a fraction of their closing range")
    a.add_argument("--num-contacts", type=positive_int, default=d.num_contacts, help="contact candidates")
    a.add_argument("--no-palm-contacts", action="store_true", help="no contact candidates on the palm")
    a.add_argument("--seed", type=int, default=d.seed, help="seed of the candidate sampling")
    a.add_argument("--max-fit-parts", type=positive_int, default=d.max_fit_parts,
                   help="most parts a fitted primitive is cut into where it reaches into a non-adjacent link in the "
                        "canonical pose (1: never cut)")
    a.add_argument("--fit-overlap-tolerance", type=float, default=d.fit_overlap_tolerance, metavar="METRES",
                   help="overlap [m] between fitted primitives of non-adjacent links that is left uncut")
    a.add_argument("--object-scale", type=float, default=d.object_scale, metavar="METRES",
                   help="the object radius [m] synth, dataset and benchmarks/hands.py default to for this hand "
                        "(0.1: DexGraspNet's middle scale, sized for the ShadowHand)")
    a.add_argument("--pose", action="append", default=[], metavar="JOINT=RAD",
                   help="set one joint of the canonical pose (repeatable), e.g. to oppose a thumb")
    k = hs.add_parser("check", help="check a hand: FK against MuJoCo/yourdfpy, candidates on the surface, canonical "
                                    "pose free of self-penetration, joint limits and couplings (exit 1 on a failure)")
    k.add_argument("hand", help="a built-in hand name or a hand spec .json")
    k.add_argument("--poses", type=positive_int, default=16, help="random poses for the FK check (default: 16)")
    k.add_argument("--seed", type=seed_arg, default=0, help="seed of the random poses (default: 0)")
    w = hs.add_parser("show", help="write a PNG of a hand in its canonical pose from 3 views, with its contact "
                                   "candidates, penetration spheres and palm normal")
    w.add_argument("hand", help="a built-in hand name or a hand spec .json")
    w.add_argument("--out", default=None, help="the PNG to write; missing folders are created (default: NAME_hand.png)")
    w.add_argument("--tile", type=positive_int, default=320, help="size of each view [pixels] (default: 320)")


def cmd_hand(a) -> int:
    from dgn_warp.hands.onboard import FitShape, OnboardConfig, onboard, write_spec

    if a.hand_command != "add":
        from dgn_warp.cli.hand_inspect import run

        return run(a)
    if not 0 <= a.open_fraction <= 1:
        raise InputError("--open-fraction", f"must lie in [0, 1], got {a.open_fraction}")
    if not a.name or any(c in a.name for c in "/\\"):
        raise InputError("--name", f"'{a.name}' is not a usable hand name")
    if not (math.isfinite(a.object_scale) and 0 < a.object_scale <= 1):
        raise InputError("--object-scale", f"must be an object radius in (0, 1] m, got {a.object_scale}")
    if not 0 <= a.fit_overlap_tolerance <= 0.01:
        raise InputError("--fit-overlap-tolerance", f"must lie in [0, 0.01] m, got {a.fit_overlap_tolerance}")
    out = a.out or f"{a.name}.json"
    if not out.endswith(".json"):
        raise InputError(out, "a hand spec must be a .json file")
    overrides = []
    for item in a.pose:
        joint, _, value = item.rpartition("=")
        try:
            overrides.append((joint, float(value)))
        except ValueError:
            raise InputError(f"--pose {item}", "expected JOINT=RADIANS") from None
        if not joint:
            raise InputError(f"--pose {item}", "expected JOINT=RADIANS")
    config = OnboardConfig(fit_shape=FitShape(a.fit_shape), open_fraction=a.open_fraction,
                           num_contacts=a.num_contacts, palm_contacts=not a.no_palm_contacts, seed=a.seed,
                           max_fit_parts=a.max_fit_parts, fit_overlap_tolerance=a.fit_overlap_tolerance,
                           pose_overrides=tuple(overrides), object_scale=a.object_scale)
    spec = onboard(a.file, name=a.name, spec_path=out, config=config)
    write_spec(spec, out)
    g, d = spec["generated"], spec["onboarding"]["derived"]
    rows = [
        ("hand", f"{a.name}: {len(spec['canonical_pose'])} joints ({d['collapse_fixed']})"),
        ("collision", d["fitted_collision"]),
        ("palm normal", f"{spec['palm_normal']} ({d['palm_normal']})"),
        ("couplings", ", ".join(d["couplings"]) or "none"),
        ("generated", f"{len(g['contact_points'])} contact candidates on {len(set(g['contact_links']))} links, "
                      f"{len(g['sphere_radii'])} penetration spheres"),
        ("spec", f"{out} (use: dgn-warp synth --hand {out})"),
    ]
    print(fmt_table(rows))
    return 0
