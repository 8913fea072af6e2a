"""What every command shares: the argument parser's error contract and number types, output checks, the
summary table, messages to stderr, and reading a stage's grasps, hand and object back."""

from __future__ import annotations

import argparse
import os
import sys

from dgn_warp.energy_terms import DEFAULT_FC_FRICTION
from dgn_warp.errors import InputError

DEFAULT_OBJECT = "mug"
DEFAULT_NUM = 64
DEFAULT_STEPS = 6000
PROTOCOLS = ("dexgraspnet", "strict", "dexgraspbench")  # dgn_warp.validation.ValidationProtocol values


class Parser(argparse.ArgumentParser):
    """argparse with the CLI's error contract: one line naming the argument at fault, exit code 2 (argparse itself
    prints the whole usage block first)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not an integer") from None
    if v <= 0:
        raise argparse.ArgumentTypeError(f"'{text}' must be positive")
    return v


def seed_arg(text: str) -> int:
    """A random seed: any non-negative integer."""
    return non_negative_int(text)


def non_negative_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not an integer") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"'{text}' must be a non-negative integer")
    return v


def positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number") from None
    if not (v > 0 and v < float("inf")):
        raise argparse.ArgumentTypeError(f"'{text}' must be a positive finite number")
    return v


def non_negative_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number") from None
    if not (0 <= v < float("inf")):
        raise argparse.ArgumentTypeError(f"'{text}' must be a non-negative finite number")
    return v


def friction_or_off(text: str) -> float | None:
    """A friction coefficient (a positive number), or ``off`` (None), for ``--fc-friction``."""
    return None if text.strip().lower() == "off" else positive_float(text)


def add_penetration_options(parser: argparse.ArgumentParser) -> None:
    """The benchmark scripts' flags for the hand-surface penetration options, one definition for all of them:
    ``--pen-surface-weight W`` (``Penetration.surface_weight``) and ``--surface-gate``
    (``FilterConfig`` / ``ValidationConfig.hand_surface_samples``)."""
    parser.add_argument("--pen-surface-weight", type=non_negative_float, default=0.0, metavar="W",
                        help="what each hand surface sample inside the object counts in E_pen "
                             "(Penetration.surface_weight; default 0, off)")
    parser.add_argument("--surface-gate", action="store_true",
                        help="the penetration test of the filter and of validation also measures the hand's "
                             "surface samples (FilterConfig / ValidationConfig.hand_surface_samples)")


def add_force_closure_options(parser: argparse.ArgumentParser) -> None:
    """The benchmark scripts' flags for E_fc's gravity-load form (``ForceClosure.friction``), one definition for
    all of them: ``--fc-friction MU|off``, ``--fc-load L``, ``--fc-push-force N``, ``--fc-min-thickness M``, and
    ``--fc-weight W`` / ``--fc-filter-max X`` for the term's weight and filter threshold;
    :func:`force_closure_fields` turns them into ForceClosure fields."""
    parser.add_argument("--fc-friction", type=friction_or_off, default=DEFAULT_FC_FRICTION, metavar="MU|off",
                        help="E_fc also scores how well friction-cone forces (coefficient MU) hold the six gravity "
                             "loads (ForceClosure.friction; default: %(default)s; off: the reference's E_fc)")
    parser.add_argument("--fc-load", type=positive_float, default=None, metavar="L",
                        help="the gravity-load form's load per contact's largest push (ForceClosure.load)")
    parser.add_argument("--fc-push-force", type=positive_float, default=None, metavar="N",
                        help="the gravity-load form's largest push of one contact [N], against the object's weight "
                             "(ForceClosure.push_force; default: off, the load fixed at --fc-load pushes)")
    parser.add_argument("--fc-min-thickness", type=non_negative_float, default=None, metavar="M",
                        help="objects thinner than M [m] get no gravity-load part (ForceClosure.min_thickness; "
                             "default 0.03; 0: every object gets it)")
    parser.add_argument("--fc-weight", type=non_negative_float, default=None, metavar="W",
                        help="E_fc's weight in the energy (ForceClosure.weight; default 1)")
    parser.add_argument("--fc-filter-max", type=non_negative_float, default=None, metavar="X",
                        help="E_fc's filter threshold (ForceClosure.filter_max; default 0.2)")


def force_closure_fields(args: argparse.Namespace) -> dict:
    """The ForceClosure fields set by :func:`add_force_closure_options`' flags (the unset ones left out)."""
    fields = {"load": args.fc_load, "push_force": args.fc_push_force, "min_thickness": args.fc_min_thickness,
              "weight": args.fc_weight, "filter_max": args.fc_filter_max}
    return {"friction": args.fc_friction, **{k: v for k, v in fields.items() if v is not None}}


def positive_int_list(text: str) -> tuple[int, ...]:
    """A comma-separated list of positive integers ("8,16,32")."""
    parts = [t.strip() for t in text.split(",")]
    if not text.strip() or any(not t for t in parts):
        raise argparse.ArgumentTypeError(f"'{text}' is not a comma-separated list of integers")
    return tuple(positive_int(t) for t in parts)


def device_arg(text: str) -> str:
    """A device name ("cpu", "cuda", "cuda:N") that this machine has; the name itself is returned. Warp starts here,
    with its log level at warnings as in ``dgn-warp`` itself, so that a bad name is the only line printed."""
    import warp as wp

    from dgn_warp.devices import resolve_device

    wp.config.log_level = wp.LOG_WARNING
    try:
        resolve_device(text)
    except InputError as e:
        raise argparse.ArgumentTypeError(e.reason) from None
    return text


def run_script(main) -> None:
    """Run a script's ``main()`` (the benchmarks') under the CLI's error contract: a user mistake (an InputError,
    such as an object file that is not there) is one line on stderr and exit status 2, not a traceback."""
    try:
        main()
    except InputError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)


def default_out(object_arg: str) -> str:
    base = os.path.splitext(os.path.basename(object_arg))[0] or "object"
    return f"grasps_{base}.usda"


def check_out(path: str) -> str:
    """Refuse a bad output stage path before any work is done (the writer would refuse it only at the end)."""
    from dgn_warp.io_utils import check_writable
    from dgn_warp.stages.schema import stage_format

    stage_format(path)
    check_writable(path)
    return path


def warn(message: str) -> None:
    print(f"dgn-warp: warning: {message}", file=sys.stderr)


def notice(message: str) -> None:
    """A line before a long silence (a cold compile); on stderr, so stdout stays the summary."""
    print(message, file=sys.stderr, flush=True)


def seconds_per_grasp(seconds: float, n: int, what: str = "grasp") -> str:
    return f"{seconds:.1f} s" + (f" ({seconds / n:.2f} s per {what})" if n else "")


def fmt_table(rows: list[tuple[str, str]]) -> str:
    w = max(len(k) for k, _ in rows)
    return "\n".join(f"  {k:<{w}}  {v}" for k, v in rows)


def protocol_config(name: str):
    from dgn_warp.validation import protocol_config

    return protocol_config(name)


def protocol_note(name: str | None) -> str:
    """What eval's "sim %" and "strict %" columns mean for a stage validated under protocol ``name``."""
    if name is None:
        return "not recorded (validated before the protocol was stored)"
    if name not in PROTOCOLS:
        return f"{name} (unknown to this version)"
    c = protocol_config(name)
    field = "sim %" if c.protocol.success_field == "sim_success" else "strict %"
    return (f"{name}: its success is the {field} column (strict: < {100 * c.max_displacement:g} cm and "
            f"< {c.max_rotation_deg:g} deg in all 6 directions)")


def is_dataset_folder(path: str) -> bool:
    """A folder written by ``dgn-warp dataset`` (it holds the job records)."""
    return os.path.isdir(path) and os.path.isdir(os.path.join(path, "jobs"))


def check_stage_input(stage: str) -> None:
    from dgn_warp.stages.schema import stage_format

    if not os.path.exists(stage):
        raise InputError(stage, "no such file")
    if os.path.isdir(stage):
        raise InputError(stage, "is a directory, not a grasp stage")
    stage_format(stage)


def stage_inputs(path: str, hand_arg: str | None):
    """(GraspStage, HandModel) of the stage at ``path``: the hand is ``hand_arg`` if given, else the stage's own."""
    from dgn_warp.hands import load_hand
    from dgn_warp.stages import read_grasp_stage

    check_stage_input(path)
    stage = read_grasp_stage(path)
    hand = load_hand(hand_arg or stage.grasps.hand)
    if tuple(hand.joint_names) != tuple(stage.grasps.joint_names):
        raise InputError(path, f"its joint names do not match hand '{hand.name}' (pass --hand)")
    return stage, hand


def filter_unevaluated(grasps):
    """(N,) bool: grasps whose energy terms and filter were never computed (NaN), e.g. imported from a .npy."""
    import numpy as np

    from dgn_warp.energy_terms import ENERGY_TERMS

    return np.isnan(grasps.energy) & np.all([np.isnan(grasps.terms[t]) for t in ENERGY_TERMS], axis=0)
