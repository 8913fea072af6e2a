"""``dgn-warp validate``: simulate a stage's grasps in Newton (and score Q1) through the pipeline's Validator, and
write the results into the stage."""

from __future__ import annotations

import time

from dgn_warp.cli.common import (PROTOCOLS, check_stage_input, filter_unevaluated, fmt_table, notice, positive_float,
                                 protocol_config, seconds_per_grasp, stage_inputs, warn)


def add_validate_parser(sub) -> None:
    """The ``validate`` subcommand's arguments."""
    v = sub.add_parser("validate", help="simulate a stage's grasps in Newton and write the results into it")
    v.add_argument("stage", help="a grasp stage written by dgn-warp synth")
    v.add_argument("--device", default="cpu", help="cpu, cuda or cuda:N (default: %(default)s)")
    v.add_argument("--hand", default=None, help="hand spec, when the stage's hand is not a built-in one")
    v.add_argument("--all", action="store_true",
                   help="validate every grasp (default: those that passed the filter, and those whose filter was "
                        "never evaluated, e.g. imported from a .npy)")
    v.add_argument("--mu", type=positive_float, default=1.0, help="friction coefficient for Q1 (default: %(default)s)")
    v.add_argument("--protocol", choices=PROTOCOLS, default="dexgraspnet",
                   help="dexgraspnet: the reference's test, success = the object still touches the hand; strict: the "
                        "same simulation, success = it moved < 2 cm and turned < 15 deg; dexgraspbench: "
                        "DexGraspBench/BODex's test (100 g, friction 0.6, pregrasp -> grasp -> squeeze, 2 s under 1 N "
                        "per direction), success = < 5 cm and < 15 deg. Both criteria are stored either way "
                        "(default: %(default)s)")
    v.add_argument("--quiet", action="store_true", help="no progress bar")


def validation_rows(g, mask, selected_as: str, seconds: float, config) -> list[tuple[str, str]]:
    """Summary rows of a validation of the grasps in ``mask`` under ``config`` (a ValidationConfig): how many were
    simulated, how many skipped and why, and the success counts over the simulated ones (eval's "validated" row
    counts the same grasps); the protocol's own success first."""
    import numpy as np

    from dgn_warp.metrics import format_rate

    limit_mm = 1000 * config.max_penetration
    n = int(mask.sum())
    simulated = mask & np.isfinite(g.object_displacement)
    n_sim = int(simulated.sum())
    penetrating = mask & ~simulated & (g.max_penetration > config.max_penetration)
    unusable = mask & ~simulated & ~penetrating
    skipped = []
    if penetrating.any():
        skipped.append(f"{int(penetrating.sum())} for penetration over {limit_mm:g} mm")
    if unusable.any():
        skipped.append(f"{int(unusable.sum())} for a non-finite pose")
    skip_text = f"; skipped {', '.join(skipped)}, counted as failures" if skipped else ""
    if n == 0:
        return [("validated", f"none (no grasp {selected_as})")]

    def rate(flags):
        return format_rate(int((flags & simulated).sum()), n_sim, counted=" simulated") if n_sim else "-"

    proto = config.protocol
    moved = f"< {100 * config.max_displacement:g} cm and < {config.max_rotation_deg:g} deg"
    success = "object still touches the hand" if proto.success_field == "sim_success" else moved
    return [
        ("validated", f"{n_sim} of {n} simulated ({selected_as}){skip_text}"),
        ("protocol", f"{proto.value} (success: {success}, in all 6 directions)"),
        ("success", rate(getattr(g, proto.success_field))),
        ("paper criterion", rate(g.sim_success)),
        ("strict criterion", rate(g.sim_success_strict) + ("" if proto.value == "dexgraspbench" else f" ({moved})")),
        ("time: validate", seconds_per_grasp(seconds, n_sim, "simulated grasp")),
    ]


def validate_and_score(hand, obj, grasps, mask, device, config, progress=True, mu=1.0):
    """The pipeline's validation and Q1 (``mu``: its friction coefficient) of the grasps in ``mask``, under
    ``config`` (a ValidationConfig); says so first when Newton's kernels will be compiled. Returns the
    ValidationResult."""
    import numpy as np

    from dgn_warp.pipeline.validator import Validator
    from dgn_warp.validation import ValidationSolver
    from dgn_warp.warmup import packages_cached

    validator = Validator(hand, obj, config, device=device, q1_friction=mu)
    kind = validator.solver_for(int(np.sum(mask)))
    packages = ("newton", "mujoco_warp") if kind is ValidationSolver.MUJOCO_WARP else ("newton",)
    if not packages_cached(packages):
        notice("compiling Newton's kernels, first run only (up to a minute)")
    return validator.validate(grasps, mask=mask, progress=progress)


def cmd_validate(a) -> int:
    import numpy as np

    from dgn_warp.devices import resolve_device
    from dgn_warp.io_utils import check_writable
    from dgn_warp.stages import write_validation

    check_stage_input(a.stage)
    check_writable(a.stage)  # the results go into the stage: refuse a read-only one before simulating
    device = resolve_device(a.device)
    stage, hand = stage_inputs(a.stage, a.hand)
    grasps, obj = stage.grasps, stage.obj
    if len(grasps) == 0:
        warn(f"{a.stage} holds no grasps; nothing to validate")
        return 0
    if a.all:
        mask, selected_as = np.ones(len(grasps), bool), "every grasp"
    else:
        unevaluated = filter_unevaluated(grasps)
        mask = grasps.passed_filter | unevaluated
        selected_as = "those that passed the filter"
        if unevaluated.any():
            selected_as = (f"{int(grasps.passed_filter.sum())} that passed the filter, {int(unevaluated.sum())} "
                           "never filtered")
        if not mask.any():
            warn(f"none of the {len(grasps)} grasps in {a.stage} passed the filter, so none was validated "
                  "(--all validates every grasp)")
            return 0
    t = time.perf_counter()
    config = protocol_config(a.protocol)
    out = validate_and_score(hand, obj, grasps, mask, device, config, progress=not a.quiet, mu=a.mu).grasps
    dt = time.perf_counter() - t
    write_validation(a.stage, out, protocol=config.protocol.value)
    print(fmt_table([*validation_rows(out, mask, selected_as, dt, config), ("stage", a.stage)]))
    return 0
