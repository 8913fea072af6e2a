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
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import time

from dgn_warp.errors import InputError

DEFAULT_OBJECT = "mug"
DEFAULT_NUM = 64
DEFAULT_STEPS = 6000
PROTOCOLS = ("dexgraspnet", "strict", "dexgraspbench")  # dgn_warp.validation.ValidationProtocol values


class _Parser(argparse.ArgumentParser):
    """argparse with the CLI's error contract: one line naming the argument at fault, exit code 2 (argparse itself
    prints the whole usage block first)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not an integer") from None
    if v <= 0:
        raise argparse.ArgumentTypeError(f"'{text}' must be positive")
    return v


def _seed(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not an integer") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"'{text}' must be a non-negative integer")
    return v


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number") from None
    if not (v > 0 and v < float("inf")):
        raise argparse.ArgumentTypeError(f"'{text}' must be a positive finite number")
    return v


def build_parser() -> argparse.ArgumentParser:
    # Defaults are written into the help text by hand: ArgumentDefaultsHelpFormatter appends "(default: None)"
    # even where the text already says what None means.
    ap = _Parser(prog="dgn-warp", description="Dexterous grasp synthesis with NVIDIA Warp.")
    sub = ap.add_subparsers(dest="command", required=True)

    s = sub.add_parser("synth", help="synthesize grasps of a hand on an object and write a USD stage")
    s.add_argument("--object", default=DEFAULT_OBJECT,
                   help="a built-in object name (see `dgn-warp info`) or a mesh file (OBJ, STL, PLY, OFF, GLB) "
                        "(default: %(default)s)")
    s.add_argument("--scale", type=_positive_float, default=0.1,
                   help="object radius [m] after normalizing to the unit sphere (default: %(default)s)")
    s.add_argument("--hand", default="shadow", help="a built-in hand name or a hand spec .json (default: %(default)s)")
    s.add_argument("--num", type=_positive_int, default=DEFAULT_NUM, help="grasps to synthesize (default: %(default)s)")
    s.add_argument("--steps", type=_positive_int, default=DEFAULT_STEPS,
                   help="optimizer steps (default: %(default)s, the paper's)")
    s.add_argument("--batch-size", type=_positive_int, default=None,
                   help="grasps optimized together (default: all of them)")
    s.add_argument("--seed", type=_seed, default=0, help="random seed, a non-negative integer (default: %(default)s)")
    s.add_argument("--device", default="cpu", help="cpu, cuda or cuda:N (default: %(default)s)")
    s.add_argument("--out", default=None,
                   help="output stage (.usda, .usdc or .usd; missing folders are created) "
                        "(default: grasps_<object>.usda)")
    s.add_argument("--keep", choices=("all", "passed"), default="all",
                   help="write all grasps (flagged) or only those that pass the filter (default: %(default)s)")
    s.add_argument("--validate", action="store_true",
                   help="also validate the filter-passing grasps in Newton and store the results in the stage")
    s.add_argument("--protocol", choices=PROTOCOLS, default=None,
                   help="with --validate: the validation protocol, as for dgn-warp validate (default: dexgraspnet)")
    s.add_argument("--quiet", action="store_true", help="no progress bar")

    v = sub.add_parser("validate", help="simulate a stage's grasps in Newton and write the results into it")
    v.add_argument("stage", help="a grasp stage written by dgn-warp synth")
    v.add_argument("--device", default="cpu", help="cpu, cuda or cuda:N (default: %(default)s)")
    v.add_argument("--hand", default=None, help="hand spec, when the stage's hand is not a built-in one")
    v.add_argument("--all", action="store_true",
                   help="validate every grasp (default: those that passed the filter, and those whose filter was "
                        "never evaluated, e.g. imported from a .npy)")
    v.add_argument("--mu", type=_positive_float, default=1.0, help="friction coefficient for Q1 (default: %(default)s)")
    v.add_argument("--protocol", choices=PROTOCOLS, default="dexgraspnet",
                   help="dexgraspnet: the reference's test, success = the object still touches the hand; strict: the "
                        "same simulation, success = it moved < 2 cm and turned < 15 deg; dexgraspbench: "
                        "DexGraspBench/BODex's test (100 g, friction 0.6, pregrasp -> grasp -> squeeze, 2 s under 1 N "
                        "per direction), success = < 5 cm and < 15 deg. Both criteria are stored either way "
                        "(default: %(default)s)")
    v.add_argument("--quiet", action="store_true", help="no progress bar")

    e = sub.add_parser("eval", help="print a stage's quality table and write a contact sheet of its best grasps")
    e.add_argument("stage", help="a grasp stage written by dgn-warp synth, or a dataset folder (dgn-warp dataset)")
    e.add_argument("--sheet", default=None,
                   help="contact-sheet PNG; missing folders are created (default: next to the stage, _sheet.png)")
    e.add_argument("--count", type=_positive_int, default=12, help="grasps on the contact sheet (default: %(default)s)")
    e.add_argument("--hand", default=None, help="hand spec, when the stage's hand is not a built-in one")
    e.add_argument("--mu", type=_positive_float, default=1.0, help="friction coefficient for Q1 (default: %(default)s)")

    c = sub.add_parser("convert", help="convert between a grasp stage and DexGraspNet's .npy grasp files")
    c.add_argument("input", help="a stage (.usda/.usdc/.usd), a DexGraspNet .npy, or a dataset folder")
    c.add_argument("output", help="a DexGraspNet .npy or a stage; for a dataset folder, the folder to write "
                                  "DexGraspNet's <object-code>.npy files into; missing folders are created")
    c.add_argument("--to", choices=["dexgraspnet"], default=None,
                   help="for a dataset folder: the layout to write (only DexGraspNet's is known)")
    c.add_argument("--object", default=None, help="for .npy -> stage: the object (built-in name or mesh file)")
    c.add_argument("--scale", type=_positive_float, default=None,
                   help="for .npy -> stage: object scale [m] (default: the file's own, if all grasps share it)")
    c.add_argument("--hand", default="shadow", help="the hand the grasps are for (default: %(default)s)")
    c.add_argument("--layout", choices=["dexgraspnet", "config-dict"], default="dexgraspnet",
                   help="for stage -> .npy: DexGraspNet's list of qpos dicts, or Get a Grip's config dict of arrays "
                        "(read either way) (default: %(default)s)")

    d = sub.add_parser("dataset", help="synthesize (and validate) grasps for many objects x scales into a folder; "
                                       "resumable", formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    d.add_argument("inputs", nargs="+", metavar="MESH_OR_DIR",
                   help="mesh files, folders of meshes, text files listing them, or built-in object names")
    d.add_argument("--out", required=True, help="the dataset folder (created; re-running resumes it)")
    from dgn_warp.dataset import DEXGRASPNET_SCALES  # standard library only: cheap to import here

    d.add_argument("--scales", default=",".join(f"{s:g}" for s in DEXGRASPNET_SCALES),
                   help="object scales [m], comma-separated (the default is DexGraspNet's)")
    d.add_argument("--grasps", type=_positive_int, default=DEFAULT_NUM, help="grasps per (object, scale)")
    d.add_argument("--steps", type=_positive_int, default=DEFAULT_STEPS, help="optimizer steps (the paper: 6000)")
    d.add_argument("--seed", type=int, default=0)
    d.add_argument("--batch-size", type=_positive_int, default=None,
                   help="grasps optimized together (none: all of a job's); results do not change")
    d.add_argument("--workers", default="auto",
                   help="worker processes; auto: one per core on cpu, one per visible GPU with --device cuda")
    d.add_argument("--validate", action="store_true", help="validate the filter-passing grasps in Newton")
    d.add_argument("--hand", default="shadow", help="a built-in hand name or a hand spec .json")
    d.add_argument("--device", default="cpu", help="cpu, cuda (every visible GPU) or cuda:N")
    d.add_argument("--ray", default=None, metavar="ADDRESS",
                   help="run the jobs as Ray tasks: auto (the running cluster), local (start one here) or an "
                        "address; needs pip install 'dgn-warp[ray]'")
    d.add_argument("--retry-failed", action="store_true", help="also redo jobs that failed on a bad mesh")
    d.add_argument("--quiet", action="store_true", help="no progress bar")

    sub.add_parser("info", help="list built-in hands, objects and devices")
    _add_hand_parser(sub)
    return ap


# --- dgn-warp hand add -----------------------------------------------------------------------------------------


def _add_hand_parser(sub) -> None:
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
    a.add_argument("--num-contacts", type=_positive_int, default=d.num_contacts, help="contact candidates")
    a.add_argument("--no-palm-contacts", action="store_true", help="no contact candidates on the palm")
    a.add_argument("--seed", type=int, default=d.seed, help="seed of the candidate sampling")
    a.add_argument("--pose", action="append", default=[], metavar="JOINT=RAD",
                   help="set one joint of the canonical pose (repeatable), e.g. to oppose a thumb")
    k = hs.add_parser("check", help="check a hand: FK against MuJoCo/yourdfpy, candidates on the surface, canonical "
                                    "pose free of self-penetration, joint limits and couplings (exit 1 on a failure)")
    k.add_argument("hand", help="a built-in hand name or a hand spec .json")
    k.add_argument("--poses", type=_positive_int, default=16, help="random poses for the FK check (default: 16)")
    k.add_argument("--seed", type=_seed, default=0, help="seed of the random poses (default: 0)")
    w = hs.add_parser("show", help="write a PNG of a hand in its canonical pose from 3 views, with its contact "
                                   "candidates, penetration spheres and palm normal")
    w.add_argument("hand", help="a built-in hand name or a hand spec .json")
    w.add_argument("--out", default=None, help="the PNG to write; missing folders are created (default: NAME_hand.png)")
    w.add_argument("--tile", type=_positive_int, default=320, help="size of each view [pixels] (default: 320)")


def cmd_hand(a) -> int:
    from dgn_warp.hands.onboard import FitShape, OnboardConfig, onboard, write_spec

    if a.hand_command != "add":
        from dgn_warp.hand_commands import run

        return run(a)
    if not 0 <= a.open_fraction <= 1:
        raise InputError("--open-fraction", f"must lie in [0, 1], got {a.open_fraction}")
    if not a.name or any(c in a.name for c in "/\\"):
        raise InputError("--name", f"'{a.name}' is not a usable hand name")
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
                           pose_overrides=tuple(overrides))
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
    print(_fmt_table(rows))
    return 0


# ---------------------------------------------------------------------------------------------------------------


def _default_out(object_arg: str) -> str:
    base = os.path.splitext(os.path.basename(object_arg))[0] or "object"
    return f"grasps_{base}.usda"


def _check_out(path: str) -> str:
    """Refuse a bad output stage path before any work is done (the writer would refuse it only at the end)."""
    from dgn_warp.io_utils import check_writable
    from dgn_warp.stages.schema import stage_format

    stage_format(path)
    check_writable(path)
    return path


def _warn(message: str) -> None:
    print(f"dgn-warp: warning: {message}", file=sys.stderr)


def _notice(message: str) -> None:
    """A line before a long silence (a cold compile); on stderr, so stdout stays the summary."""
    print(message, file=sys.stderr, flush=True)


def _seconds_per_grasp(seconds: float, n: int, what: str = "grasp") -> str:
    return f"{seconds:.1f} s" + (f" ({seconds / n:.2f} s per {what})" if n else "")


def _fmt_table(rows: list[tuple[str, str]]) -> str:
    w = max(len(k) for k, _ in rows)
    return "\n".join(f"  {k:<{w}}  {v}" for k, v in rows)


def cmd_synth(a) -> int:
    import numpy as np

    from dgn_warp.annealing import AnnealingConfig
    from dgn_warp.config import SynthesisConfig
    from dgn_warp.devices import resolve_device
    from dgn_warp.hands import load_hand
    from dgn_warp.objects import load_object
    from dgn_warp.stages import write_grasp_stage
    from dgn_warp.synthesis import synthesize
    from dgn_warp.warmup import compile_kernels, kernels_cached

    t_start = time.perf_counter()
    if a.protocol is not None and not a.validate:
        raise InputError("--protocol", "chooses the validation protocol, so it needs --validate")
    out = _check_out(a.out or _default_out(a.object))
    device = resolve_device(a.device)
    hand = load_hand(a.hand)
    obj = load_object(a.object, scale=a.scale)
    t_load = time.perf_counter() - t_start
    cfg = SynthesisConfig(num_grasps=a.num, batch_size=a.batch_size, seed=a.seed,
                          annealing=AnnealingConfig(steps=a.steps))
    t = time.perf_counter()
    if not kernels_cached(device):
        _notice(f"compiling kernels, first run only ({device})")
    compile_kernels(device)
    t_compile = time.perf_counter() - t
    result = synthesize(hand, obj, cfg, device=device, progress=not a.quiet)
    g = result.grasps
    passed = g.passed_filter
    n_pass = int(passed.sum())
    validation_rows, vconfig = [], None
    t_validate = 0.0
    if a.validate:
        t = time.perf_counter()
        vconfig = _protocol_config(a.protocol or "dexgraspnet")
        if n_pass:
            g = _validate_and_score(hand, obj, g, passed, device, progress=not a.quiet, config=vconfig)
        t_validate = time.perf_counter() - t
        validation_rows = _validation_rows(g, passed, "passed the filter", t_validate, vconfig)
    if a.keep == "passed" and n_pass == 0:
        _warn(f"no grasp passed the filter, so {out} holds no grasps (--keep all writes them all, flagged)")
    t = time.perf_counter()
    path = write_grasp_stage(out, g, hand=hand, object_vertices=obj.vertices, object_faces=obj.faces,
                             object_scale=obj.scale, object_source=obj.source, keep=a.keep,
                             validation_protocol=vconfig.protocol.value if a.validate and n_pass else None)
    t_write = time.perf_counter() - t
    t_total = time.perf_counter() - t_start
    sel = passed if n_pass else np.ones(len(g), bool)
    which = "passed" if n_pass else "all"
    tm = result.timings
    rows = [
        ("hand / object", f"{hand.name} / {obj.name} (scale {obj.scale:g} m)"),
        ("device", str(result.device)),
        ("grasps synthesized", f"{len(g)} ({a.steps} steps)"),
        ("passed filter", f"{n_pass} ({100.0 * n_pass / max(len(g), 1):.1f}%)"),
        (f"mean E_fc ({which})", f"{float(np.mean(g.terms['E_fc'][sel])):.4f}"),
        (f"mean contact distance ({which})", f"{1000 * float(np.mean(g.contact_distance_max[sel])):.2f} mm (max over contacts)"),
        (f"max penetration ({which})", f"{1000 * float(np.max(g.max_penetration[sel])):.2f} mm"),
        *validation_rows,
        ("time: load / compile / set-up / init",
         f"{t_load:.1f} s / {t_compile:.1f} s / {tm['setup']:.1f} s / {tm['init']:.1f} s"),
        ("time: optimize / evaluate" + (" / validate" if a.validate else "") + " / write",
         f"{tm['optimize']:.1f} s / {tm['evaluate']:.1f} s / " + (f"{t_validate:.1f} s / " if a.validate else "")
         + f"{t_write:.1f} s"),
        ("time: total", f"{t_total:.1f} s"),
        ("stage", f"{path}" + (" (passed grasps only)" if a.keep == "passed" else "")),
    ]
    print(_fmt_table(rows))
    return 0


def _protocol_note(name: str | None) -> str:
    """What eval's "sim %" and "strict %" columns mean for a stage validated under protocol ``name``."""
    if name is None:
        return "not recorded (validated before the protocol was stored)"
    if name not in PROTOCOLS:
        return f"{name} (unknown to this version)"
    c = _protocol_config(name)
    field = "sim %" if c.protocol.success_field == "sim_success" else "strict %"
    return (f"{name}: its success is the {field} column (strict: < {100 * c.max_displacement:g} cm and "
            f"< {c.max_rotation_deg:g} deg in all 6 directions)")


def _protocol_config(name: str):
    from dgn_warp.validation import protocol_config

    return protocol_config(name)


def _validation_rows(g, mask, selected_as: str, seconds: float, config) -> list[tuple[str, str]]:
    """Summary rows of a validation of the grasps in ``mask`` under ``config`` (a ValidationConfig): how many were
    simulated, how many skipped and why, and the success counts over the simulated ones (eval's "validated" row
    counts the same grasps); the protocol's own success first."""
    import numpy as np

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
        k = int((flags & simulated).sum())
        return f"{k} of {n_sim} simulated ({100.0 * k / n_sim:.1f}%)" if n_sim else "-"

    proto = config.protocol
    moved = f"< {100 * config.max_displacement:g} cm and < {config.max_rotation_deg:g} deg"
    success = "object still touches the hand" if proto.success_field == "sim_success" else moved
    return [
        ("validated", f"{n_sim} of {n} simulated ({selected_as}){skip_text}"),
        ("protocol", f"{proto.value} (success: {success}, in all 6 directions)"),
        ("success", rate(getattr(g, proto.success_field))),
        ("paper criterion", rate(g.sim_success)),
        ("strict criterion", rate(g.sim_success_strict) + ("" if proto.value == "dexgraspbench" else f" ({moved})")),
        ("time: validate", _seconds_per_grasp(seconds, n_sim, "simulated grasp")),
    ]


def _validate_and_score(hand, obj, grasps, mask, device, progress=True, mu=1.0, config=None):
    """Newton validation (``config``: a ValidationConfig, default the reference's) and Q1 for the grasps in
    ``mask``; returns the updated GraspSet."""
    import numpy as np

    from dgn_warp.contacts import grasp_q1
    from dgn_warp.validation import ValidationConfig, ValidationSolver, resolve_solver, validate_grasps
    from dgn_warp.warmup import packages_cached

    config = ValidationConfig() if config is None else config
    kind, _ = resolve_solver(config, device, int(np.sum(mask)))
    packages = ("newton", "mujoco_warp") if kind is ValidationSolver.MUJOCO_WARP else ("newton",)
    if not packages_cached(packages):
        _notice("compiling Newton's kernels, first run only (up to a minute)")
    out = validate_grasps(hand, obj, grasps, config=config, device=device, progress=progress, mask=mask)
    idx = np.flatnonzero(mask)
    if len(idx):
        out.q1[idx] = grasp_q1(hand, out.subset(idx), obj.trimesh, mu=mu)
    return out


def _is_dataset_folder(path: str) -> bool:
    """A folder written by ``dgn-warp dataset`` (it holds the job records)."""
    return os.path.isdir(path) and os.path.isdir(os.path.join(path, "jobs"))


def _eval_dataset(a) -> int:
    from dgn_warp.dataset import evaluate_dataset
    from dgn_warp.io_utils import check_writable
    from dgn_warp.metrics import format_table

    if a.sheet is not None:
        raise InputError("--sheet", "a dataset gets one contact sheet per object, in DIR/sheets/; drop --sheet")
    check_writable(os.path.join(a.stage, "sheets", "probe.png"))
    rows, paths = evaluate_dataset(a.stage, sheet_count=a.count, mu=a.mu)
    print(format_table(rows))
    print(f"contact sheets: {len(paths)} in {os.path.join(a.stage, 'sheets')}")
    return 0


def _convert_dataset(a) -> int:
    from dgn_warp.dataset import export_dexgraspnet
    from dgn_warp.io_utils import check_writable

    if os.path.exists(a.output) and not os.path.isdir(a.output):
        raise InputError(a.output, "is a file; converting a dataset needs a folder to write .npy files into")
    check_writable(os.path.join(a.output, "probe.npy"))
    paths = export_dexgraspnet(a.input, a.output)
    print(f"{len(paths)} objects -> {a.output} (DexGraspNet's <object-code>.npy layout: scale and qpos dicts, "
          f"the filter-passing grasps)")
    return 0


def _check_stage_input(stage: str) -> None:
    from dgn_warp.stages.schema import stage_format

    if not os.path.exists(stage):
        raise InputError(stage, "no such file")
    if os.path.isdir(stage):
        raise InputError(stage, "is a directory, not a grasp stage")
    stage_format(stage)


def _stage_inputs(stage: str, hand_arg: str | None, with_info: bool = False):
    from dgn_warp.hands import load_hand
    from dgn_warp.objects import object_from_arrays
    from dgn_warp.stages import read_grasp_stage

    _check_stage_input(stage)
    grasps, info = read_grasp_stage(stage)
    hand = load_hand(hand_arg or grasps.hand)
    if tuple(hand.joint_names) != tuple(grasps.joint_names):
        raise InputError(stage, f"its joint names do not match hand '{hand.name}' (pass --hand)")
    obj = object_from_arrays(info["object_vertices"], info["object_faces"], scale=info["object_scale"],
                             source=info["object_source"])
    return (grasps, hand, obj, info) if with_info else (grasps, hand, obj)


def _filter_unevaluated(grasps):
    """(N,) bool: grasps whose energy terms and filter were never computed (NaN), e.g. imported from a .npy."""
    import numpy as np

    from dgn_warp.grasps import ENERGY_TERMS

    return np.isnan(grasps.energy) & np.all([np.isnan(grasps.terms[t]) for t in ENERGY_TERMS], axis=0)


def cmd_validate(a) -> int:
    import numpy as np

    from dgn_warp.devices import resolve_device
    from dgn_warp.io_utils import check_writable
    from dgn_warp.stages import write_validation

    _check_stage_input(a.stage)
    check_writable(a.stage)  # the results go into the stage: refuse a read-only one before simulating
    device = resolve_device(a.device)
    grasps, hand, obj = _stage_inputs(a.stage, a.hand)
    if len(grasps) == 0:
        _warn(f"{a.stage} holds no grasps; nothing to validate")
        return 0
    if a.all:
        mask, selected_as = np.ones(len(grasps), bool), "every grasp"
    else:
        unevaluated = _filter_unevaluated(grasps)
        mask = grasps.passed_filter | unevaluated
        selected_as = "those that passed the filter"
        if unevaluated.any():
            selected_as = (f"{int(grasps.passed_filter.sum())} that passed the filter, {int(unevaluated.sum())} "
                           "never filtered")
        if not mask.any():
            _warn(f"none of the {len(grasps)} grasps in {a.stage} passed the filter, so none was validated "
                  "(--all validates every grasp)")
            return 0
    t = time.perf_counter()
    config = _protocol_config(a.protocol)
    out = _validate_and_score(hand, obj, grasps, mask, device, progress=not a.quiet, mu=a.mu, config=config)
    dt = time.perf_counter() - t
    write_validation(a.stage, out, protocol=config.protocol.value)
    print(_fmt_table([*_validation_rows(out, mask, selected_as, dt, config), ("stage", a.stage)]))
    return 0


def cmd_eval(a) -> int:
    import numpy as np

    from dgn_warp.contacts import grasp_q1
    from dgn_warp.io_utils import check_writable
    from dgn_warp.metrics import failure_breakdown, format_breakdown, format_table, quality_table
    from dgn_warp.render import render_contact_sheet

    if _is_dataset_folder(a.stage):
        return _eval_dataset(a)
    _check_stage_input(a.stage)
    sheet = a.sheet or os.path.splitext(a.stage)[0] + "_sheet.png"
    if not sheet.lower().endswith(".png"):
        raise InputError(sheet, "the contact sheet must be a .png file")
    check_writable(sheet)
    grasps, hand, obj, info = _stage_inputs(a.stage, a.hand, with_info=True)
    # Q1 where validation has not stored it, for the grasps the table reports on (passed or validated)
    want = np.flatnonzero((grasps.passed_filter | np.isfinite(grasps.object_displacement)) & ~np.isfinite(grasps.q1))
    if len(want):
        grasps.q1[want] = grasp_q1(hand, grasps.subset(want), obj.trimesh, mu=a.mu)
    print(format_table(quality_table(grasps, hand)))
    if np.isfinite(grasps.object_displacement).any():
        print(f"validation protocol: {_protocol_note(info['validation_protocol'])}")
    print(format_breakdown(failure_breakdown(grasps)))
    if len(grasps) == 0:
        _warn(f"{a.stage} holds no grasps, so no contact sheet was written")
        return 0
    # best first: strict success, then paper success, then passing the filter, then Q1, then low energy
    q1 = np.nan_to_num(grasps.q1, nan=-1.0)
    order = np.lexsort((grasps.energy, -q1, ~grasps.passed_filter, ~grasps.sim_success, ~grasps.sim_success_strict))
    path = render_contact_sheet(sheet, hand, grasps, obj.vertices, obj.faces, indices=order[: a.count],
                                title=f"{hand.name} / {obj.name}: best {min(a.count, len(grasps))} grasps")
    print(f"contact sheet: {path}")
    return 0


def cmd_convert(a) -> int:
    import numpy as np

    from dgn_warp.hands import load_hand
    from dgn_warp.io_utils import check_writable
    from dgn_warp.reference_format import absent_fields, from_reference, read_reference_entries, save_reference
    from dgn_warp.stages import write_grasp_stage

    if _is_dataset_folder(a.input):
        return _convert_dataset(a)
    if a.to is not None:
        raise InputError("--to", f"applies to a dataset folder, and {a.input} is not one")
    stage_ext = (".usda", ".usdc", ".usd")
    src, dst = a.input.lower(), a.output.lower()
    if src.endswith(stage_ext) and dst.endswith(".npy"):
        check_writable(a.output)
        grasps, hand, obj = _stage_inputs(a.input, None if a.hand == "shadow" else a.hand)
        save_reference(a.output, grasps, obj.scale, layout=a.layout)
        print(f"{len(grasps)} grasps -> {a.output} (poses, energies, filter flags and validation results; "
              f"the object mesh is not stored: converting back needs --object {obj.source})")
        return 0
    if src.endswith(".npy") and dst.endswith(stage_ext):
        from dgn_warp.objects import load_object

        _check_out(a.output)
        if a.object is None:
            raise InputError("--object", "converting a .npy to a stage needs the object (a built-in name or a mesh)")
        hand = load_hand(a.hand)
        entries = read_reference_entries(a.input, hand.joint_names)
        grasps, scales = from_reference(entries, hand, what=a.input)
        scale = a.scale
        if scale is None:
            bad = np.flatnonzero(~(np.isfinite(scales) & (scales > 0)))
            if len(bad):
                raise InputError(a.input, f"grasp {bad[0]} has no valid scale; pass --scale")
            if not np.allclose(scales, scales[0]):
                raise InputError(a.input, "its grasps have different scales; pass --scale to pick one")
            scale = float(scales[0])
        obj = load_object(a.object, scale=scale)
        path = write_grasp_stage(a.output, grasps, hand=hand, object_vertices=obj.vertices,
                                 object_faces=obj.faces, object_scale=obj.scale, object_source=obj.source)
        print(f"{len(grasps)} grasps -> {path}")
        missing = absent_fields(entries)
        if missing:
            print(f"note: {a.input} does not carry {', '.join(missing)}; the stage holds NaN / false for them "
                  "(not computed)" + ("; dgn-warp validate selects grasps never filtered, so it validates them"
                                       if "passed_filter" in missing else ""))
        return 0
    raise InputError(f"{a.input} -> {a.output}", "convert needs one stage (.usda/.usdc/.usd) and one .npy")


def cmd_dataset(a) -> int:
    from dgn_warp.dataset import (DatasetConfig, JobStatus, RunnerConfig, WorkerDied, auto_workers, build_dataset,
                                  parse_scales, parse_workers, summary_table)

    config = DatasetConfig(scales=parse_scales(a.scales), grasps=a.grasps, steps=a.steps, seed=a.seed,
                           batch_size=a.batch_size, validate=a.validate, hand=a.hand)
    workers = parse_workers(a.workers)
    if workers is None:
        from dgn_warp.devices import resolve_device

        resolve_device(a.device)  # a missing GPU is reported as such, not as zero workers
        workers = auto_workers(a.device)
    runner = RunnerConfig(workers=workers, device=a.device, ray_address=a.ray, progress=not a.quiet,
                          retry_failed=a.retry_failed)
    try:
        run = build_dataset(a.inputs, config, a.out, runner)
    except WorkerDied as e:
        print(f"dgn-warp: error: {e}", file=sys.stderr)
        return 1
    print(summary_table(run))
    # 1 when a job hit an unexpected error (a re-run retries it); jobs failed on a bad mesh are final
    errors = [j for j in run.planned if run.records.get(j.id, {}).get("status") == JobStatus.ERROR.value]
    return 1 if errors else 0


def cmd_info(a) -> int:
    import warp as wp

    from dgn_warp.devices import init_warp
    from dgn_warp.hands import builtin_hands
    from dgn_warp.hands.builtin import extra_status
    from dgn_warp.objects import builtin_objects

    init_warp()
    hands = []
    for name in builtin_hands():
        extra, ok = extra_status(name)
        hands.append(name if extra is None else f"{name} ({'installed' if ok else f'needs dgn-warp[{extra}]'})")
    print("hands:   " + ", ".join(hands))
    print("objects: " + ", ".join(builtin_objects()))
    print("devices: " + ", ".join(str(d) for d in wp.get_devices()))
    return 0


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
        commands = {"synth": cmd_synth, "validate": cmd_validate, "eval": cmd_eval, "convert": cmd_convert,
                    "dataset": cmd_dataset, "info": cmd_info, "hand": cmd_hand}
        return commands[args.command](args)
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


if __name__ == "__main__":
    sys.exit(main())
