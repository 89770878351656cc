"""The exact minimum makespan of small coverage tasks (issue 15, item 5): how far from optimal the planners are.

The problem solved is the task's coverage problem **without UAV-UAV collision constraints**: ``U`` UAVs
leave their start cells together and take one action per step (a move of the task's action set; a UAV
stays in place only by a blocked move, a hover where the action set has one, or once it has landed for
good, as a finished offline plan does with ``IDLE``), and every coverable cell must enter some UAV's
footprint; the makespan is the step at which the last one does (the simulator's full-coverage step). A
plan without UAV collisions that idles only at its end (every plan ``ga``, ``moead`` and
``boustrophedon`` fly, and ``greedy``'s when it has no collision) is a plan of this problem, so its
minimum ``T*`` is a lower bound on their steps; it is the minimum of the collision-free problem as well
when some optimal witness has no two UAVs on one cell or swapping (not checked here).

Model: for a horizon ``T``, binaries ``x[u, t, c]`` (UAV ``u`` on cell ``c`` after ``t`` steps) for the
cells ``u`` can reach in ``t`` steps, and ``idle[u, t]`` (landed: it stays for good); one cell per UAV and
step; a UAV that has not landed came by an action of the task (``x[u, t+1, c] <= sum of x[u, t, n]`` over
the cells ``n`` one action from ``c``: ``c`` itself only where a move from it is blocked, or with a hover),
a landed one stays; and every target cell covered (``sum over u and t of x[u, t, c] >= 1``). ``T`` is raised
from the lower bound (:func:`lower_bound`: the simulator's bound and a two-colour parity bound) while each
horizon is proven infeasible, so a first feasible ``T`` is optimal; where a solve hits its time limit, the
horizon one below the incumbent (a planner's plan, or a witness) is tried next. The result holds the best
bound proven (``lower``), the incumbent (``upper``) and the gap, labelled ``optimal: false`` unless they
meet.

The model is stated as a mixed-integer program for HiGHS (``scipy.optimize.milp``: no extra dependency,
enough for the small maps of the tests) and as the same clauses for OR-Tools' CP-SAT (the ``exact`` extra,
``ortools==9.15.6755``; stronger on these feasibility problems). Neither decides the 12x12 tasks of the
benchmark within minutes (``results/optimum.json``, written by ``python -m bench.optimum``, says which horizons
were decided and how long each took).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from envs.sim import Scenario


@dataclass
class ExactResult:
    """What the solver proved: ``optimal`` when ``lower == upper``."""

    lower: int  #: every makespan below this was proven infeasible
    upper: int | None  #: the best feasible makespan found (None: none)
    optimal: bool
    solve_s: float  #: wall seconds of all the solves
    horizons: list[dict[str, Any]] = field(default_factory=list)  #: per horizon T: status, seconds
    paths: list[list[int]] | None = None  #: a witness: each UAV's cells at steps 0..upper

    @property
    def gap(self) -> float | None:
        """(upper - lower) / upper, or None without an incumbent."""
        return None if self.upper is None else (self.upper - self.lower) / self.upper


def _targets(sc: Scenario, starts: np.ndarray) -> np.ndarray:
    covered = np.zeros(sc.HW + 1, bool)
    covered[sc.footprint[starts].ravel()] = True
    return np.flatnonzero(sc.coverable & ~covered[: sc.HW])


def _seers(sc: Scenario, targets: np.ndarray) -> list[np.ndarray]:
    """For each target cell, the cells whose footprint holds it."""
    out: list[list[int]] = [[] for _ in range(len(targets))]
    index = {int(c): i for i, c in enumerate(targets)}
    for p in range(sc.HW):
        if sc.obstacle[p]:
            continue
        for c in sc.footprint[p]:
            i = index.get(int(c))
            if i is not None:
                out[i].append(p)
    return [np.asarray(sorted(set(v)), np.int64) for v in out]


def have_cpsat() -> bool:
    """Whether OR-Tools' CP-SAT imports (the ``exact`` extra)."""
    try:
        from ortools.sat.python import cp_model  # noqa: F401
    except ImportError:
        return False
    return True


def feasible(sc: Scenario, starts: np.ndarray, T: int, time_limit: float = 60.0, threads: int = 1,
             backend: str = "auto") -> tuple[str, list[list[int]] | None, float]:
    """Is there a plan of ``T`` steps that covers every target? Returns the status (``feasible``,
    ``infeasible``, ``unknown``: the time limit), a witness (each UAV's cells at steps 0..T) and the seconds.
    ``backend``: ``cpsat`` (OR-Tools, much the stronger here), ``highs`` (scipy's MIP solver, no extra
    dependency; fine for small maps), ``auto``: CP-SAT when it imports."""
    if backend == "auto":
        backend = "cpsat" if have_cpsat() else "highs"
    if backend == "cpsat":
        return _feasible_cpsat(sc, starts, T, time_limit, threads)
    if backend != "highs":
        raise ValueError(f"backend must be auto, cpsat or highs, got {backend!r}")
    return _feasible_highs(sc, starts, T, time_limit, threads)


def _layers(sc: Scenario, starts: np.ndarray, T: int) -> tuple[np.ndarray, int, list[np.ndarray], np.ndarray,
                                                                 list[np.ndarray]]:
    """The variables' layout: ``var[u, t, c]`` (index, -1: no variable, the cell out of reach by then), their
    count, the predecessor lists, the targets and the cells that see each target."""
    U, HW = len(starts), sc.HW
    # every action but IDLE: moves (a blocked one stays put) and the hover of the 5-action set
    pred = _predecessors(sc.next_cell[:, :sc.n_actions])
    passable = ~sc.obstacle
    dist = np.stack([sc.distances_from(np.array([s])) for s in starts])  # (U, HW), -1: unreachable
    var = -np.ones((U, T + 1, HW), np.int64)
    n = 0
    for u in range(U):
        for t in range(T + 1):
            cells = np.flatnonzero(passable & (dist[u] >= 0) & (dist[u] <= t))
            var[u, t, cells] = np.arange(n, n + len(cells))
            n += len(cells)
    targets = _targets(sc, starts)
    return var, n, pred, targets, _seers(sc, targets)


def _paths(var: np.ndarray, chosen: np.ndarray) -> list[list[int]]:
    """Each UAV's cell per step from the chosen variables (a bool per variable)."""
    U, T1, _ = var.shape
    return [[int(np.flatnonzero((var[u, t] >= 0) & chosen[np.maximum(var[u, t], 0)])[0]) for t in range(T1)]
            for u in range(U)]


def _feasible_cpsat(sc: Scenario, starts: np.ndarray, T: int, time_limit: float,
                    threads: int) -> tuple[str, list[list[int]] | None, float]:
    from ortools.sat.python import cp_model

    starts = np.asarray(starts, np.int64)
    U = len(starts)
    var, n, pred, targets, seers = _layers(sc, starts, T)
    if len(targets) == 0:
        return "feasible", [[int(s)] * (T + 1) for s in starts], 0.0
    m = cp_model.CpModel()
    x = [m.new_bool_var("") for _ in range(n)]
    idle = [[m.new_bool_var("") for _ in range(T + 1)] for _ in range(U)]  # landed: stays for good
    succ: list[list[int]] = [[] for _ in range(sc.HW)]
    for cell in range(sc.HW):
        for p in pred[cell]:
            succ[int(p)].append(cell)
    for u in range(U):
        m.add(idle[u][0] == 0)
        for t in range(T + 1):
            m.add_exactly_one([x[i] for i in var[u, t][var[u, t] >= 0]])
        for t in range(T):
            m.add_implication(idle[u][t], idle[u][t + 1])
            for c in np.flatnonzero(var[u, t + 1] >= 0):  # came by a move, or has landed
                pv = var[u, t, pred[c]]
                m.add_bool_or([x[var[u, t + 1, c]].Not(), idle[u][t + 1]] + [x[i] for i in pv[pv >= 0]])
            for c in np.flatnonzero(var[u, t] >= 0):
                # landed: the same cell; flying: on to a successor (implied; helps propagation)
                m.add_bool_or([idle[u][t + 1].Not(), x[var[u, t, c]].Not(), x[var[u, t + 1, c]]])
                sv = var[u, t + 1, succ[c]]
                m.add_bool_or([x[var[u, t, c]].Not(), idle[u][t + 1], *[x[i] for i in sv[sv >= 0]]])
    for i in range(len(targets)):  # every target seen at some step >= 1 (a linear row: the LP sees it)
        idx = var[:, 1:, seers[i]].ravel()
        m.add(sum(x[j] for j in idx[idx >= 0]) >= 1)
    solver = cp_model.CpSolver()
    solver.parameters.max_time_in_seconds = float(time_limit)
    solver.parameters.num_workers = int(threads)
    solver.parameters.random_seed = 0
    solver.parameters.linearization_level = 2
    t0 = time.perf_counter()
    status = solver.Solve(m)
    secs = time.perf_counter() - t0
    if status in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        chosen = np.array([solver.BooleanValue(v) for v in x])
        return "feasible", _paths(var, chosen), secs
    if status == cp_model.INFEASIBLE:
        return "infeasible", None, secs
    return "unknown", None, secs


def _feasible_highs(sc: Scenario, starts: np.ndarray, T: int, time_limit: float,
                    threads: int) -> tuple[str, list[list[int]] | None, float]:
    from scipy.optimize import Bounds, LinearConstraint, milp
    from scipy.sparse import coo_matrix

    starts = np.asarray(starts, np.int64)
    U = len(starts)
    var, n, pred, targets, seers = _layers(sc, starts, T)
    if len(targets) == 0:
        return "feasible", [[int(s)] * (T + 1) for s in starts], 0.0
    rows, cols, vals, lo, hi = [], [], [], [], []
    r = 0

    def add(idx: np.ndarray, coef: np.ndarray, lb: float, ub: float) -> None:
        nonlocal r
        rows.append(np.full(len(idx), r))
        cols.append(idx)
        vals.append(coef)
        lo.append(lb)
        hi.append(ub)
        r += 1

    idle = n + np.arange(U * (T + 1)).reshape(U, T + 1)  # landed: stays for good
    n_all = n + U * (T + 1)
    for u in range(U):
        add(np.array([idle[u, 0]]), np.ones(1), 0, 0)
        for t in range(T + 1):  # one cell per UAV and step
            idx = var[u, t][var[u, t] >= 0]
            add(idx, np.ones(len(idx)), 1, 1)
        for t in range(T):
            add(np.array([idle[u, t], idle[u, t + 1]]), np.array([1.0, -1.0]), -np.inf, 0)
            # x[u, t+1, c] <= sum of x[u, t, n] over predecessors n + idle[u, t+1]
            for c in np.flatnonzero(var[u, t + 1] >= 0):
                pv = var[u, t, pred[c]]
                pv = pv[pv >= 0]
                add(np.concatenate([[var[u, t + 1, c], idle[u, t + 1]], pv]),
                    np.concatenate([[1.0, -1.0], -np.ones(len(pv))]), -np.inf, 0)
            # landed: x[u, t+1, c] >= x[u, t, c] + idle[u, t+1] - 1
            for c in np.flatnonzero(var[u, t] >= 0):
                add(np.array([var[u, t + 1, c], var[u, t, c], idle[u, t + 1]]), np.array([1.0, -1.0, -1.0]),
                    -1, np.inf)
    for i in range(len(targets)):  # every target seen at some step >= 1 by some UAV
        idx = var[:, 1:, seers[i]].ravel()
        idx = idx[idx >= 0]
        add(idx, np.ones(len(idx)), 1, np.inf)
    A = coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(r, n_all)).tocsr()
    t0 = time.perf_counter()
    res = milp(np.zeros(n_all), constraints=LinearConstraint(A, np.asarray(lo), np.asarray(hi)),
               integrality=np.ones(n_all), bounds=Bounds(0, 1),
               options={"time_limit": float(time_limit), "disp": False, "presolve": True})
    secs = time.perf_counter() - t0
    if res.status == 0 and res.x is not None:
        return "feasible", _paths(var, res.x[:n] > 0.5), secs
    if res.status == 2:
        return "infeasible", None, secs
    return "unknown", None, secs


def _predecessors(nxt: np.ndarray) -> list[np.ndarray]:
    """For each cell ``c``: the cells one move away from it; ``c`` itself when a move from ``c`` is
    blocked (the simulator's wait with 4 or 8 actions) or the move set has a hover."""
    HW = len(nxt)
    src = np.repeat(np.arange(HW), nxt.shape[1])
    dst = nxt.ravel()
    order = np.argsort(dst, kind="stable")
    src, dst = src[order], dst[order]
    bounds = np.searchsorted(dst, np.arange(HW + 1))
    return [np.unique(src[bounds[c]:bounds[c + 1]]) for c in range(HW)]


# ---- bounds and the climb --------------------------------------------------------------------------------
def parity_bound(sc: Scenario, starts: np.ndarray) -> int:
    """A lower bound on the makespan from the grid's two colours (4 or 5 actions, 1x1 footprint; 1 otherwise):
    a side move changes a cell's colour ((row + col) % 2) and a pause keeps it but covers nothing, so in
    ``T`` steps a UAV lands on new cells of its start's other colour at most ``ceil(T / 2)`` times and of
    its start's colour at most ``floor(T / 2)`` times. The least ``T`` at which both colours' targets fit."""
    if sc.n_actions == 8 or tuple(sc.config.footprint) != (1, 1):
        return 1
    starts = np.asarray(starts, np.int64)
    targets = _targets(sc, starts)
    colour = (targets // sc.W + targets % sc.W) % 2
    need = np.bincount(colour, minlength=2)
    start_colour = (starts // sc.W + starts % sc.W) % 2
    T = 0
    while True:
        T += 1
        have = np.zeros(2, np.int64)
        for k in start_colour:
            have[1 - k] += (T + 1) // 2
            have[k] += T // 2
        if (have >= need).all():
            return T


def lower_bound(sc: Scenario, starts: np.ndarray) -> int:
    """The best of the simulator's bound (cells per UAV, farthest cell) and :func:`parity_bound`."""
    return max(int(sc.lower_bound(np.asarray(starts, np.int64))), parity_bound(sc, starts))


def check_witness(sc: Scenario, starts: np.ndarray, paths: list[list[int]]) -> int:
    """The step at which a witness (each UAV's cells at steps 0..T) has covered every target, after checking
    that each step is a move of the task's action set, a blocked move or a pause after landing; raises
    ``AssertionError`` otherwise."""
    starts = np.asarray(starts, np.int64)
    targets = set(int(c) for c in _targets(sc, starts))
    pred = _predecessors(sc.next_cell[:, :sc.n_actions])
    done = 0
    for u, path in enumerate(paths):
        assert path[0] == starts[u]
        landed = False
        for t in range(1, len(path)):
            ok = path[t - 1] in pred[path[t]]
            if not ok:
                assert path[t] == path[t - 1], f"UAV {u}: no move from {path[t - 1]} to {path[t]}"
                landed = True
            elif landed and path[t] != path[t - 1]:
                raise AssertionError(f"UAV {u} moves after landing at step {t}")
    seen: set[int] = set()
    for t in range(1, max(len(p) for p in paths)):
        for path in paths:
            if t < len(path):
                seen.update(int(c) for c in sc.footprint[path[t]] if c < sc.HW)
        if targets <= seen:
            done = t
            break
    assert targets <= seen, "the witness leaves targets uncovered"
    return done


def min_makespan(sc: Scenario, starts: np.ndarray, time_limit: float = 60.0, threads: int = 1,
                 backend: str = "auto", upper: int | None = None, max_horizons: int = 8) -> ExactResult:
    """Raise the horizon from :func:`lower_bound` while each is proven infeasible; where the solver leaves
    one undecided within ``time_limit``, come down from the incumbent (``upper``: a makespan known
    feasible, e.g. a planner's plan, or the solver's witness) while one step below it is feasible. Optimal
    when the proven bound meets the incumbent. At most ``max_horizons`` solves."""
    starts = np.asarray(starts, np.int64)
    res = ExactResult(lower=lower_bound(sc, starts), upper=upper, optimal=False, solve_s=0.0)

    def solve(T: int) -> str:
        status, paths, secs = feasible(sc, starts, T, time_limit, threads, backend)
        res.solve_s += secs
        res.horizons.append({"T": T, "status": status, "seconds": round(secs, 2)})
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
