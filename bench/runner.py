"""The benchmark runner: every cell of an experiment through the planner interface, one record per run.

Layout under ``OUT`` (default ``results/``)::

    OUT/runs/NAME/records/<run id>.json   one record per cell (written atomically: tmp file + rename)
    OUT/runs/NAME/models/<hash>.*         trained models, so a resumed run does not train again

(``results/runs/`` is not committed, so ``make bench`` on a fresh clone runs everything; the reports it
writes, ``runs.csv`` included, are.)

Work is grouped by training: a learner is built on the train map, ``fit(budget)`` once, then
``transfer``-red to every test map and evaluated there; a non-learner is built per test map, ``fit`` and
evaluated. A group whose records all exist (same config hash) is skipped, so a rerun after a kill resumes
where it stopped and loses nothing finished.

One run at a time per records folder: ``run_experiment`` holds an ``fcntl`` lock on
``OUT/runs/NAME/.lock`` while it works, so a second ``uavbench run`` on the same folder refuses at once
(one line, exit 2) instead of doing the same work and overwriting the first one's records.

Records are read back through :func:`load_records`, which checks each one's shape: a file that is not a
record (a JSON list, a record without ``config_hash`` or ``cell``, bare ``NaN``) is reported by path and
skipped, never counted. Records are written as strict JSON (non-finite numbers become ``null``).

Backends: ``local`` runs groups in ``jobs`` worker processes (``jobs=1``: in this process), each limited
to ``threads`` torch/BLAS threads so workers do not fight over the cores; ``ray`` sends the same groups
to a Ray cluster (``pip install uavbench[ray]``). Either way the driver writes the records.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import sys
import time
import traceback
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, TextIO

from bench.atomic import write_text
from bench.cli import dumps
from bench.experiment import Cell, Experiment
from bench.results.provenance import git_commit, machine, package_versions

SCHEMA = 1


# ---- groups of cells that share one training ----------------------------------------------------------
@dataclass
class Group:
    """Cells that share a planner instance's training: one per test map (a single cell for non-learners)."""

    cells: list[Cell]
    experiment: str
    learns: bool

    @property
    def head(self) -> Cell:
        return self.cells[0]

    def describe(self) -> str:
        c = self.head
        if not self.learns:
            return c.describe()
        maps = ",".join(x.test_map for x in self.cells)
        return c.describe().replace(f"->{c.test_map}", f"->{maps}")


def make_groups(exp: Experiment, cells: Iterable[Cell]) -> list[Group]:
    from planners import PLANNERS

    groups: dict[str, Group] = {}
    for c in cells:
        learns = PLANNERS[c.planner].learns
        key = c.train_hash if learns else c.config_hash
        groups.setdefault(key, Group([], exp.name, learns)).cells.append(c)
    return list(groups.values())


# ---- one group, in a worker ---------------------------------------------------------------------------
def set_threads(threads: int) -> None:
    """Limit this process to ``threads`` intra-op threads (torch, OpenMP, BLAS)."""
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[var] = str(threads)
    if "torch" in sys.modules:
        import torch

        torch.set_num_threads(threads)


def _worker_init(threads: int) -> None:
    _die_with_parent()
    set_threads(threads)


def _die_with_parent() -> None:
    """Linux: the kernel kills this worker when the runner dies (even by SIGKILL), so a killed run leaves
    no orphan training on the cores; elsewhere workers stop when they next read their closed queue."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes
    import signal

    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass
    if os.getppid() == 1:  # the parent died before prctl took effect
        os._exit(1)


def run_group(group: Group, models_dir: str | None = None, threads: int = 1) -> list[dict[str, Any]]:
    """Run one group of cells and return their records (the caller writes them).

    A planner that refuses a combination (``ValueError`` from its constructor or ``transfer``) gives a
    ``skipped`` record with the reason; any other exception propagates.
    """
    from planners import PLANNERS

    set_threads(threads)
    cls = PLANNERS[group.head.planner]
    t_wall, t_cpu = time.perf_counter(), time.process_time()
    started = _now()
    head = group.head
    records: list[dict[str, Any]] = []
    fit_s, train_info, model_note = 0.0, {}, None

    # planners with a ``threads`` setting (the torch ones) get the worker's share unless the file sets it;
    # it is recorded in the manifest, not in the config hash, so changing --jobs does not rerun finished cells
    extra = {"threads": threads} if "threads" in cls.defaults and "threads" not in head.settings else {}
    if group.learns:
        assert head.train_map is not None
        try:
            planner = cls(head.env_config(head.train_map), seed=head.seed, **head.settings, **extra)
        except ValueError as exc:
            return [_skipped(c, group, f"{exc}", started) for c in group.cells]
        set_threads(threads)  # the planner may have imported torch just now
        model_path = Path(models_dir) / head.train_hash if models_dir else None
        loaded = _try_load(planner, model_path)
        if loaded is None:
            planner.fit(head.budget)
            fit_s = planner.timings.fit_s
            model_note = _try_save(planner, model_path, fit_s)
        else:
            fit_s, model_note = loaded, "loaded from cache"
        train_info = dict(planner.info)
        steps = getattr(planner, "num_timesteps", None)  # what was trained (rollouts may overshoot the budget)
        if isinstance(steps, int):
            train_info["trained_steps"] = steps
        for c in group.cells:
            try:
                test = planner.transfer(c.env_config(c.test_map))
            except ValueError as exc:
                records.append(_skipped(c, group, f"transfer: {exc}", started))
                continue
            records.append(_evaluate_cell(test, c, group, fit_s, train_info, model_note, started))
    else:
        for c in group.cells:
            try:
                planner = cls(c.env_config(c.test_map), seed=c.seed, **c.settings, **extra)
            except ValueError as exc:
                records.append(_skipped(c, group, f"{exc}", started))
                continue
            set_threads(threads)
            planner.fit(c.budget)
            records.append(_evaluate_cell(planner, c, group, planner.timings.fit_s, {}, None, started))

    wall, cpu = time.perf_counter() - t_wall, time.process_time() - t_cpu
    for r in records:
        r["manifest"].update(group_wall_s=wall, group_cpu_s=cpu, threads=threads, finished=_now())
    return records


def _evaluate_cell(planner: Any, c: Cell, group: Group, fit_s: float, train_info: dict[str, Any],
                   model_note: str | None, started: str) -> dict[str, Any]:
    from bench.evaluate import evaluate

    t = planner.timings
    d0, n0, p0, k0 = t.decision_s_total, t.n_decisions, t.plan_s_total, t.n_plans
    w0, c0 = time.perf_counter(), time.process_time()
    res = evaluate(planner, episodes=c.episodes, seed=c.seed)
    eval_wall, eval_cpu = time.perf_counter() - w0, time.process_time() - c0
    n_dec, n_plans = t.n_decisions - n0, t.n_plans - k0
    summary = res.summary()
    metrics = {k: summary[k] for k in _metric_keys(summary)}
    metrics["decision_ms"] = 1e3 * (t.decision_s_total - d0) / n_dec if n_dec else 0.0
    metrics["plan_s"] = (t.plan_s_total - p0) / n_plans if n_plans else 0.0
    metrics["fit_s"] = fit_s
    if "unreachable_cells" in summary:  # unreachable = "ignore": coverage above is over the reachable part
        metrics["unreachable_cells"] = summary["unreachable_cells"]
    rec = _base_record(c, group, "ok", started)
    rec["metrics"] = metrics
    rec["episodes"] = [{k: getattr(e, k) for k in _EPISODE_KEYS} for e in res.episodes]
    rec["timings"] = {"fit_s": fit_s, "eval_wall_s": eval_wall, "eval_cpu_s": eval_cpu, "n_decisions": n_dec,
                      "n_plans": n_plans}
    rec["info"] = _jsonable({**train_info, **planner.info})
    if model_note:
        rec["manifest"]["model"] = model_note
    if group.learns:
        absolute = absolute_metric(planner, c)
        if absolute is not None:
            rec["absolute"] = absolute
    return rec


#: marl-eval's absolute metric: ``UAVBENCH_ABSOLUTE=10 uavbench run ...`` re-evaluates every learner's final
#: policy with 10x the cell's episodes into its record's ``absolute`` (workers inherit the environment).
#: Unset or 0: skipped. It is not part of the config hash, so finished records are not rerun for it.
ABSOLUTE_ENV = "UAVBENCH_ABSOLUTE"
_EPISODE_KEYS = ("coverage", "full_coverage", "steps", "makespan_ratio", "energy", "collisions_obstacle",
                 "collisions_uav", "waits", "nfz_entries", "episode_return")


def absolute_metric(planner: Any, c: Cell) -> dict[str, Any] | None:
    """The final policy evaluated on ``$UAVBENCH_ABSOLUTE`` x the cell's episodes (episode seeds from the
    cell's seed, as the record's own), after the record's timings were taken; None when unset."""
    from bench.evaluate import evaluate

    raw = os.environ.get(ABSOLUTE_ENV, "").strip()
    if not raw.isdigit():
        if raw:
            raise ValueError(f"{ABSOLUTE_ENV}={raw!r}: must be a whole number of times the episodes (e.g. 10)")
        return None
    factor = int(raw)
    if factor == 0:
        return None
    res = evaluate(planner, episodes=factor * c.episodes, seed=c.seed)
    summary = res.summary()
    return {"factor": factor, "metrics": {k: summary[k] for k in _metric_keys(summary)},
            "episodes": [{k: getattr(e, k) for k in _EPISODE_KEYS} for e in res.episodes]}


def _metric_keys(summary: dict[str, Any]) -> list[str]:
    from envs.metrics import SUMMARY_KEYS

    return [k for k in SUMMARY_KEYS if k in summary]


def _base_record(c: Cell, group: Group, status: str, started: str) -> dict[str, Any]:
    from planners import PLANNERS

    cls = PLANNERS[c.planner]
    return {
        "schema": SCHEMA, "id": c.run_id, "experiment": group.experiment, "status": status,
        "config_hash": c.config_hash, "train_hash": c.train_hash if group.learns else None,
        "cell": {**c.key(), "label": c.label or cls.label or c.planner, "learns": cls.learns, "offline": cls.offline,
                 "recurrent": cls.recurrent,
                 "budget_unit": budget_unit(cls, c)},
        "manifest": {"config_hash": c.config_hash, "seed": c.seed, "budget": c.budget, "started": started,
                     "git": dict(git_commit()), "packages": dict(package_versions()), "machine": dict(machine()),
                     "pid": os.getpid()},
    }


def budget_unit(cls: Any, c: Cell) -> str:
    """What a budget counts: the planner's ``budget_unit`` attribute, else the experiment's, else a default."""
    unit = getattr(cls, "budget_unit", None) or c.budget_unit
    return unit or ("agent-steps" if cls.learns else "planner units")


def _skipped(c: Cell, group: Group, reason: str, started: str) -> dict[str, Any]:
    rec = _base_record(c, group, "skipped", started)
    rec["reason"] = reason
    return rec


def _try_load(planner: Any, path: Path | None) -> float | None:
    """Load a cached model; return its recorded training time, or None when there is none (or it does not
    read back as one: the model is then trained again)."""
    from envs.maps import FileRefused, read_regular_file

    if path is None:
        return None
    meta = path.with_suffix(".json")
    if not meta.exists():
        return None
    try:
        info = json.loads(read_regular_file(meta, 1 << 24, "model cache record"), parse_constant=_refuse_constant)
    except (OSError, FileRefused, ValueError):
        return None
    if not isinstance(info, dict) or not isinstance(info.get("file"), str) or not _is_number(info.get("fit_s")):
        return None
    try:
        planner.load(info["file"])
    except (NotImplementedError, OSError, ValueError, KeyError):
        return None
    if isinstance(info.get("info"), dict):
        planner.info.update(info["info"])
    return float(info["fit_s"])


def _try_save(planner: Any, path: Path | None, fit_s: float) -> str | None:
    if path is None:
        return None
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        saved = planner.save(path)
    except NotImplementedError:
        return None
    saved = Path(saved) if saved else path
    write_text(path.with_suffix(".json"), dumps({"file": str(saved), "fit_s": fit_s,
                                                 "info": _jsonable(dict(planner.info))}))
    return f"saved to {saved}"


def _jsonable(obj: Any) -> Any:
    return json.loads(json.dumps(obj, default=lambda o: o.item() if hasattr(o, "item") else str(o)))


def _now() -> str:
    return datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


# ---- records on disk ----------------------------------------------------------------------------------
def write_record(records_dir: Path, rec: dict[str, Any]) -> Path:
    records_dir.mkdir(parents=True, exist_ok=True)
    path = records_dir / f"{rec['id']}.json"
    write_text(path, dumps(rec, indent=1, sort_keys=True) + "\n")  # strict JSON: no bare NaN
    return path


def records_path(out: str | Path, experiment: str) -> Path:
    """Where the records of ``experiment`` (a name, or an experiment file's path) live under ``out``."""
    name = str(experiment)
    if name.endswith(".toml") or "/" in name:  # a file: its records are under the name it declares
        from bench.experiment import load_experiment

        name = load_experiment(name).name
    return Path(out) / "runs" / name / "records"


MAX_RECORD_BYTES = 64 << 20
STATUSES = ("ok", "skipped", "failed")
#: what the runner, the reports and the studies read from a record's ``cell``: key -> accepted types
_CELL: dict[str, tuple[type, ...]] = {
    "planner": (str,), "train_map": (str, type(None)), "test_map": (str,), "uavs": (int,), "actions": (int,),
    "reward": (str,), "seed": (int,), "budget": (int, type(None)), "episodes": (int,), "label": (str,),
    "learns": (bool,), "offline": (bool,), "budget_unit": (str,)}


def _refuse_constant(name: str) -> Any:
    raise ValueError(f"bare {name} (not strict JSON)")


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def check_record(rec: Any) -> str | None:
    """Why ``rec`` is not a record the reports can count (None: it is one)."""
    if not isinstance(rec, dict):
        return f"holds a JSON {type(rec).__name__}, not a record object"
    for key in ("id", "config_hash", "status"):
        if not isinstance(rec.get(key), str) or not rec.get(key):
            return f"no {key!r} (or not a string)"
    if rec["status"] not in STATUSES:
        return f"status {rec['status']!r} is not one of {', '.join(STATUSES)}"
    cell = rec.get("cell")
    if not isinstance(cell, dict):
        return "no 'cell' object"
    for key, types in _CELL.items():
        v = cell.get(key)
        if key not in cell or not isinstance(v, types) or (isinstance(v, bool) and bool not in types):
            return f"cell {key!r} is missing or not {' or '.join(t.__name__ for t in types)}"
    if "settings" in cell and not isinstance(cell["settings"], dict):
        return "cell 'settings' is not an object"
    man = rec.get("manifest")
    if not isinstance(man, dict) or not isinstance(man.get("git"), dict):
        return "no 'manifest' object with a 'git' object"
    if rec["status"] == "ok":
        m = rec.get("metrics")
        if not isinstance(m, dict) or not m:
            return "status ok but no 'metrics' object"
        bad = sorted(k for k, v in m.items() if not _is_number(v))
        if bad:
            return f"metric {bad[0]!r} is not a finite number ({m[bad[0]]!r})"
        mach = man.get("machine")
        if not isinstance(mach, dict) or "cpu" not in mach or "cores" not in mach:
            return "status ok but no manifest 'machine' (cpu, cores)"
        if not isinstance(man.get("packages"), dict):
            return "status ok but no manifest 'packages'"
    if "info" in rec and not isinstance(rec["info"], dict):
        return "'info' is not an object"
    return None


def load_records(records_dir: Path, stream: TextIO | None = None) -> list[dict[str, Any]]:
    """Every finished record in a folder (half-written temporary files are ignored). A file that is not a
    record (not strict JSON, a list, a record without ``config_hash`` or ``cell``, not a regular file) is
    reported on ``stream`` (stderr) by path and skipped: it is never counted, and its cell is run again."""
    from envs.maps import FileRefused, read_regular_file

    out = []
    for p in sorted(Path(records_dir).glob("*.json")):
        try:
            rec = json.loads(read_regular_file(p, MAX_RECORD_BYTES, "record file").decode("utf-8"),
                             parse_constant=_refuse_constant)
            why = check_record(rec)
        except (FileRefused, UnicodeDecodeError, ValueError, RecursionError) as exc:
            why = f"not a JSON record ({str(exc).splitlines()[0][:120]})"
        except OSError as exc:
            why = f"cannot read ({exc.strerror or exc})"
        if why is not None:
            print(f"uavbench: warning: {p}: {why}; skipped", file=stream or sys.stderr)
            continue
        out.append(rec)
    return out


class RunLocked(ValueError):
    """Another ``uavbench run`` holds the records folder (one line: the CLI exits 2)."""


@contextlib.contextmanager
def run_lock(folder: Path) -> Iterator[Path]:
    """Hold an exclusive lock on ``folder/.lock`` (``fcntl.flock``, released when the process ends, even by
    SIGKILL), or raise :class:`RunLocked` at once if another process holds it."""
    try:
        import fcntl
    except ImportError:  # not POSIX: no lock (the records stay atomic)
        yield folder
        return
    path = folder / ".lock"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(path, os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o644)
    except OSError as exc:
        raise ValueError(f"{folder}: cannot create the records folder ({exc.strerror or exc})") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip() or "?"
            raise RunLocked(f"{folder}: another uavbench run (pid {holder}) is working on these records; wait "
                            f"for it to finish, or use another --out") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield path
    finally:
        os.close(fd)  # releases the lock


def finished_hashes(records_dir: Path, stream: TextIO | None = None) -> set[str]:
    return {r["config_hash"] for r in load_records(records_dir, stream) if r.get("status") in ("ok", "skipped")}


# ---- progress -----------------------------------------------------------------------------------------
@dataclass
class Progress:
    """Cells done, what runs now and an estimate of the time left, printed one line per event."""

    total: int
    done: int = 0
    jobs: int = 1
    stream: TextIO = field(default_factory=lambda: sys.stderr)
    t0: float = field(default_factory=time.perf_counter)
    _cell_s: dict[str, list[float]] = field(default_factory=dict)
    _pending: dict[str, int] = field(default_factory=dict)

    def plan(self, groups: list[Group]) -> None:
        for g in groups:
            self._pending[g.head.planner] = self._pending.get(g.head.planner, 0) + len(g.cells)

    def start(self, group: Group) -> None:
        self._say(f"start {group.describe()}")

    def finish(self, group: Group, seconds: float, note: str = "") -> None:
        n = len(group.cells)
        self.done += n
        self._pending[group.head.planner] -= n
        self._cell_s.setdefault(group.head.planner, []).extend([seconds / n] * n)
        self._say(f"done  {group.describe()} in {seconds:.1f}s{note}")

    def time_left(self) -> tuple[float, int]:
        """Seconds left for the cells of planners already timed (their mean cell time x cells left /
        workers), and the number of cells left of planners not timed yet (no honest guess for those)."""
        work, untimed = 0.0, 0
        for p, n in self._pending.items():
            if p in self._cell_s:
                work += n * sum(self._cell_s[p]) / len(self._cell_s[p])
            else:
                untimed += n
        return work / max(1, self.jobs), untimed

    def _say(self, msg: str) -> None:
        left, untimed = self.time_left()
        eta = f"~{_hms(left)} left" if self._cell_s else "time left unknown"
        if untimed and self._cell_s:
            eta += f" + {untimed} untimed cells"
        print(f"[{self.done}/{self.total} cells, {_hms(time.perf_counter() - self.t0)} elapsed, {eta}] {msg}",
              file=self.stream, flush=True)


def _hms(s: float) -> str:
    s = int(s)
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"


# ---- the run ------------------------------------------------------------------------------------------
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

    def finished(group: Group, records: list[dict[str, Any]] | None, seconds: float, err: str | None) -> None:
        if err is not None:
            failed.append(f"{group.describe()}: {err}")
            prog.finish(group, seconds, note=f" FAILED: {err}")
            return
        assert records is not None
        for rec in records:
            rec["manifest"].update(backend=backend, jobs=jobs, wall_s=rec["manifest"].get("group_wall_s"))
            write_record(records_dir, rec)
        skipped = [r for r in records if r["status"] == "skipped"]
        note = f" ({len(skipped)} skipped: {skipped[0]['reason']})" if skipped else ""
        prog.finish(group, seconds, note)

    mdir = str(models_dir)
    if backend == "ray":
        _run_ray(groups, mdir, jobs, threads, address, prog, finished, ray_init or {})
    elif jobs == 1:
        for g in groups:
            prog.start(g)
            t = time.perf_counter()
            try:
                recs, err = run_group(g, mdir, threads), None
            except Exception as exc:  # noqa: BLE001 - one failing cell must not stop a 45-minute run
                recs, err = None, _one_line(exc)
                traceback.print_exc(file=stream)
            finished(g, recs, time.perf_counter() - t, err)
    else:
        _run_pool(groups, mdir, jobs, threads, prog, finished)

    summary = RunSummary(len(cells), len(cells) - len(todo), len(todo), failed, records_dir,
                         time.perf_counter() - t0)
    print(f"uavbench run {exp.name}: finished in {_hms(summary.wall_s)}; {len(failed)} group(s) failed",
          file=stream, flush=True)
    for f in failed:
        print(f"  failed: {f}", file=stream)
    return summary


Finished = Callable[[Group, "list[dict[str, Any]] | None", float, "str | None"], None]


def _run_pool(groups: list[Group], mdir: str, jobs: int, threads: int, prog: Progress, finished: Finished) -> None:
    import multiprocessing as mp

    ctx = mp.get_context("spawn")  # a clean interpreter per worker: no forked torch thread pools
    queue = list(groups)
    running: dict[Future[list[dict[str, Any]]], tuple[Group, float]] = {}
    with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_worker_init,
                             initargs=(threads,)) as pool:
        while queue or running:
            while queue and len(running) < jobs:  # submit only what can start, so "start" is true
                g = queue.pop(0)
                prog.start(g)
                running[pool.submit(run_group, g, mdir, threads)] = (g, time.perf_counter())
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            for fut in done:
                g, t = running.pop(fut)
                try:
                    finished(g, fut.result(), time.perf_counter() - t, None)
                except Exception as exc:  # noqa: BLE001
                    finished(g, None, time.perf_counter() - t, _one_line(exc))


def _run_ray(groups: list[Group], mdir: str, jobs: int, threads: int, address: str | None, prog: Progress,
             finished: Finished, ray_init: dict[str, Any]) -> None:
    try:
        import ray
    except ImportError:
        raise ValueError("--backend ray needs Ray: pip install 'uavbench[ray]'") from None

    started_here = not ray.is_initialized()
    if started_here:
        kw: dict[str, Any] = {"address": address, "include_dashboard": False, "log_to_driver": False,
                              "configure_logging": False, **ray_init}
        if address is None:
            kw.setdefault("num_cpus", jobs * threads)
        # workers import uavbench from their own environment (pip install -e . / uavbench[ray] there)
        ray.init(**kw)
    try:
        remote = ray.remote(num_cpus=threads)(run_group)
        queue = list(groups)
        running: dict[Any, tuple[Group, float]] = {}
        slots = jobs if address is None else max(jobs, int(ray.cluster_resources().get("CPU", jobs)) // threads)
        while queue or running:
            while queue and len(running) < slots:
                g = queue.pop(0)
                prog.start(g)
                running[remote.remote(g, mdir, threads)] = (g, time.perf_counter())
            ready, _ = ray.wait(list(running), num_returns=1)
            for ref in ready:
                g, t = running.pop(ref)
                try:
                    finished(g, ray.get(ref), time.perf_counter() - t, None)
                except Exception as exc:  # noqa: BLE001
                    finished(g, None, time.perf_counter() - t, _one_line(exc))
    finally:
        if started_here:
            ray.shutdown()


def _one_line(exc: BaseException) -> str:
    msg = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {msg[-1] if msg else ''}"


__all__ = ["Group", "Progress", "RunLocked", "RunSummary", "check_record", "load_records", "make_groups",
           "run_experiment", "run_group", "run_lock", "write_record"]
