"""Groups of cells that share one training, and how one group runs (in a worker) into its records.

Work is grouped by training: a learner is built on the train map, ``fit(budget)`` once, then
``transfer``-red to every test map and evaluated there; a non-learner is built per test map, ``fit`` and
evaluated. Each worker is limited to ``threads`` torch/BLAS threads so workers do not fight over the cores.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Iterable
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from bench.experiment import Cell, Experiment
from bench.results.metrics import EPISODE_KEYS
from bench.results.record import SCHEMA, Manifest, Record, RunCell, budget_unit
from bench.run.models import jsonable, try_load, try_save
from planners.plugins import Plugin, adopt
from planners.provenance import git_commit, machine, package_versions
from planners.registry import REGISTRY
from planners.settings import defaults_of


@dataclass
class Group:
    """Cells that share a planner instance's training: one per test map (a single cell for non-learners)."""

    cells: list[Cell]
    experiment: str
    learns: bool
    #: the plug-in that provides the planner (None: built in): a worker adopts it before resolving the name
    plugin: Plugin | None = None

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

    cells = list(cells)
    groups: dict[str, Group] = {}
    declared = PLANNERS.plugins() if any(c.planner not in REGISTRY for c in cells) else {}
    for c in cells:
        learns = PLANNERS[c.planner].learns
        key = c.train_hash if learns else c.config_hash
        groups.setdefault(key, Group([], exp.name, learns, declared.get(c.planner))).cells.append(c)
    return list(groups.values())


# ---- one group, in a worker ---------------------------------------------------------------------------
def set_threads(threads: int) -> None:
    """Limit this process to ``threads`` intra-op threads (torch, OpenMP, BLAS)."""
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[var] = str(threads)
    if "torch" in sys.modules:
        import torch

        torch.set_num_threads(threads)


def worker_init(threads: int) -> None:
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


def run_group(group: Group, models_dir: str | None = None, threads: int = 1) -> list[Record]:
    """Run one group of cells and return their records (the caller writes them).

    A planner that refuses a combination (``ValueError`` from its constructor or ``transfer``) gives a
    ``skipped`` record with the reason; any other exception propagates.
    """
    from planners import PLANNERS

    if group.plugin is not None:  # a worker whose own path may not declare it (Ray, a changed sys.path)
        adopt(group.plugin)
    set_threads(threads)
    cls = PLANNERS[group.head.planner]
    t_wall, t_cpu = time.perf_counter(), time.process_time()
    started = _now()
    head = group.head
    # planners with a ``threads`` setting (the torch ones) get the worker's share unless the file sets it;
    # it is recorded in the manifest, not in the config hash, so changing --jobs does not rerun finished cells
    extra = {"threads": threads} if "threads" in defaults_of(cls.Settings) and "threads" not in head.settings else {}
    if group.learns:
        assert head.train_map is not None
        # the training is the group's, whatever its cells' acting-only settings (they are set per cell below)
        trained = {k: v for k, v in head.settings.items() if k not in cls.acting_only}
        try:
            planner = cls(head.env_config(head.train_map), seed=head.seed, **trained, **extra)
        except ValueError as exc:
            return [_skipped(c, group, f"{exc}", started) for c in group.cells]
        set_threads(threads)  # the planner may have imported torch just now
        records = _train_and_transfer(planner, group, models_dir, started)
    else:
        records = _plan_each(cls, group, extra, threads, started)
    wall, cpu = time.perf_counter() - t_wall, time.process_time() - t_cpu
    for r in records:
        r.manifest.group_wall_s, r.manifest.group_cpu_s, r.manifest.threads = wall, cpu, threads
        r.manifest.finished = _now()
    return records


def _train_and_transfer(planner: Any, group: Group, models_dir: str | None, started: str) -> list[Record]:
    """A learner: trained once on the train map (or loaded from the model cache), then transferred to and
    evaluated on every test map of the group."""
    head = group.head
    model_path = Path(models_dir) / head.train_hash if models_dir else None
    loaded = try_load(planner, model_path)
    if loaded is None:
        planner.fit(head.budget)
        fit_s = planner.timings.fit_s
        model_note = try_save(planner, model_path, fit_s)
    else:
        fit_s, model_note = loaded, "loaded from cache"
    train_info = dict(planner.info)
    steps = getattr(planner, "num_timesteps", None)  # what was trained (rollouts may overshoot the budget)
    if isinstance(steps, int):
        train_info["trained_steps"] = steps
    records: list[Record] = []
    for c in group.cells:
        try:
            test = planner.transfer(c.env_config(c.test_map))
            acting = {k: c.settings[k] for k in type(planner).acting_only if k in c.settings}
            if acting:  # this row's way of acting with the group's model (e.g. a search over its flights)
                test.act_with(**acting)
        except ValueError as exc:
            records.append(_skipped(c, group, f"transfer: {exc}", started))
            continue
        records.append(_evaluate_cell(test, c, group, fit_s, train_info, model_note, started))
    return records


def _plan_each(cls: Any, group: Group, extra: dict[str, Any], threads: int, started: str) -> list[Record]:
    """A planner that does not learn: built, fit and evaluated on each test map (a plan it cannot fly as
    planned, :class:`planners.flight_check.FlightError`: a ``failed`` record with the reason)."""
    from planners.flight_check import FlightError

    records: list[Record] = []
    for c in group.cells:
        try:
            planner = cls(c.env_config(c.test_map), seed=c.seed, **c.settings, **extra)
        except ValueError as exc:
            records.append(_skipped(c, group, f"{exc}", started))
            continue
        set_threads(threads)
        planner.fit(c.budget)
        try:
            records.append(_evaluate_cell(planner, c, group, planner.timings.fit_s, {}, None, started))
        except FlightError as exc:  # a plan that cannot be flown as planned: a failed record says why
            rec = _base_record(c, group, "failed", started)
            rec.reason = str(exc)
            records.append(rec)
    return records


def _evaluate_cell(planner: Any, c: Cell, group: Group, fit_s: float, train_info: dict[str, Any],
                   model_note: str | None, started: str) -> Record:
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
    rec.metrics = metrics
    rec.episodes = _episodes(res)
    rec.timings = {"fit_s": fit_s, "eval_wall_s": eval_wall, "eval_cpu_s": eval_cpu, "n_decisions": n_dec,
                   "n_plans": n_plans}
    rec.info = jsonable({**train_info, **planner.info})
    if model_note:
        rec.manifest.model = model_note
    if group.learns:
        rec.absolute = absolute_metric(planner, c)
    return rec


#: marl-eval's absolute metric: ``UAVBENCH_ABSOLUTE=10 uavbench run ...`` re-evaluates every learner's final
#: policy with 10x the cell's episodes into its record's ``absolute`` (workers inherit the environment).
#: Unset or 0: skipped. It is not part of the config hash, so finished records are not rerun for it.
ABSOLUTE_ENV = "UAVBENCH_ABSOLUTE"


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
            "episodes": _episodes(res)}


def _episodes(res: Any) -> list[dict[str, Any]]:
    """The per-episode values a record keeps (:data:`~bench.results.metrics.EPISODE_KEYS`)."""
    return [{k: getattr(e, k) for k in EPISODE_KEYS} for e in res.episodes]


def _metric_keys(summary: dict[str, Any]) -> list[str]:
    from envs.metrics import SUMMARY_KEYS

    return [k for k in SUMMARY_KEYS if k in summary]


def _packages(group: Group) -> dict[str, str | None]:
    """The versions a record states: uavbench's packages, and the plug-in's distribution that made it."""
    out = dict(package_versions())
    if group.plugin is not None:
        out[group.plugin.dist] = group.plugin.version
    return out


def _base_record(c: Cell, group: Group, status: str, started: str) -> Record:
    from planners import PLANNERS

    cls = PLANNERS[c.planner]
    cell = RunCell.from_json({**c.key(), "label": c.label or cls.label or c.planner, "learns": cls.learns,
                              "offline": cls.offline, "recurrent": cls.recurrent, "budget_unit": budget_unit(cls, c)})
    manifest = Manifest(config_hash=c.config_hash, seed=c.seed, budget=c.budget, started=started,
                        git=dict(git_commit()), packages=_packages(group), machine=dict(machine()),
                        pid=os.getpid())
    return Record(schema=SCHEMA, id=c.run_id, experiment=group.experiment, status=status,
                  config_hash=c.config_hash, train_hash=c.train_hash if group.learns else None, cell=cell,
                  manifest=manifest)


def _skipped(c: Cell, group: Group, reason: str, started: str) -> Record:
    rec = _base_record(c, group, "skipped", started)
    rec.reason = reason
    return rec


def _now() -> str:
    return datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
