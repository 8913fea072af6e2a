"""A whole dataset run: every check first, then the jobs not yet finished, the index and the dataset stage; and the
summary table the CLI prints."""

from __future__ import annotations

import dataclasses
import os
import time

from dgn_warp.dataset.config import DatasetConfig, Job, JobStatus, RunnerConfig
from dgn_warp.dataset.inputs import check_output_folder, find_meshes, plan_jobs
from dgn_warp.dataset.job import cached_hand
from dgn_warp.dataset.records import (check_settings, lock_output_folder, read_records, remove_stale_temporaries,
                                      write_dataset_stage, write_index)
from dgn_warp.dataset.workers import import_ray, run_pool, run_ray
from dgn_warp.errors import InputError
from dgn_warp.progress import progress_bar

# While jobs finish the driver rewrites index.json at most every 2 s, and at most every 10x the time the last rewrite
# took, so that with tens of thousands of records it spends under a tenth of its time on the index.
_INDEX_INTERVAL = 2.0  # [s]
_INDEX_SHARE = 10.0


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
    scales = config.object_scales()
    if not scales:
        raise InputError("--scales", "give at least one scale")
    jobs = plan_jobs(meshes, scales)
    resolve_device(runner.device)
    if runner.ray_address is not None:
        import_ray()
    cached_hand(config.hand)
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
    """Run every job of ``inputs`` x ``config.object_scales()`` not yet finished in ``out``; write the index and the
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
                (run_ray if runner.ray_address is not None else run_pool)(todo, config, out, runner, on_done)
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
