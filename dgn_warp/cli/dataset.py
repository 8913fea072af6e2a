"""``dgn-warp dataset``: many objects x scales into a resumable dataset folder (dgn_warp.dataset)."""

from __future__ import annotations

import argparse
import sys

from dgn_warp.cli.common import DEFAULT_NUM, DEFAULT_STEPS, friction_or_off, positive_float, positive_int
from dgn_warp.energy_terms import DEFAULT_FC_FRICTION


def add_dataset_parser(sub) -> None:
    """The ``dataset`` subcommand's arguments."""
    d = sub.add_parser("dataset", help="synthesize (and validate) grasps for many objects x scales into a folder; "
                                       "resumable", formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    d.add_argument("inputs", nargs="+", metavar="MESH_OR_DIR",
                   help="mesh files, folders of meshes, text files listing them, or built-in object names")
    d.add_argument("--out", required=True, help="the dataset folder (created; re-running resumes it)")
    from dgn_warp.dataset.config import DEXGRASPNET_SCALES  # standard library only: cheap to import here

    d.add_argument("--scales", default=argparse.SUPPRESS,  # absent: sized for the hand (cmd_dataset)
                   help="object scales [m], comma-separated; none given: DexGraspNet's "
                        + ",".join(f"{s:g}" for s in DEXGRASPNET_SCALES)
                        + " resized by the hand's object_scale / 0.1 (unchanged for the ShadowHand)")
    d.add_argument("--grasps", type=positive_int, default=DEFAULT_NUM, help="grasps per (object, scale)")
    d.add_argument("--steps", type=positive_int, default=DEFAULT_STEPS, help="optimizer steps (the paper: 6000)")
    d.add_argument("--seed", type=int, default=0)
    d.add_argument("--batch-size", type=positive_int, default=None,
                   help="grasps optimized together (none: all of a job's); results do not change")
    d.add_argument("--workers", default="auto",
                   help="worker processes; auto: one per core on cpu, one per visible GPU with --device cuda")
    d.add_argument("--validate", action="store_true", help="validate the filter-passing grasps in Newton")
    d.add_argument("--hand", default="shadow", help="a built-in hand name or a hand spec .json")
    d.add_argument("--closure-friction", type=positive_float, default=None, metavar="MU",
                   help="filter also on force closure, as dgn-warp synth --closure-friction (default: off)")
    d.add_argument("--fc-friction", type=friction_or_off, default=DEFAULT_FC_FRICTION, metavar="MU|off",
                   help="E_fc also scores holding against gravity with friction MU, as dgn-warp synth --fc-friction "
                        "(default: %(default)s; off: the reference's E_fc)")
    d.add_argument("--device", default="cpu", help="cpu, cuda (every visible GPU) or cuda:N")
    d.add_argument("--ray", default=None, metavar="ADDRESS",
                   help="run the jobs as Ray tasks: auto (the running cluster), local (start one here) or an "
                        "address; needs pip install 'dgn-warp[ray]'")
    d.add_argument("--retry-failed", action="store_true", help="also redo jobs that failed on a bad mesh")
    d.add_argument("--quiet", action="store_true", help="no progress bar")


def cmd_dataset(a) -> int:
    from dgn_warp.dataset.build import build_dataset, summary_table
    from dgn_warp.dataset.config import DatasetConfig, JobStatus, RunnerConfig
    from dgn_warp.dataset.inputs import auto_workers, parse_scales, parse_workers
    from dgn_warp.dataset.workers import WorkerDied

    given = getattr(a, "scales", None)
    scales = None if given is None else parse_scales(given)  # None: sized for the hand (DatasetConfig.scales)
    config = DatasetConfig(scales=scales, grasps=a.grasps, steps=a.steps, seed=a.seed,
                           batch_size=a.batch_size, validate=a.validate, hand=a.hand,
                           closure_friction=a.closure_friction, fc_friction=a.fc_friction)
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
