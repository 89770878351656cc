"""``uavbench run``'s engine: every unfinished cell of an experiment through the planner interface, one
record per run, written by this driver as each group finishes.

The flow: the experiment's cells (:mod:`bench.experiment`) less those with a finished record
(:func:`bench.results.store.finished_hashes`) -> groups that share a training (:mod:`bench.run.groups`) ->
a backend (:mod:`bench.run.backends`: in this process, a process pool or Ray) -> records
(:class:`bench.results.record.Record`) written atomically to ``OUT/runs/NAME/records/`` by
:func:`bench.results.store.write_record`, with the progress on stderr (:mod:`bench.run.progress`).

A group whose records all exist (same config hash) is skipped, so a rerun after a kill resumes where it
stopped and loses nothing finished; trained models are cached in ``OUT/runs/NAME/models/``
(:mod:`bench.run.models`). ``results/runs/`` is not committed, so ``make bench`` on a fresh clone runs
everything; the reports it writes, ``runs.csv`` included, are.
"""

from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from bench.experiment import Experiment
from bench.results.record import Record
from bench.results.store import finished_hashes, records_path, run_lock, write_record
from bench.run.backends import Backend, InProcess, ProcessPool, RayCluster, cluster_address, drive
from bench.run.groups import Group, make_groups
from bench.run.progress import Progress, hms


@dataclass
class RunSummary:
    total: int
    skipped_done: int
    ran: int
    failed: list[str]
    records_dir: Path
    wall_s: float

    @property
    def ok(self) -> bool:
        return not self.failed


def run_experiment(exp: Experiment, out: str | Path = "results", jobs: int = 1, backend: str = "local",
                   address: str | None = None, threads: int | None = None, stream: TextIO | None = None,
                   ray_init: dict[str, Any] | None = None) -> RunSummary:
    """Run every unfinished cell of ``exp``; records go to ``OUT/runs/NAME/records/``."""
    if jobs < 1:
        raise ValueError(f"--jobs must be >= 1, got {jobs}")
    if backend not in ("local", "ray"):
        raise ValueError(f"--backend must be local or ray, got {backend!r}")
    if threads is not None and not 1 <= threads <= 1024:
        raise ValueError(f"--threads must be in 1..1024, got {threads}")
    if backend == "ray" and address is not None:
        cluster_address(address)  # a cluster that is not there: one line before anything is written
    stream = stream or sys.stderr
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"{out}: --out names an existing file, not a folder")
    with run_lock(out / "runs" / exp.name):
        return _run_locked(exp, out, jobs, backend, address, threads, stream, ray_init)


def _run_locked(exp: Experiment, out: Path, jobs: int, backend: str, address: str | None, threads: int | None,
                stream: TextIO, ray_init: dict[str, Any] | None) -> RunSummary:
    records_dir = records_path(out, exp.name)
    models_dir = out / "runs" / exp.name / "models"
    cores = os.cpu_count() or 1
    threads = threads or max(1, cores // jobs)
    t0 = time.perf_counter()

    cells = exp.cells()
    done = finished_hashes(records_dir, stream)
    todo = [c for c in cells if c.config_hash not in done]
    groups = make_groups(exp, todo)
    print(f"uavbench run {exp.name}: {len(cells)} cells, {len(cells) - len(todo)} already done, "
          f"{len(todo)} to run in {len(groups)} groups; backend={backend} jobs={jobs} threads/worker={threads}; "
          f"records in {records_dir}", file=stream, flush=True)
    prog = Progress(total=len(cells), done=len(cells) - len(todo), jobs=jobs, stream=stream)
    prog.plan(groups)
    failed: list[str] = []

    def finished(group: Group, records: list[Record] | None, seconds: float, err: str | None) -> None:
        if err is not None:
            failed.append(f"{group.describe()}: {err}")
            prog.finish(group, seconds, note=f" FAILED: {err}")
            return
        assert records is not None
        for rec in records:
            rec.manifest.backend, rec.manifest.jobs, rec.manifest.wall_s = backend, jobs, rec.manifest.group_wall_s
            write_record(records_dir, rec)
        skipped = [r for r in records if r.status == "skipped"]
        note = f" ({len(skipped)} skipped: {skipped[0].reason})" if skipped else ""
        prog.finish(group, seconds, note)

    drive(_backend(backend, str(models_dir), jobs, threads, address, stream, ray_init or {}), groups, prog, finished)

    summary = RunSummary(len(cells), len(cells) - len(todo), len(todo), failed, records_dir,
                         time.perf_counter() - t0)
    print(f"uavbench run {exp.name}: finished in {hms(summary.wall_s)}; {len(failed)} group(s) failed",
          file=stream, flush=True)
    for f in failed:
        print(f"  failed: {f}", file=stream)
    return summary


def _backend(name: str, models_dir: str, jobs: int, threads: int, address: str | None, stream: TextIO,
             ray_init: dict[str, Any]) -> Backend:
    if name == "ray":
        return RayCluster(models_dir, jobs, threads, address, ray_init)
    if jobs == 1:
        return InProcess(models_dir, threads, stream)
    return ProcessPool(models_dir, jobs, threads)
