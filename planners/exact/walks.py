"""The walks model: each UAV's flight as a route through copies of the cells (CP-SAT's multiple-circuit).

With a 1x1 footprint a plan of ``T`` steps is, once its pauses are dropped, ``U`` walks of at most ``T``
moves from the starts (a pause, a blocked move or a hover, covers nothing and only delays, and a UAV that
has landed stays), and the plan covers every target exactly when the walks enter every target cell. The
walks make ``U * T`` entries at most, one per move, and each target needs one, so at most ``W = U * T -
targets`` entries are spent elsewhere (a cell entered again, a no-fly cell, a start): every cell gets ``W +
1`` copies (a target's first one mandatory, the others optional, a copy used only after the one before),
the walks are routes from a depot through the start copies (``AddMultipleCircuit``: every used copy on
exactly one route, no cycle away from the depot), each arc a move of the task's action set, and an arc
``a -> b`` sets ``pos[b] = pos[a] + 1`` with every ``pos <= T``. The model is exact for the problem of
:mod:`planners.exact`, and small where ``W`` is: it decides E1 (``W = 2`` at the bound) and E2 (``W = 3``) in
seconds, where the time-expanded model of :mod:`planners.exact.timed` decided neither in 600 s; its size
grows with ``W**2`` (``(W + 1)**2`` arcs a move), so :func:`planners.exact.feasible` takes it only up to
:data:`MAX_SLACK`.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from envs.sim import Scenario
from planners.exact.bounds import targets_of

MAX_SLACK = 12  #: the largest W the ``auto`` backend gives this model (arcs grow with (W + 1)**2)


def applies(sc: Scenario) -> bool:
    """Whether the model is exact for the task: a 1x1 footprint (a move covers the cell it enters)."""
    return tuple(sc.config.footprint) == (1, 1)


def slack(sc: Scenario, starts: np.ndarray, T: int) -> int:
    """``W``: the entries of ``T``-step walks that can go to cells other than a target's first visit."""
    return len(starts) * T - len(targets_of(sc, np.asarray(starts, np.int64)))


def feasible_walks(sc: Scenario, starts: np.ndarray, T: int, time_limit: float,
                   threads: int) -> tuple[str, list[list[int]] | None, float]:
    """The walks model of horizon ``T`` solved by CP-SAT: status, witness (cells at steps 0..T), seconds."""
    from ortools.sat.python import cp_model

    if not applies(sc):
        raise ValueError("the walks model needs a 1x1 footprint")
    starts = np.asarray(starts, np.int64)
    targets = set(int(c) for c in targets_of(sc, starts))
    W = slack(sc, starts, T)
    dist = np.stack([sc.distances_from(np.array([s])) for s in starts])
    near = np.where(dist >= 0, dist, np.iinfo(np.int64).max).min(0)  # steps from the nearest start
    if W < 0 or any(near[c] > T for c in targets):
        return "infeasible", None, 0.0
    t0 = time.perf_counter()
    m = cp_model.CpModel()
    cells = [int(c) for c in np.flatnonzero(~sc.obstacle) if near[c] <= T]
    first = {int(s): None for s in starts}  # a start's copy 0 is the UAV at step 0
    copies: dict[int, list[int]] = {}
    used: list[Any] = []
    cell_of: list[int] = []
    arcs: list[tuple[int, int, Any]] = []
    one = m.new_constant(1)
    for c in cells:
        n = W + 1 if c in targets or c in first else W  # entries beyond a target's first: W at most
        copies[c] = list(range(len(cell_of), len(cell_of) + n))
        if not n:
            del copies[c]
            continue
        for j, v in enumerate(copies[c]):
            cell_of.append(c)
            if j == 0 and (c in targets or c in first):
                used.append(one)
                continue
            skip = m.new_bool_var("")
            arcs.append((v + 1, v + 1, skip))  # node 0 is the depot
            used.append(skip.Not())
            if j > 0:  # copies in order: no two solutions that differ only by which copy a visit took
                m.add_implication(used[v], used[copies[c][j - 1]])
    pos = [m.new_int_var(int(near[cell_of[v]]), T, "") for v in range(len(cell_of))]
    m.add(sum(used[v] for c, vs in copies.items() for v in (vs[1:] if c in targets or c in first else vs)) <= W)
    for s in starts:
        arcs.append((0, copies[int(s)][0] + 1, one))
        m.add(pos[copies[int(s)][0]] == 0)
    step0 = {copies[int(s)][0] for s in starts}
    for c, vs in copies.items():
        nbrs = {int(d) for d in sc.next_cell[c, :sc.n_actions]} - {c}
        for v in vs:
            arcs.append((v + 1, 0, m.new_bool_var("")))  # the walk ends here (the UAV lands)
            for d in nbrs & copies.keys():
                for w in copies[d]:
                    if w in step0:
                        continue
                    lit = m.new_bool_var("")
                    arcs.append((v + 1, w + 1, lit))
                    m.add(pos[w] == pos[v] + 1).only_enforce_if(lit)
    m.add_multiple_circuit(arcs)
    solver = cp_model.CpSolver()
    solver.parameters.max_time_in_seconds = max(0.1, float(time_limit) - (time.perf_counter() - t0))
    solver.parameters.num_workers = int(threads)
    solver.parameters.random_seed = 0
    status = solver.Solve(m)
    secs = time.perf_counter() - t0
    if status == cp_model.INFEASIBLE:
        return "infeasible", None, secs
    if status not in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        return "unknown", None, secs
    nxt = {a: b for a, b, lit in arcs if a != b and a != 0 and solver.BooleanValue(lit)}
    paths = []
    for s in starts:
        node, path = copies[int(s)][0] + 1, [int(s)]
        while nxt.get(node, 0) != 0:
            node = nxt[node]
            path.append(cell_of[node - 1])
        paths.append(path + [path[-1]] * (T + 1 - len(path)))  # landed for the rest of the horizon
    return "feasible", paths, secs
