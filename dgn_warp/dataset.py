"""Datasets: many objects x scales, synthesized by a pool of worker processes (or Ray tasks), resumable.

A *job* is one (object, scale). Its output folder ``DIR`` holds::

    DIR/stages/<object>/<object>_scale<s>.usda   one grasp stage per finished job (stages/FORMAT.md)
    DIR/jobs/<object>_scale<s>.json              the job's record: status, counts, timings, settings, version
    DIR/index.json                               every record, merged (rebuilt from jobs/ on every run)
    DIR/dataset.usda                             a stage whose prims load every finished job's stage as a payload

Why it is safe to kill at any moment: a worker writes its job's stage to a temporary file and renames it into
place, and only then writes the job's record the same way. A record names a stage that is complete; a stage
without a record (killed between the two renames) is simply redone. Temporary files are dot-files named
``.tmp-*`` and are removed by the next run. Workers never touch ``index.json``: only the driver writes it, from
the records, so no lock serializes the workers.

Why the results do not depend on how the work is split: every grasp's random numbers come from
:mod:`dgn_warp.random_streams`, keyed by (seed, object code, scale, grasp index). On the CPU a dataset is
bit-identical whatever the number of workers, the batch size, the job order, or how often it was resumed.

Heavy packages (Warp, pxr, Ray) are imported inside the functions that need them.
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import hashlib
import json
import math
import os
import socket
import time

from dgn_warp.errors import InputError
from dgn_warp.io_utils import atomic_write_text
from dgn_warp.progress import progress_bar

DEXGRASPNET_SCALES = (0.06, 0.08, 0.1, 0.12, 0.15)  # [m] the reference dataset's object scales
MESH_EXTENSIONS = (".obj", ".stl", ".ply", ".off", ".glb")  # those dgn_warp.objects reads
LIST_EXTENSIONS = (".txt", ".lst")  # a text file listing meshes, one a line
INDEX_FORMAT_VERSION = 1
RAY_INSTALL_HINT = "pip install 'dgn-warp[ray]'"
# While jobs finish the driver rewrites index.json at most every 2 s, and at most every 10x the time the last rewrite
# took, so that with tens of thousands of records it spends under a tenth of its time on the index.
_INDEX_INTERVAL = 2.0  # [s]
_INDEX_SHARE = 10.0


class WorkerDied(RuntimeError):
    """A worker process ended without returning its job (killed, out of memory); finished jobs are kept."""


class JobStatus(str, enum.Enum):
    DONE = "done"  # stage written
    FAILED = "failed"  # the input is at fault (a broken mesh): recorded, and not retried
    ERROR = "error"  # anything else went wrong: recorded, and retried by the next run


@dataclasses.dataclass(frozen=True, kw_only=True)
class DatasetConfig:
    """What every job computes. Two runs into one folder must agree on all of it (see :meth:`settings`)."""

    scales: tuple[float, ...] = DEXGRASPNET_SCALES  # [m] object radius after normalization
    grasps: int = 64  # grasps per (object, scale)
    steps: int = 6000  # optimizer steps (the reference's 6000)
    seed: int = 0
    batch_size: int | None = None  # grasps optimized together; None: all of a job at once. Results do not change.
    validate: bool = False  # simulate the filter-passing grasps in Newton and store the results
    hand: str = "shadow"  # a built-in hand name or a hand spec .json

    def settings(self) -> dict:
        """The settings a job's result depends on, as recorded in its record (the batch size is not one)."""
        from dgn_warp import __version__

        hand, spec_hash = self.hand, None
        if hand.endswith(".json") and os.path.isfile(hand):  # a spec file: its content decides the hand
            with open(hand, "rb") as f:
                hand, spec_hash = os.path.abspath(hand), hashlib.sha256(f.read()).hexdigest()
        return {"grasps": self.grasps, "steps": self.steps, "seed": self.seed, "validate": self.validate,
                "hand": hand, "hand_sha256": spec_hash, "dgn_warp_version": __version__}


@dataclasses.dataclass(frozen=True, kw_only=True)
class RunnerConfig:
    """How the jobs are run. None of this changes the results."""

    workers: int = 1  # worker processes (ignored with Ray, which places tasks itself)
    device: str = "cpu"  # cpu, cuda (one worker per visible GPU, round robin) or cuda:N
    ray_address: str | None = None  # None: the local process pool; "local", "auto" or a cluster address
    progress: bool = True
    retry_failed: bool = False  # redo jobs recorded as FAILED too (ERROR jobs are always redone)


@dataclasses.dataclass(frozen=True, kw_only=True)
class Job:
    object_code: str  # the mesh file's name without extension (keys its random streams)
    mesh: str  # absolute mesh path, or a built-in object name
    scale: float  # [m]

    @property
    def id(self) -> str:
        return f"{self.object_code}_scale{self.scale:g}"

    @property
    def stage_path(self) -> str:
        """Relative to the dataset folder."""
        return f"stages/{self.object_code}/{self.id}.usda"

    @property
    def record_path(self) -> str:
        return f"jobs/{self.id}.json"


# ----------------------------------------------------------------------------------------------------------------
# inputs


def parse_scales(text: str) -> tuple[float, ...]:
    """'0.06,0.08' -> (0.06, 0.08) [m]; every scale positive and finite, no two the same."""
    scales = []
    for item in str(text).split(","):
        try:
            s = float(item)
        except ValueError:
            raise InputError("--scales", f"'{item.strip()}' is not a number (give metres, e.g. 0.06,0.08)") from None
        if not (math.isfinite(s) and s > 0):
            raise InputError("--scales", f"{item.strip()} must be a positive finite number of metres")
        scales.append(s)
    names = [f"{s:g}" for s in scales]
    dup = next((n for n in names if names.count(n) > 1), None)
    if dup is not None:
        raise InputError("--scales", f"scale {dup} is given twice")
    return tuple(scales)


def parse_workers(text: str) -> int | None:
    """'auto' -> None (decided by :func:`auto_workers`), else a positive integer."""
    if str(text) == "auto":
        return None
    try:
        n = int(text)
    except ValueError:
        raise InputError("--workers", f"'{text}' is neither a positive integer nor 'auto'") from None
    if n < 1:
        raise InputError("--workers", f"{n} must be at least 1")
    return n


def auto_workers(device: str) -> int:
    """One worker per visible GPU with ``cuda``, one for ``cuda:N``; on the CPU one per core this process may use."""
    if device == "cuda":
        import warp as wp

        return max(1, wp.get_cuda_device_count())
    if device.startswith("cuda:"):
        return 1
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def find_meshes(inputs) -> list[tuple[str, str]]:
    """(object code, mesh) for every input: mesh files, folders (searched recursively for mesh files), text files
    listing meshes or folders (one a line, relative to the list's folder, ``#`` comments), built-in object names.

    Raises InputError for a missing path, a file that is neither a mesh nor a list, no mesh at all, or two meshes
    that would share an object code (codes name the stages and key the random streams)."""
    from dgn_warp.objects import builtin_objects

    found: list[tuple[str, str]] = []

    def add(path: str, what: str):
        if path in builtin_objects() and not os.path.exists(path):
            found.append((path, path))
            return
        if os.path.isdir(path):
            for root, dirs, files in os.walk(path):
                dirs.sort()
                for name in sorted(files):
                    if name.lower().endswith(MESH_EXTENSIONS) and not name.startswith("."):
                        full = os.path.abspath(os.path.join(root, name))
                        found.append((os.path.splitext(name)[0], full))
            return
        if not os.path.exists(path):
            raise InputError(what, "no such file, folder or built-in object")
        lower = path.lower()
        if lower.endswith(MESH_EXTENSIONS):
            found.append((os.path.splitext(os.path.basename(path))[0], os.path.abspath(path)))
        elif lower.endswith(LIST_EXTENSIONS):
            try:
                with open(path) as f:
                    lines = f.read().splitlines()
            except (OSError, UnicodeDecodeError) as e:
                raise InputError(path, f"cannot read the list ({getattr(e, 'strerror', None) or e})") from None
            base = os.path.dirname(os.path.abspath(path))
            for number, line in enumerate(lines, 1):
                line = line.split("#", 1)[0].strip()
                if line:
                    entry = line if line in builtin_objects() else os.path.join(base, line)
                    add(entry, f"{path}:{number}: {line}")
        else:
            raise InputError(path, f"not a mesh ({', '.join(MESH_EXTENSIONS)}), a folder, or a list "
                                   f"({', '.join(LIST_EXTENSIONS)})")

    for item in inputs:
        add(os.fspath(item), os.fspath(item))
    if not found:
        raise InputError(" ".join(map(str, inputs)) or "MESH_OR_DIR", "no meshes found "
                         f"(looked for {', '.join(MESH_EXTENSIONS)})")
    by_code: dict[str, str] = {}
    unique = []
    for code, mesh in found:
        if code in by_code:
            if by_code[code] == mesh:
                continue  # the same mesh named twice
            raise InputError(mesh, f"has the same object code '{code}' as {by_code[code]}; rename one")
        by_code[code] = mesh
        unique.append((code, mesh))
    return unique


def plan_jobs(meshes: list[tuple[str, str]], scales: tuple[float, ...]) -> list[Job]:
    return [Job(object_code=code, mesh=mesh, scale=s) for code, mesh in meshes for s in scales]


def check_output_folder(out: str) -> str:
    """Create ``out`` if needed and check a file can be written there; returns its absolute path."""
    out = os.path.abspath(out)
    if os.path.exists(out) and not os.path.isdir(out):
        raise InputError(out, "--out must be a folder, and this is a file")
    try:
        os.makedirs(os.path.join(out, "jobs"), exist_ok=True)
        os.makedirs(os.path.join(out, "stages"), exist_ok=True)
        probe = os.path.join(out, "jobs", f".tmp-probe-{os.getpid()}")
        with open(probe, "w"):
            pass
        os.remove(probe)
    except OSError as e:
        raise InputError(out, f"cannot write into the output folder ({e.strerror or e})") from None
    return out


# ----------------------------------------------------------------------------------------------------------------
# records


def _read_json(path: str) -> dict | None:
    try:
        with open(path) as f:
            data = json.load(f)
        return data if isinstance(data, dict) else None
    except (OSError, ValueError):
        return None


def read_records(out: str) -> dict[str, dict]:
    """Every job record in ``out/jobs`` by job id. A DONE record counts only if its stage is there, whole."""
    folder = os.path.join(out, "jobs")
    records = {}
    for name in sorted(os.listdir(folder)) if os.path.isdir(folder) else []:
        if name.startswith(".") or not name.endswith(".json"):
            continue
        rec = _read_json(os.path.join(folder, name))
        if rec is None or "job" not in rec or rec.get("status") not in {s.value for s in JobStatus}:
            continue
        if rec["status"] == JobStatus.DONE.value:
            stage = os.path.join(out, rec.get("stage", ""))
            if not os.path.isfile(stage) or os.path.getsize(stage) != rec.get("stage_bytes"):
                continue
        records[rec["job"]] = rec
    return records


def check_settings(out: str, records: dict[str, dict], settings: dict) -> None:
    """Refuse to mix jobs made with other settings (or another dgn-warp version) into one dataset."""
    index = _read_json(os.path.join(out, "index.json"))
    theirs = [(r["job"], r.get("settings")) for r in records.values()]
    if index is not None and "settings" in index:
        theirs.insert(0, ("index.json", index["settings"]))
    for what, other in theirs:
        if other != settings:
            other = other if isinstance(other, dict) else {}
            key = next((k for k in settings if other.get(k) != settings[k]), "settings")
            raise InputError(out, f"holds a dataset made with other settings ({what}: {key} = {other.get(key)!r}, "
                                  f"this run: {settings.get(key)!r}); use another --out")


def remove_stale_temporaries(out: str) -> int:
    """Remove ``.tmp-*`` files a killed run left behind (this run holds the folder's lock)."""
    removed = 0
    for root, _, files in os.walk(out):
        for name in files:
            if name.startswith(".tmp-"):
                try:
                    os.remove(os.path.join(root, name))
                    removed += 1
                except OSError:
                    pass
    return removed


def lock_output_folder(out: str):
    """An exclusive lock on ``out`` held while this run writes into it; released when the process ends."""
    import fcntl

    fh = open(os.path.join(out, ".dgn-dataset.lock"), "a+")
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        fh.close()
        raise InputError(out, "another `dgn-warp dataset` run is writing into this folder") from None
    return fh


# ----------------------------------------------------------------------------------------------------------------
# one job (runs in a worker process or a Ray task)


@functools.lru_cache(maxsize=4)
def _hand(spec: str):
    from dgn_warp.hands import load_hand

    return load_hand(spec)


@functools.lru_cache(maxsize=8)
def _compiled(device: str) -> str:
    import warp as wp

    from dgn_warp.warmup import compile_kernels

    compile_kernels(wp.get_device(device))
    return device


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}".strip()


def _sha256(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def run_job(job: Job, config: DatasetConfig, out: str, device: str) -> dict:
    """Synthesize (and validate) one job, write its stage and then its record, atomically; return the record.

    Never raises for a failing job: the failure is the record (FAILED when the input is at fault)."""
    t0 = time.perf_counter()
    record = {"job": job.id, "object": job.object_code, "mesh": job.mesh, "scale": job.scale,
              "settings": config.settings(), "device": device, "worker": f"{socket.gethostname()}:{os.getpid()}"}
    try:
        record.update(_synthesize_job(job, config, out, device))
        record["status"] = JobStatus.DONE.value
    except InputError as e:
        record.update(status=JobStatus.FAILED.value, reason=str(e))
    except Exception as e:  # recorded and retried by the next run; the other jobs go on
        record.update(status=JobStatus.ERROR.value, reason=_one_line(e))
    record["seconds"] = round(time.perf_counter() - t0, 3)
    record["finished"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    atomic_write_text(os.path.join(out, job.record_path), json.dumps(record, indent=1, sort_keys=True) + "\n")
    return record


def _synthesize_job(job: Job, config: DatasetConfig, out: str, device: str) -> dict:
    import numpy as np
    import warp as wp

    from dgn_warp.annealing import AnnealingConfig
    from dgn_warp.config import SynthesisConfig
    from dgn_warp.objects import load_object
    from dgn_warp.pipeline.synthesizer import Synthesizer
    from dgn_warp.stages import write_grasp_stage

    hand = _hand(config.hand)
    _compiled(device)
    obj = load_object(job.mesh, scale=job.scale)
    cfg = SynthesisConfig(num_grasps=config.grasps, batch_size=config.batch_size, seed=config.seed,
                          annealing=AnnealingConfig(steps=config.steps))
    t = time.perf_counter()
    result = Synthesizer(hand, obj, cfg, device=wp.get_device(device), code=job.object_code).run(progress=False)
    t_synth = time.perf_counter() - t
    grasps = result.grasps
    passed = np.asarray(grasps.passed_filter, dtype=bool)
    counts = {"grasps": len(grasps), "kept": int(passed.sum()), "validated_paper": None, "validated_strict": None}
    t = time.perf_counter()
    if config.validate:
        from dgn_warp.pipeline.validator import Validator

        grasps = Validator(hand, obj, device=wp.get_device(device)).validate(grasps, mask=passed,
                                                                              progress=False).grasps
        counts["validated_paper"] = int(grasps.sim_success[passed].sum())
        counts["validated_strict"] = int(grasps.sim_success_strict[passed].sum())
    t_validate = time.perf_counter() - t
    stage = os.path.join(out, job.stage_path)
    write_grasp_stage(stage, grasps, hand=hand, object_vertices=obj.vertices, object_faces=obj.faces,
                      object_scale=obj.scale, object_source=job.mesh)
    return {**counts, "stage": job.stage_path, "stage_bytes": os.path.getsize(stage), "stage_sha256": _sha256(stage),
            "synth_seconds": round(t_synth, 3), "validate_seconds": round(t_validate, 3)}


# ----------------------------------------------------------------------------------------------------------------
# running many jobs


_worker_device = "cpu"  # set once per worker process by _init_worker


def _init_worker(slots) -> None:
    """Pool initializer: take this worker's device slot. A GPU slot is pinned through CUDA_VISIBLE_DEVICES before
    Warp is imported, so the worker sees (and sizes its batches by the memory of) its own GPU only."""
    global _worker_device
    slot = slots.get()
    if slot == "cpu":
        _worker_device = "cpu"
    else:
        os.environ["CUDA_VISIBLE_DEVICES"] = slot
        _worker_device = "cuda:0"
    import warp as wp

    wp.config.quiet = True
    wp.config.log_level = wp.LOG_WARNING


def _pool_job(job: Job, config: DatasetConfig, out: str) -> dict:
    return run_job(job, config, out, _worker_device)


def device_slots(device: str, workers: int, *, gpu_count: int, visible: str | None = None) -> list[str]:
    """What each worker is pinned to: "cpu", or a CUDA_VISIBLE_DEVICES entry, GPUs dealt round robin.

    ``gpu_count``: the CUDA devices this process sees; ``visible``: its CUDA_VISIBLE_DEVICES (entries may be
    ordinals or UUIDs), None when unset. ``cuda:N`` pins every worker to the N-th visible device."""
    if device == "cpu":
        return ["cpu"] * workers
    ids = [v.strip() for v in visible.split(",")][:gpu_count] if visible else [str(i) for i in range(gpu_count)]
    if device != "cuda":
        ids = [ids[int(device.split(":", 1)[1])]]
    if not ids:
        raise InputError(f"--device {device}", "no CUDA device is visible")
    return [ids[i % len(ids)] for i in range(workers)]


def _run_pool(todo: list[Job], config: DatasetConfig, out: str, runner: RunnerConfig, on_done) -> None:
    import concurrent.futures as cf
    import multiprocessing

    # spawn, not fork: a forked child would inherit the driver's CUDA and thread state
    ctx = multiprocessing.get_context("spawn")
    workers = max(1, min(runner.workers, len(todo)))
    gpu_count = 0
    if runner.device != "cpu":
        import warp as wp

        gpu_count = wp.get_cuda_device_count()
    slots = ctx.Queue()
    for slot in device_slots(runner.device, workers, gpu_count=gpu_count,
                             visible=os.environ.get("CUDA_VISIBLE_DEVICES")):
        slots.put(slot)
    with cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker,
                                initargs=(slots,)) as pool:
        futures = [pool.submit(_pool_job, job, config, out) for job in todo]
        try:
            for fut in cf.as_completed(futures):
                on_done(fut.result())
        except cf.process.BrokenProcessPool:
            raise WorkerDied("a worker process died (out of memory?); finished jobs are kept, "
                               "re-run the same command to resume") from None
        finally:
            for fut in futures:
                fut.cancel()


def import_ray():
    """Ray, or the one-line InputError that says how to install it."""
    try:
        import ray
    except ImportError:
        raise InputError("--ray", f"Ray is not installed; {RAY_INSTALL_HINT}") from None
    return ray


def _run_ray(todo: list[Job], config: DatasetConfig, out: str, runner: RunnerConfig, on_done) -> None:
    ray = import_ray()
    if not ray.is_initialized():
        try:
            if runner.ray_address == "local":
                ray.init(num_cpus=runner.workers, include_dashboard=False, log_to_driver=False)
            else:
                ray.init(address=runner.ray_address, log_to_driver=False)
        except (ConnectionError, ValueError, RuntimeError) as e:  # no cluster there, or a malformed address
            raise InputError(f"--ray {runner.ray_address}",
                             f"cannot connect to a Ray cluster ({_one_line(e)}); start one with `ray start --head` "
                             "or use --ray local") from None
    if runner.device.startswith("cuda"):
        # Ray sets CUDA_VISIBLE_DEVICES to the task's GPU: inside, it is cuda:0
        task, device = ray.remote(num_gpus=1, num_cpus=1)(run_job), "cuda:0"
    else:
        task, device = ray.remote(num_cpus=1)(run_job), "cpu"
    pending = [task.remote(job, config, out, device) for job in todo]
    try:
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            try:
                record = ray.get(done[0])
            except ray.exceptions.RayError as e:  # the task's process died: run_job itself never raises
                raise WorkerDied(f"a Ray task died ({_one_line(e)}); finished jobs are kept, "
                                 "re-run the same command to resume") from None
            on_done(record)
    finally:
        for ref in pending:
            ray.cancel(ref)


# ----------------------------------------------------------------------------------------------------------------
# index and dataset stage


def write_index(out: str, records: dict[str, dict], settings: dict) -> str:
    """``index.json``: the settings once, then every job's record (sorted by object and scale) and totals."""
    from dgn_warp import __version__

    jobs = sorted(records.values(), key=lambda r: (r["object"], r["scale"]))
    done = [r for r in jobs if r["status"] == JobStatus.DONE.value]
    totals = {
        "jobs": len(jobs),
        "done": len(done),
        "failed": sum(r["status"] == JobStatus.FAILED.value for r in jobs),
        "error": sum(r["status"] == JobStatus.ERROR.value for r in jobs),
        "grasps": sum(r["grasps"] for r in done),
        "kept": sum(r["kept"] for r in done),
        "validated_strict": sum(r["validated_strict"] or 0 for r in done),
        "validated_paper": sum(r["validated_paper"] or 0 for r in done),
    }
    index = {"format": "dgn-warp dataset", "format_version": INDEX_FORMAT_VERSION, "dgn_warp_version": __version__,
             "settings": settings, "totals": totals,
             "jobs": [{k: v for k, v in r.items() if k != "settings"} for r in jobs]}
    path = os.path.join(out, "index.json")
    atomic_write_text(path, json.dumps(index, indent=1, sort_keys=True) + "\n")
    return path


def write_dataset_stage(out: str, records: dict[str, dict]) -> str:
    """``dataset.usda``: /Dataset/<object>/<scale> prims, each loading one finished job's stage as a payload.

    Payloads, not copies: the file stays small, and a viewer can open the dataset unloaded and load objects one
    at a time (``usdview --unloaded``). Objects sit on a grid 0.6 m apart, their scales side by side along y;
    time code i shows grasp i of every job, as in the job stages."""
    from pxr import Sdf, Tf, Usd, UsdGeom

    from dgn_warp.stages.writer import TIME_CODES_PER_SECOND, export_layer

    done = sorted((r for r in records.values() if r["status"] == JobStatus.DONE.value),
                  key=lambda r: (r["object"], r["scale"]))
    layer = Sdf.Layer.CreateAnonymous(".usda")
    stage = Usd.Stage.Open(layer, Usd.Stage.LoadNone)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    root = UsdGeom.Xform.Define(stage, "/Dataset")
    stage.SetDefaultPrim(root.GetPrim())
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(max([r["grasps"] - 1 for r in done] + [0]))
    stage.SetTimeCodesPerSecond(TIME_CODES_PER_SECOND)
    stage.SetFramesPerSecond(TIME_CODES_PER_SECOND)
    objects = sorted({r["object"] for r in done})
    columns = max(1, math.ceil(math.sqrt(len(objects))))
    prim_names: dict[str, str] = {}
    for code in objects:
        name = Tf.MakeValidIdentifier(code)
        while name in prim_names.values():
            name += "_"
        prim_names[code] = name
    spacing = 0.6  # [m] more than the largest object (0.3 m across) plus the hand's reach on both sides
    row_height = spacing * max(1, len({r["scale"] for r in done}))  # an object's scales stand in a column
    for k, code in enumerate(objects):
        xf = UsdGeom.Xform.Define(stage, f"/Dataset/{prim_names[code]}")
        xf.AddTranslateOp().Set((spacing * (k % columns), row_height * (k // columns), 0.0))
        xf.GetPrim().CreateAttribute("dgn:objectCode", Sdf.ValueTypeNames.String, custom=True).Set(code)
    by_object: dict[str, int] = {}
    for r in done:
        slot = by_object.get(r["object"], 0)
        by_object[r["object"]] = slot + 1
        path = f"/Dataset/{prim_names[r['object']]}/{Tf.MakeValidIdentifier('scale_' + format(r['scale'], 'g'))}"
        xf = UsdGeom.Xform.Define(stage, path)
        xf.AddTranslateOp().Set((0.0, spacing * slot, 0.0))
        prim = xf.GetPrim()
        prim.GetPayloads().AddPayload(Sdf.Payload("./" + r["stage"], Sdf.Path("/World")))
        for attr, type_name, value in (("dgn:scale", Sdf.ValueTypeNames.Float, r["scale"]),
                                       ("dgn:numGrasps", Sdf.ValueTypeNames.Int, r["grasps"]),
                                       ("dgn:numKept", Sdf.ValueTypeNames.Int, r["kept"])):
            prim.CreateAttribute(attr, type_name, custom=True).Set(value)
    path = os.path.join(out, "dataset.usda")
    export_layer(layer, path, "usda")
    return path


# ----------------------------------------------------------------------------------------------------------------
# the whole run


@dataclasses.dataclass(kw_only=True)
class DatasetRun:
    """What :func:`build_dataset` did: every record in the folder, and what happened in this run."""

    out: str
    records: dict[str, dict]  # job id -> record, all jobs in the folder
    planned: list[Job]  # the jobs this command asked for
    skipped: int  # of those, already finished before this run
    ran: list[dict]  # records of the jobs this run executed
    seconds: float  # [s] wall time of the job phase


def prepare(inputs, config: DatasetConfig, out: str, runner: RunnerConfig):
    """Every check that can fail on bad input, before any compute: the jobs, the output folder and its lock, and
    what is already finished there. Returns (jobs, out, lock, records)."""
    from dgn_warp.devices import resolve_device

    meshes = find_meshes(inputs)
    if not config.scales:
        raise InputError("--scales", "give at least one scale")
    jobs = plan_jobs(meshes, config.scales)
    resolve_device(runner.device)
    if runner.ray_address is not None:
        import_ray()
    _hand(config.hand)
    out = check_output_folder(out)
    lock = lock_output_folder(out)
    try:
        records = read_records(out)
        check_settings(out, records, config.settings())
    except BaseException:
        lock.close()
        raise
    return jobs, out, lock, records


def build_dataset(inputs, config: DatasetConfig, out: str, runner: RunnerConfig = RunnerConfig()) -> DatasetRun:
    """Run every job of ``inputs`` x ``config.scales`` not yet finished in ``out``; write the index and the
    dataset stage. Raises InputError (before any compute) for bad input."""
    jobs, out, lock, records = prepare(inputs, config, out, runner)
    try:
        remove_stale_temporaries(out)
        finished = {JobStatus.DONE.value} | ({JobStatus.FAILED.value} if not runner.retry_failed else set())
        todo = [j for j in jobs if records.get(j.id, {}).get("status") not in finished]
        settings = config.settings()
        ran: list[dict] = []
        bar = _JobProgress(len(todo), len(jobs) - len(todo), runner.progress)
        index_due = [time.perf_counter() + _INDEX_INTERVAL]

        def on_done(record: dict) -> None:
            records[record["job"]] = record
            ran.append(record)
            bar.update(record)
            if time.perf_counter() > index_due[0]:
                t_write = time.perf_counter()
                write_index(out, records, settings)
                took = time.perf_counter() - t_write
                index_due[0] = time.perf_counter() + max(_INDEX_INTERVAL, _INDEX_SHARE * took)

        t = time.perf_counter()
        try:
            if todo:
                (_run_ray if runner.ray_address is not None else _run_pool)(todo, config, out, runner, on_done)
        finally:
            bar.close()
            write_index(out, records, settings)
        seconds = time.perf_counter() - t
        write_dataset_stage(out, records)
        return DatasetRun(out=out, records=records, planned=jobs, skipped=len(jobs) - len(todo), ran=ran,
                          seconds=seconds)
    finally:
        lock.close()


class _JobProgress:
    """A progress bar over jobs: grasps synthesized per second, kept and validated counts; tqdm adds the ETA."""

    def __init__(self, total: int, skipped: int, enabled: bool):
        self.t0 = time.perf_counter()
        self.grasps = self.kept = self.valid = self.failed = 0
        desc = f"dataset ({skipped} done before)" if skipped else "dataset"
        self.bar = progress_bar(total, desc, "job", enabled)

    def update(self, r: dict) -> None:
        if r["status"] == JobStatus.DONE.value:
            self.grasps += r["grasps"]
            self.kept += r["kept"]
            self.valid += r["validated_strict"] or 0
        else:
            self.failed += 1
        rate = self.grasps / max(time.perf_counter() - self.t0, 1e-9)
        self.bar.set_postfix_str(f"{rate:.2f} grasps/s kept={self.kept} validated={self.valid} "
                                 f"failed={self.failed}", refresh=False)
        self.bar.update(1)

    def close(self) -> None:
        self.bar.close()


def summary_table(run: DatasetRun) -> str:
    """Per object (of this command's jobs): jobs done, grasps, kept, validated; then totals and failures."""
    rows: dict[str, dict] = {}
    failures = []
    for job in sorted(run.planned, key=lambda j: (j.object_code, j.scale)):
        rid, code = job.id, job.object_code
        r = run.records.get(rid)
        row = rows.setdefault(code, {"jobs": 0, "done": 0, "grasps": 0, "kept": 0, "strict": 0, "paper": 0,
                                     "validated": False})
        row["jobs"] += 1
        if r is None:
            continue
        if r["status"] == JobStatus.DONE.value:
            row["done"] += 1
            row["grasps"] += r["grasps"]
            row["kept"] += r["kept"]
            if r["validated_strict"] is not None:
                row["validated"] = True
                row["strict"] += r["validated_strict"]
                row["paper"] += r["validated_paper"]
        else:
            failures.append(f"  {rid}: {r['status']}: {r.get('reason', '')}")
    total = {k: sum(row[k] for row in rows.values()) for k in ("jobs", "done", "grasps", "kept", "strict", "paper")}
    total["validated"] = any(row["validated"] for row in rows.values())
    width = max([len("total")] + [len(c) for c in rows])

    def line(name, row):
        kept_pct = 100.0 * row["kept"] / row["grasps"] if row["grasps"] else 0.0
        valid = f"{row['strict']:>8} {row['paper']:>7}" if row["validated"] else f"{'-':>8} {'-':>7}"
        return (f"  {name:<{width}} {row['done']:>4}/{row['jobs']:<4} {row['grasps']:>7} {row['kept']:>6} "
                f"{kept_pct:>6.1f} {valid}")

    head = (f"  {'object':<{width}} {'jobs':>9} {'grasps':>7} {'kept':>6} {'kept %':>6} {'strict':>8} {'paper':>7}")
    out = [head] + [line(c, rows[c]) for c in sorted(rows)] + [line("total", total)]
    synthesized = sum(r["grasps"] for r in run.ran if r["status"] == JobStatus.DONE.value)
    kept = sum(r["kept"] for r in run.ran if r["status"] == JobStatus.DONE.value)
    out.append(f"  this run: {len(run.ran)} jobs in {run.seconds:.1f} s ({run.skipped} already finished), "
               f"{synthesized / max(run.seconds, 1e-9):.2f} grasps/s, {kept / max(run.seconds, 1e-9):.2f} kept/s")
    if failures:
        out.append("  not finished:")
        out.extend(failures)
    out.append(f"  dataset: {os.path.join(run.out, 'dataset.usda')}  index: {os.path.join(run.out, 'index.json')}")
    return "\n".join(out)


# ----------------------------------------------------------------------------------------------------------------
# reading a dataset back: evaluation and DexGraspNet's layout


class GraspSelection(str, enum.Enum):
    ALL = "all"  # every synthesized grasp
    PASSED = "passed"  # those that pass the energy filter
    VALIDATED = "validated"  # those that passed the filter and the strict simulation criterion


def finished_jobs(out: str) -> list[dict]:
    """Records of the finished jobs in ``out``, sorted by object and scale; InputError if it is no dataset."""
    if not os.path.isdir(os.path.join(out, "jobs")):
        raise InputError(out, "not a dgn-warp dataset folder (no jobs/)")
    return sorted((r for r in read_records(out).values() if r["status"] == JobStatus.DONE.value),
                  key=lambda r: (r["object"], r["scale"]))


def _selected(grasps, which: GraspSelection):
    import numpy as np

    if which is GraspSelection.ALL:
        return grasps
    mask = np.asarray(grasps.passed_filter, dtype=bool)
    if which is GraspSelection.VALIDATED:
        mask &= np.asarray(grasps.sim_success_strict, dtype=bool)
    return grasps.subset(mask)


def export_dexgraspnet(out: str, folder: str, *, which: GraspSelection = GraspSelection.PASSED) -> list[str]:
    """DexGraspNet's layout: ``folder/<object-code>.npy``, each an object array of ``{"scale", "qpos"}`` dicts
    holding the ``which`` grasps of every finished scale of that object. Written atomically; returns the paths."""
    import numpy as np

    from dgn_warp.io_utils import atomic_path
    from dgn_warp.reference_format import to_reference
    from dgn_warp.stages import read_grasp_stage

    by_object: dict[str, list[dict]] = {}
    for r in finished_jobs(out):
        grasps, info = read_grasp_stage(os.path.join(out, r["stage"]))
        by_object.setdefault(r["object"], []).extend(to_reference(_selected(grasps, which), info["object_scale"]))
    os.makedirs(folder, exist_ok=True)
    paths = []
    for code, entries in by_object.items():
        path = os.path.join(folder, f"{code}.npy")
        with atomic_path(path) as tmp:
            with open(tmp, "wb") as f:  # a file object: np.save would append .npy to a bare path
                np.save(f, np.array(entries, dtype=object), allow_pickle=True)
        paths.append(path)
    return paths


def evaluate_dataset(out: str, *, sheets: bool = True, sheet_count: int = 12, mu: float = 1.0):
    """The quality table over a dataset, one row per object (all its scales) and a total row; Q1 is computed
    where validation did not store it, for the filter-passing grasps. With ``sheets``, one contact sheet per
    object (``out/sheets/<object>.png``, its best grasps at its largest scale). Returns (rows, sheet paths)."""
    import numpy as np

    from dgn_warp.grasps import GraspSet
    from dgn_warp.metrics import quality_row
    from dgn_warp.objects import object_from_arrays
    from dgn_warp.pipeline.validator import with_q1
    from dgn_warp.render import render_contact_sheet
    from dgn_warp.stages import read_grasp_stage

    jobs = finished_jobs(out)
    if not jobs:
        raise InputError(out, "holds no finished job")
    per_object: dict[str, list] = {}
    hand = None
    for r in jobs:
        grasps, info = read_grasp_stage(os.path.join(out, r["stage"]))
        hand = hand if hand is not None and hand.name == grasps.hand else _hand(r["settings"]["hand"])
        obj = object_from_arrays(info["object_vertices"], info["object_faces"], scale=info["object_scale"],
                                 source=info["object_source"])
        grasps = with_q1(hand, obj, grasps, grasps.passed_filter & ~np.isfinite(grasps.q1), friction=mu)
        per_object.setdefault(r["object"], []).append((grasps, obj))
    rows, paths = [], []
    everything = []
    for code, items in per_object.items():
        merged = GraspSet.concatenate([g for g, _ in items])
        everything.append(merged)
        rows.append((code, quality_row(merged, hand)))
        if sheets:
            grasps, obj = items[-1]  # the largest scale: the easiest to see
            q1 = np.nan_to_num(grasps.q1, nan=-1.0)
            order = np.lexsort((grasps.energy, -q1, ~grasps.passed_filter, ~grasps.sim_success,
                                ~grasps.sim_success_strict))
            paths.append(render_contact_sheet(os.path.join(out, "sheets", f"{code}.png"), hand, grasps, obj.vertices,
                                              obj.faces, indices=order[:sheet_count],
                                              title=f"{hand.name} / {code} at {obj.scale:g} m"))
    rows.append(("total", quality_row(GraspSet.concatenate(everything), hand)))
    return rows, paths
