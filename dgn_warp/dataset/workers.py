"""Running many jobs: a spawn process pool (one worker per core, or per GPU pinned through CUDA_VISIBLE_DEVICES
before Warp starts) or Ray tasks. ``on_done`` gets each job's record as it finishes."""

from __future__ import annotations

import os

from dgn_warp.dataset.config import DatasetConfig, Job, RunnerConfig
from dgn_warp.dataset.job import one_line, run_job
from dgn_warp.errors import InputError

RAY_INSTALL_HINT = "pip install 'dgn-warp[ray]'"


class WorkerDied(RuntimeError):
    """A worker process ended without returning its job (killed, out of memory); finished jobs are kept."""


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


def run_pool(todo: list[Job], config: DatasetConfig, out: str, runner: RunnerConfig, on_done) -> None:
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


def run_ray(todo: list[Job], config: DatasetConfig, out: str, runner: RunnerConfig, on_done) -> None:
    ray = import_ray()
    if not ray.is_initialized():
        try:
            if runner.ray_address == "local":
                ray.init(num_cpus=runner.workers, include_dashboard=False, log_to_driver=False)
            else:
                ray.init(address=runner.ray_address, log_to_driver=False)
        except (ConnectionError, ValueError, RuntimeError) as e:  # no cluster there, or a malformed address
            raise InputError(f"--ray {runner.ray_address}",
                             f"cannot connect to a Ray cluster ({one_line(e)}); start one with `ray start --head` "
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
                raise WorkerDied(f"a Ray task died ({one_line(e)}); finished jobs are kept, "
                                 "re-run the same command to resume") from None
            on_done(record)
    finally:
        for ref in pending:
            ray.cancel(ref)
