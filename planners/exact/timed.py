"""The time-expanded model: one boolean per UAV, step and reachable cell (CP-SAT clauses or a HiGHS MIP).

For a horizon ``T``, binaries ``x[u, t, c]`` (UAV ``u`` on cell ``c`` after ``t`` steps) for the cells ``u``
can reach in ``t`` steps, and ``idle[u, t]`` (landed: it stays for good); one cell per UAV and step; a UAV
that has not landed came by an action of the task (``x[u, t+1, c] <= sum of x[u, t, n]`` over the cells
``n`` one action from ``c``: ``c`` itself only where a move from it is blocked, or with a hover), a landed
one stays; and every target cell covered (``sum over u and t of x[u, t, c] >= 1``). Any footprint and action
set; its size grows with ``T x cells``, and it decides narrow maps (E3) but not open 12x12 ones in minutes.
"""

from __future__ import annotations

import time

import numpy as np

from envs.sim import Scenario
from planners.exact.bounds import predecessors, targets_of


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


def _layers(sc: Scenario, starts: np.ndarray, T: int) -> tuple[np.ndarray, int, list[np.ndarray], np.ndarray,
                                                                 list[np.ndarray]]:
    """The variables' layout: ``var[u, t, c]`` (index, -1: no variable, the cell out of reach by then), their
    count, the predecessor lists, the targets and the cells that see each target."""
    U, HW = len(starts), sc.HW
    # every action but IDLE: moves (a blocked one stays put) and the hover of the 5-action set
    pred = predecessors(sc.next_cell[:, :sc.n_actions])
    passable = ~sc.obstacle
    dist = np.stack([sc.distances_from(np.array([s])) for s in starts])  # (U, HW), -1: unreachable
    var = -np.ones((U, T + 1, HW), np.int64)
    n = 0
    for u in range(U):
        for t in range(T + 1):
            cells = np.flatnonzero(passable & (dist[u] >= 0) & (dist[u] <= t))
            var[u, t, cells] = np.arange(n, n + len(cells))
            n += len(cells)
    targets = targets_of(sc, starts)
    return var, n, pred, targets, _seers(sc, targets)


def _paths(var: np.ndarray, chosen: np.ndarray) -> list[list[int]]:
    """Each UAV's cell per step from the chosen variables (a bool per variable)."""
    U, T1, _ = var.shape
    return [[int(np.flatnonzero((var[u, t] >= 0) & chosen[np.maximum(var[u, t], 0)])[0]) for t in range(T1)]
            for u in range(U)]


def feasible_cpsat(sc: Scenario, starts: np.ndarray, T: int, time_limit: float,
                    threads: int) -> tuple[str, list[list[int]] | None, float]:
    from ortools.sat.python import cp_model

    starts = np.asarray(starts, np.int64)
    U = len(starts)
    var, n, pred, targets, seers = _layers(sc, starts, T)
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


def feasible_highs(sc: Scenario, starts: np.ndarray, T: int, time_limit: float,
                    threads: int) -> tuple[str, list[list[int]] | None, float]:
    from scipy.optimize import Bounds, LinearConstraint, milp
    from scipy.sparse import coo_matrix

    starts = np.asarray(starts, np.int64)
    U = len(starts)
    var, n, pred, targets, seers = _layers(sc, starts, T)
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
