"""Statistics for the reports: Student-t intervals, normalised scores and rliable-style aggregates.

One confidence interval for means over seeds, :func:`t_interval` (``scipy.stats.t.ppf``), used by every
table, study figure, ``planbench`` and ``uavbench check``.

Normalised scores, per task (a test map with a UAV count), from one episode:

- **coverage**: covered coverable cells / coverable cells, in [0, 1];
- **quality**: ``LB / steps`` when coverage is full, else ``coverage * LB / i_max`` (``LB``: the makespan
  lower bound of the episode's starts), in [0, 1]; 1 means full coverage in the lower bound. The records
  hold ``makespan_ratio`` (``steps / LB`` when full, ``i_max / LB`` otherwise), so quality is
  ``coverage / makespan_ratio`` in both cases (:func:`quality_score`).

Aggregates over tasks and runs follow Agarwal et al. (NeurIPS 2021, "Deep RL at the Edge of the
Statistical Precipice") and their ``rliable`` library (which does not install beside this project's pins):
IQM (mean of the middle 50% of all runs of all tasks, ``scipy.stats.trim_mean(.., 0.25)``), mean and median
(of the per-task means), optimality gap (``gamma - mean(min(score, gamma))``), probability of improvement
(``P(X > Y)`` per task, ties counted half, averaged over tasks) and performance profiles (the fraction of
all runs with a score above each threshold). Their 95% intervals are stratified-bootstrap percentile
intervals: each replicate resamples the runs of every task within that task (independently for the two
planners of a probability of improvement). Every random draw comes from a seeded ``np.random.Generator``.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.stats

if TYPE_CHECKING:
    from bench.results.record import Record

#: task -> the scores of its runs (one per seed)
TaskScores = Mapping[Any, Sequence[float] | np.ndarray]
#: a statistic on bootstrap samples: one (reps, n_task) array per task -> (reps,) or (reps, k)
Statistic = Callable[[list[np.ndarray]], np.ndarray]

#: replicates: rliable's defaults (50,000 for aggregates, 2,000 for profiles and probabilities of improvement)
REPS_AGGREGATE, REPS_PROFILE = 50_000, 2_000


# ---- Student t ----------------------------------------------------------------------------------------
def t_interval(values: Sequence[float], confidence: float = 0.95) -> tuple[float, float]:
    """Mean and half-width of the two-sided Student-t interval (nan half-width below 2 values)."""
    x = np.asarray(values, dtype=float)
    n = x.size
    if n == 0:
        return math.nan, math.nan
    mean = float(x.mean())
    if n < 2:
        return mean, math.nan
    return mean, t_half_width(float(x.std(ddof=1)), n, confidence)


def t_half_width(sd: float, n: int, confidence: float = 0.95) -> float:
    """Half-width of the Student-t interval of a mean of ``n`` values with sample sd ``sd`` (n >= 2)."""
    return float(scipy.stats.t.ppf(0.5 + confidence / 2, n - 1)) * sd / math.sqrt(n)


# ---- normalised scores --------------------------------------------------------------------------------
def quality_score(coverage: float, makespan_ratio: float) -> float:
    """``LB / steps`` if coverage is full, else ``coverage * LB / i_max``: ``coverage / makespan_ratio``."""
    if not makespan_ratio > 0 or math.isnan(coverage):
        return math.nan
    return float(coverage) / float(makespan_ratio)


def record_scores(rec: Record) -> dict[str, float]:
    """A run's normalised scores: the means over its episodes (over its metrics where no episodes are kept)."""
    eps = rec.episodes or []
    if eps:
        cov = [float(e["coverage"]) for e in eps]
        qual = [quality_score(e["coverage"], e["makespan_ratio"]) for e in eps]
        return {"coverage": float(np.mean(cov)), "quality": float(np.mean(qual))}
    m = rec.metrics or {}
    if "quality" in m:
        q = float(m["quality"])
    else:  # exact when the seed's episodes share their lower bound and all or none cover fully
        q = quality_score(m.get("coverage", math.nan), m.get("makespan_ratio", math.nan))
    return {"coverage": float(m.get("coverage", math.nan)), "quality": q}


# ---- aggregates on bootstrap samples ------------------------------------------------------------------
def _pooled(samples: list[np.ndarray]) -> np.ndarray:
    return np.concatenate(samples, axis=1)


def iqm(samples: list[np.ndarray]) -> np.ndarray:
    """Interquartile mean of all runs of all tasks (``trim_mean`` cuts ``int(0.25 n)`` from each end)."""
    return np.asarray(scipy.stats.trim_mean(_pooled(samples), proportiontocut=0.25, axis=1))


def mean(samples: list[np.ndarray]) -> np.ndarray:
    """Mean over tasks of the per-task mean scores."""
    return np.stack([s.mean(axis=1) for s in samples], axis=1).mean(axis=1)


def median(samples: list[np.ndarray]) -> np.ndarray:
    """Median over tasks of the per-task mean scores."""
    return np.median(np.stack([s.mean(axis=1) for s in samples], axis=1), axis=1)


def optimality_gap(samples: list[np.ndarray], gamma: float = 1.0) -> np.ndarray:
    """How far below ``gamma`` the runs fall, on average (scores above ``gamma`` count as ``gamma``)."""
    return gamma - np.minimum(_pooled(samples), gamma).mean(axis=1)


#: the aggregate metrics of the reports, in table order (lower is better only for the optimality gap)
AGGREGATES: dict[str, Statistic] = {"IQM": iqm, "Mean": mean, "Median": median, "Optimality gap": optimality_gap}


def profile(taus: Sequence[float] | np.ndarray) -> Statistic:
    """Performance profile: the fraction of all runs (all tasks) whose score is above each ``tau``."""
    t = np.asarray(taus, dtype=float)

    def stat(samples: list[np.ndarray]) -> np.ndarray:
        pooled = _pooled(samples)
        return (pooled[:, :, None] > t[None, None, :]).mean(axis=1)

    return stat


def improvement(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``P(X > Y)`` within one task, ties counted half (the Mann-Whitney U over ``n_x * n_y``): (reps,)."""
    gt = (x[:, :, None] > y[:, None, :]).mean(axis=(1, 2))
    eq = (x[:, :, None] == y[:, None, :]).mean(axis=(1, 2))
    return gt + 0.5 * eq


# ---- the stratified bootstrap -------------------------------------------------------------------------
@dataclass(frozen=True)
class Interval:
    """A point estimate with its interval (``lo``, ``hi``)."""

    point: float
    lo: float
    hi: float


def _as_tasks(scores: TaskScores) -> list[np.ndarray]:
    tasks = [np.asarray(v, dtype=float) for v in scores.values()]
    if not tasks or any(t.ndim != 1 or t.size == 0 for t in tasks):
        raise ValueError("every task needs at least one run score")
    return tasks


def rng_for(seed: int, *names: str) -> np.random.Generator:
    """A generator keyed on ``seed`` and names, so a planner's interval does not depend on the others."""
    return np.random.default_rng([seed, *(zlib.crc32(n.encode()) for n in names)])


def _chunks(reps: int, width: int) -> list[int]:
    """Replicate counts per chunk, so one chunk holds at most ~2M sampled scores."""
    size = max(1, 2_000_000 // max(1, width))
    return [min(size, reps - i) for i in range(0, reps, size)]


def bootstrap_distribution(tasks: Sequence[np.ndarray], statistic: Statistic, reps: int,
                           rng: np.random.Generator, cost: int = 1) -> np.ndarray:
    """``statistic`` on ``reps`` stratified resamples: each task's runs drawn with replacement within the task
    (``cost``: the statistic's temporary values per sampled score, to size the chunks)."""
    width = cost * sum(t.size for t in tasks)
    out = []
    for n in _chunks(reps, width):
        samples = [t[rng.integers(0, t.size, size=(n, t.size))] for t in tasks]
        out.append(np.asarray(statistic(samples)))
    return np.concatenate(out, axis=0)


def _percentiles(dist: np.ndarray, confidence: float) -> tuple[np.ndarray, np.ndarray]:
    alpha = 1 - confidence
    lo, hi = np.quantile(dist, [alpha / 2, 1 - alpha / 2], axis=0)
    return lo, hi


def stratified_interval(scores: TaskScores, statistic: Statistic, reps: int = REPS_AGGREGATE,
                        confidence: float = 0.95, rng: np.random.Generator | None = None) -> Interval:
    """Point estimate of a scalar ``statistic`` and its stratified-bootstrap percentile interval."""
    tasks = _as_tasks(scores)
    rng = rng if rng is not None else np.random.default_rng(0)
    point = float(np.asarray(statistic([t[None, :] for t in tasks])).reshape(-1)[0])
    dist = bootstrap_distribution(tasks, statistic, reps, rng)
    lo, hi = _percentiles(dist, confidence)
    return Interval(point, float(lo), float(hi))


def bootstrap_mean(values: Sequence[float], reps: int = REPS_AGGREGATE, confidence: float = 0.95,
                   seed: int = 0) -> Interval:
    """Mean of one task's runs with its bootstrap percentile interval (the per-task tables' ``--stats rliable``)."""
    return stratified_interval({"task": values}, mean, reps, confidence, np.random.default_rng(seed))


# ---- what the reports call ----------------------------------------------------------------------------
def aggregate_intervals(scores: Mapping[str, TaskScores], reps: int = REPS_AGGREGATE, confidence: float = 0.95,
                        seed: int = 0) -> dict[str, dict[str, Interval]]:
    """Every planner's :data:`AGGREGATES` with their stratified-bootstrap intervals."""
    return {alg: {name: stratified_interval(tasks, stat, reps, confidence, rng_for(seed, alg, name))
                  for name, stat in AGGREGATES.items()} for alg, tasks in scores.items()}


def performance_profiles(scores: Mapping[str, TaskScores], taus: Sequence[float] | np.ndarray,
                         reps: int = REPS_PROFILE, confidence: float = 0.95,
                         seed: int = 0) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per planner: (fraction of runs above each tau, lower band, upper band)."""
    stat = profile(taus)
    out = {}
    for alg, task_scores in scores.items():
        tasks = _as_tasks(task_scores)
        point = stat([t[None, :] for t in tasks])[0]
        lo, hi = _percentiles(bootstrap_distribution(tasks, stat, reps, rng_for(seed, alg, "profile"),
                                                          cost=len(taus)), confidence)
        out[alg] = (point, lo, hi)
    return out


def probability_of_improvement(x: TaskScores, y: TaskScores, reps: int = REPS_PROFILE, confidence: float = 0.95,
                               rng: np.random.Generator | None = None) -> Interval:
    """``P(X > Y)`` averaged over the tasks both have, with its interval (runs of X and of Y resampled
    independently within each task)."""
    common = [k for k in x if k in y]
    if not common:
        raise ValueError("no task in common")
    xs = [np.asarray(x[k], dtype=float) for k in common]
    ys = [np.asarray(y[k], dtype=float) for k in common]
    rng = rng if rng is not None else np.random.default_rng(0)

    def stat(xb: list[np.ndarray], yb: list[np.ndarray]) -> np.ndarray:
        return np.mean([improvement(a, b) for a, b in zip(xb, yb, strict=True)], axis=0)

    point = float(stat([a[None, :] for a in xs], [b[None, :] for b in ys])[0])
    width = sum(a.size * b.size for a, b in zip(xs, ys, strict=True))
    dist = []
    for n in _chunks(reps, width):
        xb = [a[rng.integers(0, a.size, size=(n, a.size))] for a in xs]
        yb = [b[rng.integers(0, b.size, size=(n, b.size))] for b in ys]
        dist.append(stat(xb, yb))
    lo, hi = _percentiles(np.concatenate(dist), confidence)
    return Interval(point, float(lo), float(hi))


def improvement_matrix(scores: Mapping[str, TaskScores], reps: int = REPS_PROFILE, confidence: float = 0.95,
                       seed: int = 0) -> dict[tuple[str, str], Interval]:
    """``P(row > column)`` for every ordered pair of planners. Each unordered pair is bootstrapped once and
    its mirror is ``1 - P`` with the interval mirrored, so ``P(X > Y) + P(Y > X) = 1`` holds exactly."""
    algs = list(scores)
    out: dict[tuple[str, str], Interval] = {}
    for i, a in enumerate(algs):
        out[a, a] = Interval(0.5, 0.5, 0.5)
        for b in algs[i + 1:]:
            try:
                p = probability_of_improvement(scores[a], scores[b], reps, confidence, rng_for(seed, a, b))
            except ValueError:  # no task in common: nothing to compare
                p = Interval(math.nan, math.nan, math.nan)
            out[a, b] = p
            out[b, a] = Interval(1 - p.point, 1 - p.hi, 1 - p.lo)
    return out


__all__ = ["AGGREGATES", "Interval", "aggregate_intervals", "bootstrap_distribution", "bootstrap_mean",
           "improvement", "improvement_matrix", "iqm", "mean", "median", "optimality_gap", "performance_profiles",
           "probability_of_improvement", "profile", "quality_score", "record_scores", "rng_for",
           "stratified_interval", "t_half_width", "t_interval"]
