"""The one aggregation of records: runs grouped by everything but the seed, with 95% intervals over seeds.

:func:`aggregate` turns records into :class:`Row` (one planner on one (train ->) test map with one setting
and budget; each metric's per-seed values); :func:`mean_ci` is the Student-t interval every table, study
figure, ``planbench`` and ``uavbench check`` state; :func:`estimate` also gives the bootstrap one
(``uavbench report --stats rliable``). :func:`summarise` is the provenance of a set of records (commits,
hardware, when), as the report and the studies state it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bench import stats as st
from bench.experiment.model import ROW_FIELDS, run_key
from bench.results.metrics import AGGREGATED
from bench.results.record import Record

#: the per-task intervals ``--stats`` chooses from
STATS = ("t", "rliable")

#: mean and half-width of the 95% Student-t interval (nan half-width with fewer than 2 values)
mean_ci = st.t_interval


@dataclass(frozen=True)
class Estimate:
    """A mean over runs with its 95% interval; ``half`` is the half-width of a symmetric (t) interval."""

    mean: float
    lo: float
    hi: float
    half: float | None = None


def estimate(values: Sequence[float], method: str = "t") -> Estimate:
    """The per-task interval: Student t (``t``) or a bootstrap percentile interval of the mean (``rliable``)."""
    if method == "t":
        m, half = st.t_interval(values)
        return Estimate(m, m - half, m + half, half)
    if method != "rliable":
        raise ValueError(f"--stats must be one of {', '.join(STATS)}, got {method!r}")
    if len(values) < 2:
        m = float(np.mean(values)) if len(values) else math.nan
        return Estimate(m, math.nan, math.nan)
    iv = st.bootstrap_mean(values)
    return Estimate(iv.point, iv.lo, iv.hi)


@dataclass
class Row:
    """One planner on one (train ->) test map with one setting, aggregated over seeds."""

    planner: str
    label: str
    learns: bool
    offline: bool
    train_map: str | None
    test_map: str
    uavs: int
    actions: int
    reward: str
    budget: int | None
    budget_unit: str
    seeds: list[int] = field(default_factory=list)
    values: dict[str, list[float]] = field(default_factory=dict)
    variant: str = ""  #: an experiment's second row of one planner (``[planners.NAME] planner = ...``)

    def stat(self, metric: str) -> tuple[float, float]:
        return mean_ci(self.values.get(metric, []))

    def est(self, metric: str, method: str) -> Estimate:
        return estimate(self.values.get(metric, []), method)

    @property
    def n(self) -> int:
        return len(self.seeds)

    @property
    def setting(self) -> tuple[Any, ...]:
        return (self.uavs, self.actions, self.reward)

    def budget_text(self) -> str:
        text = "default" if self.budget is None else f"{self.budget:,} {self.budget_unit}"
        trained = self.values.get("trained_steps")
        if trained and (self.budget is None or max(trained) != self.budget):  # rollouts overshoot the budget
            lo, hi = int(min(trained)), int(max(trained))
            text += f" ({lo:,} trained)" if lo == hi else f" ({lo:,}-{hi:,} trained)"
        return text


def aggregate(records: Iterable[Record]) -> list[Row]:
    """Group finished records by everything but the seed."""
    rows: dict[tuple[Any, ...], Row] = {}
    for r in records:
        if not r.ok:
            continue
        c = r.cell
        variant = c.variant or ""
        key = run_key(c, ROW_FIELDS)
        row = rows.get(key)
        if row is None:
            row = rows[key] = Row(c.planner, c.label, c.learns, c.offline, c.train_map, c.test_map, c.uavs,
                                  c.actions, c.reward, c.budget, c.budget_unit, variant=variant)
        row.seeds.append(c.seed)
        metrics = r.metrics or {}
        for m in AGGREGATED:
            if m in metrics:
                row.values.setdefault(m, []).append(float(metrics[m]))
        q = st.record_scores(r)["quality"]
        if not math.isnan(q):
            row.values.setdefault("quality", []).append(q)
        trained = r.trained_steps
        if isinstance(trained, int | float):
            row.values.setdefault("trained_steps", []).append(float(trained))
    return list(rows.values())


def unique(items: Iterable[Any]) -> list[Any]:
    """``items`` without repeats, in first-seen order."""
    out: list[Any] = []
    for x in items:
        if x not in out:
            out.append(x)
    return out


@dataclass
class Provenance:
    """Where and when a set of records was measured, each list in the records' order without repeats."""

    finished: int
    skipped: int
    seeds: list[int]
    episodes: list[int]
    commits: list[str]
    machines: list[str]
    runs: list[str]
    torch: list[str]
    started: str | None
    ended: str | None


def summarise(records: Sequence[Record]) -> Provenance:
    """The provenance of ``records`` (finished ones: commits, hardware, first start and last end)."""
    ok = [r for r in records if r.ok]
    starts = sorted(r.manifest.started or "" for r in ok)
    ends = sorted(r.manifest.finished or "" for r in ok)
    return Provenance(
        finished=len(ok), skipped=sum(1 for r in records if r.status == "skipped"),
        seeds=sorted({r.cell.seed for r in ok}), episodes=unique(r.cell.episodes for r in ok),
        commits=unique(r.manifest.commit_text for r in ok),
        machines=unique(t for t in (r.manifest.machine_text for r in ok) if t),
        runs=unique(r.manifest.run_text for r in ok),
        torch=unique(str(v) for v in ((r.manifest.packages or {}).get("torch") for r in ok) if v),
        started=starts[0] if starts else None, ended=ends[-1] if ends else None)
