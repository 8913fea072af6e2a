"""The ``dgn-warp`` command line.

    dgn-warp synth [--object mug|PATH] [--hand shadow|SPEC.json] [--num N] [--steps K] [--out FILE.usda] [--validate]
    dgn-warp validate STAGE [--device cpu|cuda] [--all] [--protocol dexgraspnet|strict|dexgraspbench]
    dgn-warp eval STAGE [--sheet FILE.png]
    dgn-warp convert IN OUT        (stage <-> DexGraspNet .npy)
    dgn-warp dataset MESH_OR_DIR... --out DIR [--scales ...] [--grasps N] [--workers N|auto] [--ray ADDRESS]
    dgn-warp info
    dgn-warp hand add URDF|MJCF --name NAME [--out SPEC.json]
    dgn-warp hand check NAME|SPEC.json
    dgn-warp hand show NAME|SPEC.json [--out PNG]

User mistakes (missing or broken files, unknown hands or devices, bad numbers, an output that cannot be written)
print one line naming the thing at fault and exit with code 2, before any compute and leaving no output file
behind. Every command that writes creates missing parent folders of its output (when it writes, so a failed run
leaves none), and refuses, before any work, an output that is a directory or lies in a folder it cannot write.

One module per command (``synth``, ``validate``, ``evaluate`` for eval, ``convert``, ``dataset``, ``info``,
``hand``), each with its ``add_<command>_parser`` and ``cmd_<command>``; ``common`` holds what they share. This
module builds the parser and runs a command with the error contract and the signal handling. Commands call the
pipeline (``dgn_warp.pipeline``) and the stage layer below it, never the other way round.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import time

from dgn_warp.cli.common import Parser
from dgn_warp.cli.convert import add_convert_parser, cmd_convert
from dgn_warp.cli.dataset import add_dataset_parser, cmd_dataset
from dgn_warp.cli.evaluate import add_eval_parser, cmd_eval
from dgn_warp.cli.hand import add_hand_parser, cmd_hand
from dgn_warp.cli.info import add_info_parser, cmd_info
from dgn_warp.cli.synth import add_synth_parser, cmd_synth
from dgn_warp.cli.validate import add_validate_parser, cmd_validate
from dgn_warp.errors import InputError

COMMANDS = {"synth": cmd_synth, "validate": cmd_validate, "eval": cmd_eval, "convert": cmd_convert,
            "dataset": cmd_dataset, "info": cmd_info, "hand": cmd_hand}


def build_parser() -> argparse.ArgumentParser:
    # Defaults are written into the help text by hand: ArgumentDefaultsHelpFormatter appends "(default: None)"
    # even where the text already says what None means.
    ap = Parser(prog="dgn-warp", description="Dexterous grasp synthesis with NVIDIA Warp.")
    sub = ap.add_subparsers(dest="command", required=True)
    for add in (add_synth_parser, add_validate_parser, add_eval_parser, add_convert_parser, add_dataset_parser,
                add_info_parser, add_hand_parser):
        add(sub)
    return ap


class _Terminated(BaseException):
    """SIGTERM, raised in the main thread so that every ``finally`` runs (temporary outputs are removed)."""


def _on_sigterm(signum, frame):
    raise _Terminated()


def _interrupt_in_destructor(previous_hook):
    """A ``sys.unraisablehook`` for Ctrl-C or SIGTERM landing inside a destructor (a Warp array's ``__del__``).

    Python cannot raise out of a destructor: it prints "Exception ignored in ..." with a traceback and goes on, so
    the interrupt would be both noisy and lost. Instead the signal is sent again, a moment later from a helper
    thread (sent from here, its handler would run inside this hook and be ignored once more), and the handler
    raises in the main thread outside the destructor.
    """

    def resend(signum):
        time.sleep(0.05)
        os.kill(os.getpid(), signum)

    def hook(info):
        if isinstance(info.exc_value, (KeyboardInterrupt, _Terminated)):
            signum = signal.SIGINT if isinstance(info.exc_value, KeyboardInterrupt) else signal.SIGTERM
            threading.Thread(target=resend, args=(signum,), daemon=True).start()
        else:
            previous_hook(info)

    return hook


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    import warp as wp

    from dgn_warp.devices import init_warp

    wp.config.log_level = wp.LOG_WARNING  # compile times are reported in our own summary
    in_main_thread = threading.current_thread() is threading.main_thread()
    if in_main_thread:
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
        previous_hook = sys.unraisablehook
        sys.unraisablehook = _interrupt_in_destructor(previous_hook)
    try:
        init_warp()
        return COMMANDS[args.command](args)
    except InputError as e:
        print(f"dgn-warp: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("dgn-warp: interrupted", file=sys.stderr)
        return 130
    except _Terminated:
        print("dgn-warp: terminated", file=sys.stderr)
        return 143
    finally:
        if in_main_thread:
            signal.signal(signal.SIGTERM, previous)
            sys.unraisablehook = previous_hook

