"""greedy's compiled search: the numba BFS and the nearest-pair matching give the decisions of the
Python code they replaced (kept here as the specification), on known and unknown maps."""

from collections import deque

import numpy as np
import pytest

from envs import EnvConfig, Scenario
from envs.sim import CoverageSim
from planners import make_planner, reference
from planners.reference import assign_nearest, bfs


def _bfs_python(sc, source, allowed):
    """The Python BFS greedy used before it was compiled."""
    dist = np.full(sc.HW, -1, np.int64)
    first = np.full(sc.HW, -1, np.int64)
    dist[source] = 0
    q = deque([source])
    moves = [a for a in range(sc.n_actions) if sc.action_moves[a]]
    while q:
        c = q.popleft()
        for a in moves:
            n = sc.next_cell[c, a]
            if dist[n] < 0 and allowed[n]:
                dist[n] = dist[c] + 1
                first[n] = a if first[c] < 0 else first[c]
                q.append(n)
    return dist, first


def _assign_python(dist, todo):
    """The nearest-pair matching greedy used before it was compiled."""
    U = len(dist)
    D = np.array([d[todo] for d in dist], np.float64) if len(todo) else np.zeros((U, 0))
    D[D < 0] = np.inf
    target = np.full(U, -1, np.int64)
    free_u, free_c = np.ones(U, bool), np.ones(D.shape[1], bool)
    for _ in range(min(U, D.shape[1])):
        M = np.where(free_u[:, None] & free_c[None, :], D, np.inf)
        u, c = (int(v) for v in np.unravel_index(int(np.argmin(M)), M.shape))
        if not np.isfinite(M[u, c]):
            break
        target[u], free_u[u], free_c[c] = todo[c], False, False
    for u in map(int, np.flatnonzero(target < 0)):
        if D.shape[1] and np.isfinite(D[u]).any():
            target[u] = todo[int(np.argmin(D[u]))]
    return target


@pytest.mark.parametrize(("map_name", "actions"), [("E2", 4), ("E3", 8), ("maze:21:21:2", 5), ("rooms:24:24:1", 4)])
def test_bfs_equals_python(map_name, actions):
    sc = Scenario(EnvConfig(map=map_name, actions=actions))
    rng = np.random.default_rng(1)
    for src in rng.choice(np.flatnonzero(~sc.obstacle), 10, replace=False):
        for allowed in (~sc.obstacle, ~sc.obstacle & ~sc.nfz, rng.random(sc.HW) < 0.7):
            allowed = allowed.copy()
            allowed[src] = True
            got, want = bfs(sc, int(src), allowed), _bfs_python(sc, int(src), allowed)
            assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])


def test_assign_equals_python_with_ties_and_unreachable():
    rng = np.random.default_rng(2)
    for _ in range(300):
        U, n = int(rng.integers(1, 9)), int(rng.integers(0, 12))
        dist = [rng.integers(-1, 4, 40) for _ in range(U)]  # few values: many ties; -1: unreachable
        todo = np.sort(rng.choice(40, n, replace=False))
        assert np.array_equal(assign_nearest(dist, todo), _assign_python(dist, todo))


@pytest.mark.parametrize(("map_name", "uavs", "actions", "sensing"),
                         [("E1", 3, 4, "known"), ("E3", 5, 8, 2), ("random:24:24:3", 6, 4, "known"),
                          ("rooms:24:24:1", 8, 8, 1)])
def test_same_trajectory_as_python_greedy(monkeypatch, map_name, uavs, actions, sensing):
    cfg = EnvConfig(map=map_name, n_uavs=uavs, actions=actions, sensing=sensing)

    def run():
        planner = make_planner("greedy", cfg)
        sim = CoverageSim(planner.scenario, 1)
        sim.reset(seed=0)
        state, acts = planner.reset(sim), []
        for _ in range(planner.scenario.i_max):
            a, state = planner.act(sim, state)
            acts.append(a[0].copy())
            if sim.step(a).done[0]:
                break
        return np.array(acts)

    new = run()
    with monkeypatch.context() as m:
        m.setattr(reference, "bfs", _bfs_python)
        m.setattr(reference, "assign_nearest", _assign_python)
        import planners.frontier as frontier

        m.setattr(frontier, "bfs", _bfs_python)
        m.setattr(frontier, "assign_nearest", _assign_python)
        old = run()
    assert np.array_equal(new, old)
