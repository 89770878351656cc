"""Reference planners: ``random`` (uniform actions) and ``greedy`` (nearest unclaimed uncovered cell).

``greedy``, every step and for every copy:

1. a BFS from each UAV over passable cells, avoiding no-fly zones while any target is reachable without
   them;
2. targets are assigned one by one, the (UAV, uncovered cell) pair with the smallest distance first, so no
   two UAVs chase the same cell (a UAV left without one heads for the nearest uncovered cell anyway);
3. moves are committed in rounds: a UAV may step into a cell no committed UAV will occupy and that no
   uncommitted UAV stands on (it might stay); a swap is never allowed. A UAV whose shortest-path step is
   taken tries its other moves by distance to its target, then holds its cell (``WAIT``: a hover with 5
   actions, a stay against a wall with 4/8: a wait, never a collision).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

from envs.graph import safe_move
from envs.sim import WAIT, CoverageSim, Scenario
from planners.base import Planner


class RandomPlanner(Planner):
    """Uniformly random actions from the planner's own seeded generator."""

    name = "random"
    label = "Random"
    sensing_modes = frozenset({"known", "radius"})  # reads nothing of the map

    def _act(self, sim: CoverageSim, state: Any) -> tuple[np.ndarray, Any]:
        return self.rng.integers(0, self.scenario.n_actions, (sim.B, sim.U)), None


def bfs(sc: Scenario, source: int, allowed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distances and first moves from ``source`` over cells where ``allowed`` (flat bool):
    :meth:`envs.graph.MoveGraph.first_moves` on the scenario's move graph (``dist`` -1 unreachable, ``first``
    the action at ``source`` that starts a shortest path, -1 for the source and unreachable cells)."""
    g = sc.graph
    return g.first_moves(source, allowed, g.queue)


@njit(cache=True, nogil=True)
def _match(D, target):  # pragma: no cover - compiled
    """:func:`assign_nearest` on column indices: ``target[u]`` = the column of UAV ``u`` (-1: none)."""
    U, n = D.shape
    inf = np.inf
    free_c = np.ones(n, np.bool_)
    free_u = np.ones(U, np.bool_)
    best_v = np.full(U, inf)
    best_c = np.full(U, -1, np.int64)
    for u in range(U):  # each row's smallest free entry, the first on ties (row-major argmin order)
        for c in range(n):
            if D[u, c] < best_v[u]:
                best_v[u], best_c[u] = D[u, c], c
    for _ in range(min(U, n)):
        u = -1
        for w in range(U):
            if free_u[w] and (u < 0 or best_v[w] < best_v[u]):
                u = w
        if u < 0 or not best_v[u] < inf:
            break
        c = best_c[u]
        target[u] = c
        free_u[u] = False
        free_c[c] = False
        for w in range(U):  # rows whose best column was just taken look again
            if free_u[w] and best_c[w] == c:
                best_v[w], best_c[w] = inf, -1
                for k in range(n):
                    if free_c[k] and D[w, k] < best_v[w]:
                        best_v[w], best_c[w] = D[w, k], k
    for u in range(U):  # no cell of its own left: head for the nearest anyway
        if target[u] < 0:
            b, bv = -1, inf
            for c in range(n):
                if D[u, c] < bv:
                    b, bv = c, D[u, c]
            target[u] = b


def assign_nearest(dist: list[np.ndarray], todo: np.ndarray) -> np.ndarray:
    """(U,) target cell per UAV (-1: none): the (UAV, cell of ``todo``) pair with the fewest steps first, no
    cell twice (ties: the lowest UAV, then the first cell); a UAV left without one heads for its nearest
    cell anyway. ``dist[u]``: UAV ``u``'s BFS distances (-1: unreachable)."""
    U = len(dist)
    target = np.full(U, -1, np.int64)
    if len(todo) == 0:
        return target
    D = np.array([d[todo] for d in dist], np.float64)
    D[D < 0] = np.inf
    _match(D, target)
    return np.where(target >= 0, todo[np.maximum(target, 0)], -1)


class GreedyPlanner(Planner):
    """Each UAV goes by BFS to the nearest uncovered cell no teammate has claimed, avoiding collisions."""

    name = "greedy"
    label = "Greedy (BFS)"

    def _act(self, sim: CoverageSim, state: Any) -> tuple[np.ndarray, Any]:
        out = np.zeros((sim.B, sim.U), np.int64)
        for b in range(sim.B):
            out[b] = self._decide(sim.pos[b], sim.covered[b, : self.scenario.HW])
        return out, None

    def _decide(self, pos: np.ndarray, covered: np.ndarray) -> np.ndarray:
        sc = self.scenario
        U = len(pos)
        todo = np.flatnonzero(sc.coverable & ~covered)
        no_nfz = ~sc.obstacle & ~sc.nfz
        dist, first = [], []
        for u in range(U):
            allowed = no_nfz.copy()
            allowed[pos[u]] = True
            d, f = bfs(sc, int(pos[u]), allowed)
            if len(todo) and (d[todo] < 0).all():  # only reachable through a no-fly zone
                d, f = bfs(sc, int(pos[u]), ~sc.obstacle)
            dist.append(d)
            first.append(f)
        target = assign_nearest(dist, todo)
        return self._commit(pos, target, dist, first)

    def _commit(self, pos: np.ndarray, target: np.ndarray, dist: list[np.ndarray],
                first: list[np.ndarray]) -> np.ndarray:
        sc = self.scenario
        U = len(pos)
        moves = [a for a in range(sc.n_actions) if sc.action_moves[a]]
        hover = [a for a in range(sc.n_actions) if sc.action_hover[a]]
        # candidate actions per UAV, best first
        prefs: list[list[int]] = []
        for u in range(U):
            p, t = int(pos[u]), int(target[u])
            cands: list[tuple[float, int]] = []
            if t >= 0:
                best = int(first[u][t])
                if best >= 0:
                    cands.append((-1.0, best))
                td, _ = self._dist_to(t)
                for a in moves:
                    n = int(sc.next_cell[p, a])
                    if n != p and a != best:
                        dn = td[n]
                        cands.append((float(dn) if dn >= 0 else 1e9, a))
            else:
                cands += [(0.0, a) for a in moves if int(sc.next_cell[p, a]) != p]
            cands.sort()
            prefs.append([a for _, a in cands])
        decided = np.full(U, -1, np.int64)
        nxt = np.full(U, -1, np.int64)
        undecided = set(range(U))
        progress = True
        while undecided and progress:  # rounds: commit moves that are safe given the committed ones
            progress = False
            for u in sorted(undecided):
                for k, a in enumerate(prefs[u]):
                    n = int(sc.next_cell[pos[u], a])
                    if safe_move(u, n, pos, nxt, undecided):
                        # only take a non-first choice once nobody else can still commit
                        if k == 0 or not self._others_can_move(u, pos, nxt, undecided, prefs):
                            decided[u], nxt[u] = a, n
                            undecided.discard(u)
                            progress = True
                        break
        for u in sorted(undecided):  # stay put safely: a declared hold (a hover, or against a wall)
            p = int(pos[u])
            if hover or any(sc.next_cell[p, a] == p for a in moves):
                decided[u], nxt[u] = WAIT, p
                undecided.discard(u)
        if undecided:
            self._boxed(pos, prefs, undecided, decided, nxt)
        return decided

    def _boxed(self, pos: np.ndarray, prefs: list[list[int]], undecided: set[int], decided: np.ndarray,
               nxt: np.ndarray) -> None:
        """The UAVs left can neither move safely nor hold (an open cell without a hover): any safe move; else
        a chain of holders moved along (:meth:`_push`); else a neighbour cell taken from the UAV entering it,
        which holds instead (:meth:`_take_over`); else a move that keeps everyone in place (a collision)."""
        sc = self.scenario
        moves = [a for a in range(sc.n_actions) if sc.action_moves[a]]
        progress = True
        while undecided and progress:  # a room made for one may open a cell next to another: again
            progress = False
            for u in sorted(undecided):
                for a in prefs[u]:
                    n = int(sc.next_cell[pos[u], a])
                    if safe_move(u, n, pos, nxt, undecided):
                        decided[u], nxt[u] = a, n
                        undecided.discard(u)
                        progress = True
                        break
            for u in sorted(undecided):
                if self._push(u, pos, decided, nxt) or self._take_over(u, pos, prefs[u], undecided, decided, nxt):
                    undecided.discard(u)
                    progress = True
        for u in sorted(undecided):  # the move that stops the fewest others (both UAVs of a conflict stay)
            p = int(pos[u])

            def stopped(a: int, p: int = p) -> int:
                n = int(sc.next_cell[p, a])
                if n == p or any(nxt[v] == pos[v] == n for v in range(len(pos))):
                    return 0  # a blocked move, or into a UAV that holds anyway
                w = [v for v in range(len(pos)) if nxt[v] == n]
                return len(w) + sum(1 for v in w for x in range(len(pos)) if nxt[x] == pos[v] != n)

            decided[u], nxt[u] = min(moves, key=stopped), p

    def _take_over(self, u: int, pos: np.ndarray, prefs: list[int], undecided: set[int], decided: np.ndarray,
                   nxt: np.ndarray) -> bool:
        """Boxed-in UAV ``u`` takes a neighbour cell another UAV was to enter: that one holds instead (where it
        may), and so does every UAV that was to follow it into its cell."""
        sc = self.scenario
        hover = bool(sc.action_hover.any())
        for a in prefs:
            n = int(sc.next_cell[pos[u], a])
            w = next((v for v in range(len(pos)) if v != u and nxt[v] == n and pos[v] != n), None)
            if w is None:
                continue
            d2, n2 = decided.copy(), nxt.copy()
            stop, ok, seen = [w], True, set()
            while stop and ok:
                v = stop.pop()
                if v in seen:
                    continue
                seen.add(v)
                c = int(pos[v])
                if not (hover or (sc.next_cell[c, : sc.n_actions] == c).any()):
                    ok = self._elsewhere(v, n, pos, d2, n2, undecided)  # no hold here: another free cell
                    continue
                d2[v], n2[v] = WAIT, c
                stop += [x for x in range(len(pos)) if x != v and n2[x] == c and pos[x] != c]
            if ok and safe_move(u, n, pos, n2, undecided):
                decided[:], nxt[:] = d2, n2
                decided[u], nxt[u] = a, n
                return True
        return False

    def _push(self, u: int, pos: np.ndarray, decided: np.ndarray, nxt: np.ndarray) -> bool:
        """UAV ``u`` is boxed in by UAVs holding their cells: the shortest chain of holders from it to a free
        cell moves one cell along (each into the cell its successor leaves: no two on one cell, no swap).
        False: no such chain."""
        sc = self.scenario
        moves = [a for a in range(sc.n_actions) if sc.action_moves[a]]
        holder = {int(pos[v]): v for v in range(len(pos)) if v != u and nxt[v] == pos[v]}
        # a free cell: nobody's next cell, no undecided UAV on it (a cell a moving UAV leaves is free)
        taken = {int(c) for c in nxt if c >= 0} | {int(pos[v]) for v in range(len(pos)) if nxt[v] < 0} | {int(pos[u])}
        start = int(pos[u])
        parent: dict[int, tuple[int, int]] = {start: (-1, -1)}
        frontier = [start]
        while frontier:
            nxt_frontier = []
            for c in frontier:
                for a in moves:
                    n = int(sc.next_cell[c, a])
                    if n == c or n in parent:
                        continue
                    parent[n] = (c, a)
                    if n not in taken:  # a free cell: move the chain along
                        while n != start:
                            c, a = parent[n]
                            mover = u if c == start else holder[c]
                            decided[mover], nxt[mover] = a, n
                            n = c
                        return True
                    if n in holder:
                        nxt_frontier.append(n)
            frontier = nxt_frontier
        return False

    def _others_can_move(self, u: int, pos: np.ndarray, nxt: np.ndarray, undecided: set[int],
                         prefs: list[list[int]]) -> bool:
        for v in undecided:
            if v != u and prefs[v] and safe_move(v, int(self.scenario.next_cell[pos[v], prefs[v][0]]),
                                                  pos, nxt, undecided):
                return True
        return False

    def _elsewhere(self, v: int, n: int, pos: np.ndarray, decided: np.ndarray, nxt: np.ndarray,
                   undecided: set[int]) -> bool:
        """UAV ``v`` gives up cell ``n`` for another safe move (False: it has none)."""
        sc = self.scenario
        nxt[v] = -1
        for a in range(sc.n_actions):
            m = int(sc.next_cell[pos[v], a])
            if sc.action_moves[a] and m not in (n, int(pos[v])) and safe_move(v, m, pos, nxt, undecided | {v}):
                decided[v], nxt[v] = a, m
                return True
        return False

    def _dist_to(self, t: int) -> tuple[np.ndarray, np.ndarray]:
        cache = self.__dict__.setdefault("_dcache", {})
        if t not in cache:
            if len(cache) >= 4 * self.scenario.U + 16:  # bounded: two (H*W,) arrays an entry (1 MB at 256x256)
                del cache[next(iter(cache))]
            cache[t] = bfs(self.scenario, t, ~self.scenario.obstacle)
        return cache[t]
