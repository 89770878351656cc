"""The exact minimum makespan of small coverage tasks: how far from optimal the planners are.

The problem solved is the task's coverage problem **without UAV-UAV collision constraints**: ``U`` UAVs
leave their start cells together and take one action per step (a move of the task's action set; a UAV
stays in place only by a blocked move, a hover where the action set has one, or once it has landed for
good, as a finished offline plan does with ``IDLE``), and every coverable cell must enter some UAV's
footprint; the makespan is the step at which the last one does (the simulator's full-coverage step). A
plan without UAV collisions that idles only at its end (every plan ``ga``, ``moead`` and
``boustrophedon`` fly, and ``greedy``'s when it has no collision) is a plan of this problem, so its
minimum ``T*`` is a lower bound on their steps; it is the minimum of the collision-free problem as well
when some optimal witness has no two UAVs on one cell or swapping (checked by :func:`collision_free`).

Two models decide a horizon ``T`` (:func:`feasible`): the **walks** model (:mod:`planners.exact.walks`:
each UAV a route through copies of the cells, CP-SAT's multiple-circuit constraint; exact for a 1x1
footprint, small where ``T`` is close to the cell count per UAV) and the **time-expanded** model
(:mod:`planners.exact.timed`: a boolean per UAV, step and cell, for CP-SAT or for HiGHS through scipy; any
footprint). ``T`` is raised from the lower bound (:func:`lower_bound`: the simulator's bound and a two-colour
parity bound) while each horizon is proven infeasible, so a first feasible ``T`` is optimal; where a solve
hits its time limit, the horizon one below the incumbent (a planner's plan, or a witness) is tried next. The
result holds the best bound proven (``lower``), the incumbent (``upper``) and the gap, labelled ``optimal:
false`` unless they meet. ``results/optimum.json``, written by ``uavbench optimum``, says which
horizons were decided, by which model and how long each took.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from envs.sim import Scenario
from planners.exact import walks
from planners.exact.bounds import check_witness, lower_bound, parity_bound, predecessors, targets_of
from planners.exact.timed import feasible_cpsat, feasible_highs

__all__ = ["ExactResult", "BACKENDS", "check_witness", "collision_free", "feasible", "have_cpsat", "lower_bound",
           "min_makespan", "parity_bound", "pick_backend", "predecessors", "targets_of"]

#: ``walks`` and ``cpsat`` need OR-Tools (the ``exact`` extra); ``highs`` is scipy's MIP solver
BACKENDS = ("auto", "walks", "cpsat", "highs")


@dataclass
class ExactResult:
    """What the solver proved: ``optimal`` when ``lower == upper``."""

    lower: int  #: every makespan below this was proven infeasible
    upper: int | None  #: the best feasible makespan found (None: none)
    optimal: bool
    solve_s: float  #: wall seconds of all the solves
    horizons: list[dict[str, Any]] = field(default_factory=list)  #: per horizon T: status, model, seconds
    paths: list[list[int]] | None = None  #: a witness: each UAV's cells at steps 0..upper

    @property
    def gap(self) -> float | None:
        """(upper - lower) / upper, or None without an incumbent."""
        return None if self.upper is None else (self.upper - self.lower) / self.upper


def have_cpsat() -> bool:
    """Whether OR-Tools' CP-SAT imports (the ``exact`` extra)."""
    try:
        from ortools.sat.python import cp_model  # noqa: F401
    except ImportError:
        return False
    return True


def pick_backend(sc: Scenario, starts: np.ndarray, T: int, backend: str = "auto") -> str:
    """The model ``auto`` takes for horizon ``T``: ``walks`` where it is exact (1x1 footprint) and its slack is at
    most :data:`walks.MAX_SLACK`, else the time-expanded ``cpsat``; ``highs`` without OR-Tools."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if backend != "auto":
        return backend
    if not have_cpsat():
        return "highs"
    small = walks.applies(sc) and walks.slack(sc, starts, T) <= walks.MAX_SLACK
    return "walks" if small else "cpsat"


def feasible(sc: Scenario, starts: np.ndarray, T: int, time_limit: float = 60.0, threads: int = 1,
             backend: str = "auto") -> tuple[str, list[list[int]] | None, float]:
    """Is there a plan of ``T`` steps that covers every target? Returns the status (``feasible``,
    ``infeasible``, ``unknown``: the time limit), a witness (each UAV's cells at steps 0..T) and the seconds.
    ``backend``: ``walks`` or ``cpsat`` (OR-Tools), ``highs`` (scipy's MIP solver, no extra dependency; fine
    for small maps), ``auto``: :func:`pick_backend`."""
    backend = pick_backend(sc, starts, T, backend)
    if len(targets_of(sc, np.asarray(starts, np.int64))) == 0:  # nothing to cover: every UAV stays
        return "feasible", [[int(s)] * (T + 1) for s in starts], 0.0
    if backend == "walks":
        return walks.feasible_walks(sc, starts, T, time_limit, threads)
    if backend == "cpsat":
        return feasible_cpsat(sc, starts, T, time_limit, threads)
    return feasible_highs(sc, starts, T, time_limit, threads)


def collision_free(paths: list[list[int]]) -> bool:
    """Whether a witness has no two UAVs on one cell at a step and no two swapping cells (then its makespan is
    also the minimum of the problem with UAV-UAV collisions)."""
    steps = max(len(p) for p in paths)
    at = [[p[min(t, len(p) - 1)] for p in paths] for t in range(steps)]
    for t in range(steps):
        if len(set(at[t])) < len(at[t]):
            return False
        if t and any(at[t][i] == at[t - 1][j] and at[t][j] == at[t - 1][i]
                     for i in range(len(paths)) for j in range(i + 1, len(paths))):
            return False
    return True


def min_makespan(sc: Scenario, starts: np.ndarray, time_limit: float = 60.0, threads: int = 1,
                 backend: str = "auto", upper: int | None = None, max_horizons: int = 8) -> ExactResult:
    """Raise the horizon from :func:`lower_bound` while each is proven infeasible; where the solver leaves
    one undecided within ``time_limit``, come down from the incumbent (``upper``: a makespan known
    feasible, e.g. a planner's plan, or the solver's witness) while one step below it is feasible. Optimal
    when the proven bound meets the incumbent. At most ``max_horizons`` solves."""
    starts = np.asarray(starts, np.int64)
    res = ExactResult(lower=lower_bound(sc, starts), upper=upper, optimal=False, solve_s=0.0)

    def solve(T: int) -> str:
        model = pick_backend(sc, starts, T, backend)
        status, paths, secs = feasible(sc, starts, T, time_limit, threads, model)
        res.solve_s += secs
        res.horizons.append({"T": T, "status": status, "model": model, "seconds": round(secs, 2)})
        if status == "infeasible":
            res.lower = max(res.lower, T + 1)
        elif status == "feasible":
            assert paths is not None
            done = check_witness(sc, starts, paths)
            if res.upper is None or done < res.upper:
                res.upper, res.paths = done, paths
        return status

    # up from the bound while each horizon is proven infeasible
    while len(res.horizons) < max_horizons and (res.upper is None or res.lower < res.upper):
        if solve(res.lower) != "infeasible":
            break
    # then down from the incumbent: one step below it proven infeasible makes it optimal
    while len(res.horizons) < max_horizons and res.upper is not None and res.lower < res.upper - 1:
        if solve(res.upper - 1) != "feasible":
            break
    if res.upper is not None and res.lower >= res.upper:
        res.lower, res.optimal = res.upper, True
    return res
