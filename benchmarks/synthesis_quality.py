"""Synthesis quality per object: share passing the filter, why the others fail, mean E_fc, contact distance,
penetration, and the time per optimizer step.

    python benchmarks/synthesis_quality.py --device cpu --objects mug,bottle --num 64 --steps 3000
    python benchmarks/synthesis_quality.py --objects thin --num 16 --steps 1000     # the thin and flat shapes
    python benchmarks/synthesis_quality.py --objects builtin --validate              # + the three protocols
    python benchmarks/synthesis_quality.py --objects thin --validate --fc-force-ratio 3   # an energy option

The option flags (``--fc-force-ratio``, ``--fc-torque-radius``, ``--fc-friction``, ``--fc-load``,
``--fc-push-force``, ``--fc-weight``, ``--fc-filter-max``, ``--pen-point-area``, ``--pen-surface-weight``,
``--distinct-contacts``, ``--refine-steps``, ``--refine-step-size``, ``--refine-distance-weight``,
``--snap-probability``) set the matching fields of ``ForceClosure``, ``Penetration`` and ``AnnealingConfig``; all
are off by default but ``--fc-friction`` (0.5, the gravity form; ``off``: the reference's E_fc). ``--surface-gate``
sets ``hand_surface_samples`` in ``FilterConfig`` and in every protocol's ``ValidationConfig`` (off by default).

With ``--validate`` the grasps that pass the filter are validated under the three protocols of
``dgn-warp validate --protocol`` and printed side by side, as % of the kept grasps: ``dgn`` (DexGraspNet's
criterion: the object still touches the hand in all 6 directions), ``strict`` (our 2 cm / 15 deg, the same
simulation) and ``dgb`` (DexGraspBench/BODex's physics and 5 cm / 15 deg test, a second simulation). "strict fails
+x..-z" counts, over the kept grasps that fail strict, how many fail each gravity direction.

Figures are over the grasps that pass the filter (the ones a dataset keeps); "all" columns cover every grasp.
Contact distance is each grasp's largest |signed distance| over its contacts; penetration is each grasp's deepest
object point inside the hand (or hand sphere or hand surface sample inside the object). "failing terms" counts, over the grasps that fail
the filter, how many fail each term (``dgn_warp.metrics.failure_breakdown``; a grasp may fail several):
cd = contact distance, pen = penetration, fc = E_fc, spen = E_spen, jnt = E_joints. "ms/step" is the optimizer's
wall time divided by the steps (the whole batch per step).

Besides the built-in objects (``dgn-warp info``; ``builtin`` = all six), ``--objects`` takes these thin and flat
shapes, built here in metres and loaded at their own size (``thin`` = all five):

- ``plate3mm``: a disc 12 cm across and 3 mm thick;
- ``bowl``: a shallow bowl, a 3 mm spherical shell (radius 12 cm) cut 2.5 cm deep, ~14 cm across;
- ``cup``: a cup 8 cm across and 10 cm tall with 1.5 mm walls and a 2 mm base;
- ``rod5mm``: a rod 5 mm thick and 15 cm long;
- ``flatbox``: a box 12 x 8 x 1.5 cm.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time

from dgn_warp.cli.common import (Parser, add_force_closure_options, add_penetration_options, device_arg,
                                 force_closure_fields, non_negative_int, positive_int, run_script, seed_arg)

THIN_SHAPES = ("plate3mm", "bowl", "cup", "rod5mm", "flatbox")
BUILTIN = ("mug", "bottle", "plate", "box", "cylinder", "sphere")
GROUPS = {"thin": THIN_SHAPES, "builtin": BUILTIN}


def thin_shape(name: str):
    """(vertices (V, 3) [m], faces (F, 3)) of one of THIN_SHAPES, watertight (manifold3d CSG)."""
    import numpy as np
    from manifold3d import Manifold

    if name == "plate3mm":
        m = Manifold.cylinder(0.003, 0.06, 0.06, 96)
    elif name == "bowl":
        r, t, depth = 0.12, 0.003, 0.025
        shell = Manifold.sphere(r, 128) - Manifold.sphere(r - t, 128)
        m = shell ^ Manifold.cube((2 * r, 2 * r, depth)).translate((-r, -r, -r))  # the bottom 2.5 cm of the shell
    elif name == "cup":
        m = Manifold.cylinder(0.10, 0.04, 0.04, 96) - Manifold.cylinder(0.10, 0.0385, 0.0385, 96).translate(
            (0.0, 0.0, 0.002))
    elif name == "rod5mm":
        m = Manifold.cylinder(0.15, 0.0025, 0.0025, 24)
    elif name == "flatbox":
        m = Manifold.cube((0.12, 0.08, 0.015))
    else:
        raise KeyError(name)
    mesh = m.to_mesh64()
    return (np.asarray(mesh.vert_properties, np.float64)[:, :3], np.asarray(mesh.tri_verts, np.int32))


def load(name: str, folder: str):
    """A built-in object at 0.1 m, or a thin shape at its own size (scale = its bounding-box-centred radius)."""
    import numpy as np
    import trimesh

    from dgn_warp.objects import load_object

    if name not in THIN_SHAPES:
        return load_object(name)
    v, f = thin_shape(name)
    centre = 0.5 * (v.min(0) + v.max(0))
    path = os.path.join(folder, f"{name}.stl")
    trimesh.Trimesh(v, f, process=False).export(path)
    return load_object(path, scale=float(np.linalg.norm(v - centre, axis=1).max()))


def main() -> None:
    ap = Parser(description=__doc__.split("\n")[0])
    ap.add_argument("--device", default="cpu", type=device_arg)
    ap.add_argument("--objects", default="mug,bottle",
                    help="comma-separated; 'thin' = " + ",".join(THIN_SHAPES) + ", 'builtin' = " + ",".join(BUILTIN))
    ap.add_argument("--num", type=positive_int, default=64)
    ap.add_argument("--steps", type=positive_int, default=3000)
    ap.add_argument("--seed", type=seed_arg, default=0)
    ap.add_argument("--validate", action="store_true", help="validate the kept grasps under the three protocols")
    ap.add_argument("--fc-torque-radius", action="store_true",
                    help="E_fc's torque divided by the object radius (ForceClosure.torque_radius)")
    ap.add_argument("--pen-point-area", type=float, default=None, metavar="M2",
                    help="E_pen's object points as an area integral, this area per point (Penetration.point_area); "
                         "5.17e-5 is the built-in mug's")
    add_penetration_options(ap)
    add_force_closure_options(ap)
    ap.add_argument("--fc-force-ratio", type=float, default=None, metavar="R",
                    help="E_fc's contact forces free in [1, R] (ForceClosure.force_ratio)")
    ap.add_argument("--distinct-contacts", action="store_true",
                    help="contacts drawn without replacement (AnnealingConfig.distinct_contacts)")
    ap.add_argument("--refine-steps", type=non_negative_int, default=0, metavar="K",
                    help="K final gradient steps with the contacts held (AnnealingConfig.refine_steps)")
    ap.add_argument("--refine-step-size", type=float, default=None, metavar="S",
                    help="the refinement's step (AnnealingConfig.refine_step_size)")
    ap.add_argument("--snap-probability", type=float, default=0.0, metavar="P",
                    help="chance per step that each contact is proposed at its link's candidate nearest the object "
                         "(AnnealingConfig.snap_probability)")
    ap.add_argument("--refine-distance-weight", type=float, default=1.0, metavar="F",
                    help="factor on E_dis's weight during the refinement (AnnealingConfig.refine_distance_weight)")
    ap.add_argument("--pinch-roll", type=float, default=0.0, metavar="F",
                    help="share of grasps rolled so that thumb and fingers oppose across the object's thinnest "
                         "extent (InitConfig.pinch_roll)")
    a = ap.parse_args()

    import numpy as np
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    from dgn_warp.annealing import AnnealingConfig
    from dgn_warp.config import SynthesisConfig
    from dgn_warp.filter import FilterConfig
    from dgn_warp.hands import load_hand
    from dgn_warp.initialization import InitConfig
    from dgn_warp.metrics import failure_breakdown
    from dgn_warp.pipeline.synthesizer import synthesize

    import dataclasses

    from dgn_warp.energy_terms import DEFAULT_TERMS, ForceClosure, Penetration

    options = {ForceClosure: {"torque_radius": a.fc_torque_radius, "force_ratio": a.fc_force_ratio,
                              **force_closure_fields(a)},
               Penetration: {"point_area": a.pen_point_area, "surface_weight": a.pen_surface_weight}}
    refine = {"refine_steps": a.refine_steps, "refine_distance_weight": a.refine_distance_weight}
    if a.refine_step_size is not None:
        refine["refine_step_size"] = a.refine_step_size
    try:  # the configs check their own fields: an option out of range is a usage error, not a traceback
        energy_terms = tuple(dataclasses.replace(t, **options.get(type(t), {})) for t in DEFAULT_TERMS)
        annealing_config = AnnealingConfig(steps=a.steps, distinct_contacts=a.distinct_contacts,
                                           snap_probability=a.snap_probability, **refine)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)  # one line, exit status 2 as for a usage error
        sys.exit(2)
    names = [n for item in a.objects.split(",") for n in GROUPS.get(item, (item,))]
    hand = load_hand("shadow", visuals=False)
    header = (f"device: {a.device}   grasps: {a.num}   steps: {a.steps}   seed: {a.seed}   "
              f"distinct contacts: {a.distinct_contacts}   snap: {a.snap_probability}   refine: {refine}   "
              f"pinch roll: {a.pinch_roll}   terms: {energy_terms}")
    head = (f"{'object':>9} {'size cm':>14} {'pass %':>7} {'failing terms (cd/pen/fc/spen/jnt)':>35} {'E_fc':>7} "
            f"{'contact mm':>11} {'max pen mm':>11} {'E_fc all':>9} {'ms/step':>8} {'time s':>7}")
    if a.validate:
        head += f" {'kept':>5} {'dgn %':>6} {'strict %':>8} {'dgb %':>6} {'strict fails +x/-x/+y/-y/+z/-z':>31}"
    with tempfile.TemporaryDirectory() as folder:
        objects = {name: load(name, folder) for name in names}  # a bad name fails here, before any output
        print(header)
        print(head)
        for name, obj in objects.items():
            size = " x ".join(f"{100 * d:.1f}" for d in np.ptp(obj.vertices, axis=0))
            cfg = SynthesisConfig(num_grasps=a.num, seed=a.seed, init=InitConfig(pinch_roll=a.pinch_roll),
                                  annealing=annealing_config, terms=energy_terms,
                                  filter=FilterConfig(hand_surface_samples=a.surface_gate))
            t = time.perf_counter()
            result = synthesize(hand, obj, cfg, device=a.device, progress=False)
            dt = time.perf_counter() - t
            g = result.grasps
            p = g.passed_filter
            b = failure_breakdown(g).filter_terms
            terms = "/".join(str(b[k]) for k in ("contact distance", "penetration", "E_fc", "E_spen", "E_joints"))
            sel = p if p.any() else np.zeros_like(p)
            f = lambda x: float(np.mean(x[sel])) if sel.any() else float("nan")  # noqa: E731
            mx = float(np.max(g.max_penetration[sel])) if sel.any() else float("nan")
            ms = 1000 * result.timings["optimize"] / a.steps
            row = (f"{name:>9} {size:>14} {100 * p.mean():>7.1f} {terms:>35} {f(g.terms['E_fc']):>7.3f} "
                   f"{1000 * f(g.contact_distance_max):>11.2f} {1000 * mx:>11.2f} "
                   f"{float(np.mean(g.terms['E_fc'])):>9.3f} {ms:>8.1f} {dt:>7.1f}")
            if a.validate:
                row += " " + protocol_cells(hand, obj, g, a.device, a.surface_gate)
            print(row, flush=True)


def protocol_cells(hand, obj, grasps, device, surface_gate: bool = False) -> str:
    """The validation columns of one row: kept count, % of the kept grasps succeeding under each protocol, and
    the strict failures per gravity direction."""
    import numpy as np

    from dgn_warp.metrics import failure_breakdown
    from dgn_warp.convex_parts import convex_decomposition
    from dgn_warp.pipeline.validator import validate_grasps
    from dgn_warp.validation import ValidationConfig, ValidationProtocol, protocol_config

    kept = np.asarray(grasps.passed_filter, dtype=bool)
    if not kept.any():
        return f"{0:>5} {'-':>6} {'-':>8} {'-':>6} {'-':>31}"
    base = ValidationConfig(hand_surface_samples=surface_gate)
    parts = convex_decomposition(obj, threshold=base.coacd_threshold, max_parts=base.coacd_max_parts)
    dgn = validate_grasps(hand, obj, grasps, config=base, device=device, progress=False, mask=kept,
                          object_parts=parts)
    dgb = validate_grasps(hand, obj, grasps,
                          config=protocol_config(ValidationProtocol.DEXGRASPBENCH, hand_surface_samples=surface_gate),
                          device=device, progress=False, mask=kept, object_parts=parts)
    pct = lambda ok: 100.0 * float(np.mean(np.asarray(ok)[kept]))  # noqa: E731
    dirs = failure_breakdown(dgn).strict_directions
    dirs = "/".join(str(c) for c in dirs) if dirs is not None else "-"
    return (f"{int(kept.sum()):>5} {pct(dgn.sim_success):>6.1f} {pct(dgn.sim_success_strict):>8.1f} "
            f"{pct(dgb.sim_success_strict):>6.1f} {dirs:>31}")


if __name__ == "__main__":
    run_script(main)
