"""One job (runs in a worker process or a Ray task): the pipeline on one (object, scale), then its stage and then
its record, each written atomically."""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import os
import socket
import time

from dgn_warp.dataset.config import DatasetConfig, Job, JobStatus
from dgn_warp.errors import InputError
from dgn_warp.io_utils import atomic_write_text


@functools.lru_cache(maxsize=4)
def cached_hand(spec: str):
    from dgn_warp.hands import load_hand

    return load_hand(spec)


@functools.lru_cache(maxsize=8)
def compiled_for(device: str) -> str:
    import warp as wp

    from dgn_warp.warmup import compile_kernels

    compile_kernels(wp.get_device(device))
    return device


def one_line(exc: BaseException) -> str:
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
        record.update(status=JobStatus.ERROR.value, reason=one_line(e))
    record["seconds"] = round(time.perf_counter() - t0, 3)
    record["finished"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    atomic_write_text(os.path.join(out, job.record_path), json.dumps(record, indent=1, sort_keys=True) + "\n")
    return record


def _synthesize_job(job: Job, config: DatasetConfig, out: str, device: str) -> dict:
    import numpy as np
    import warp as wp

    from dgn_warp.config import SynthesisConfig
    from dgn_warp.objects import load_object
    from dgn_warp.pipeline.synthesizer import Synthesizer
    from dgn_warp.stages import write_grasp_stage

    hand = cached_hand(config.hand)
    compiled_for(device)
    obj = load_object(job.mesh, scale=job.scale)
    cfg = SynthesisConfig.from_settings(num_grasps=config.grasps, steps=config.steps, seed=config.seed,
                                        batch_size=config.batch_size, closure_friction=config.closure_friction,
                                        fc_friction=config.fc_friction)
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
    # the stage names the mesh as the job does (relative to the dataset's mesh folder), not as it was opened
    write_grasp_stage(stage, grasps, hand=hand, obj=dataclasses.replace(obj, source=job.mesh))
    return {**counts, "stage": job.stage_path, "stage_bytes": os.path.getsize(stage), "stage_sha256": _sha256(stage),
            "synth_seconds": round(t_synth, 3), "validate_seconds": round(t_validate, 3)}
