"""``boustrophedon``: a classical (no search, no learning) multi-UAV coverage baseline.

Seventeen fixed constructions are built and each is timed collision-free by
:func:`planners.tours.schedule`; the one that reaches full coverage first is flown:

* **path split** (16): one boustrophedon (lawnmower) order of every target cell, by rows or by columns from
  each corner, split into ``U`` consecutive pieces with the smallest makespan (flight from the start to the
  piece + the piece), pieces handed to the UAVs in index order or reversed. This is the path split of
  multi-robot spanning-tree coverage (MSTC, Hazon & Kaminka 2005) with a lawnmower path instead of the
  STC path (STC needs 2x2 mega-cells, which the single-cell obstacles of E1-E3 break).
* **equal-area partition** (1): parts of equal size grown from the starts (the goal of DARP, Kapoutsis et
  al. 2017, reached by region growing: DARP's weighted-distance assignment leaves disconnected pieces when
  the starts are neighbours, as in E1-E3), each covered by the shortest of its 8 lawnmower orders.

Consecutive cells are joined by shortest paths; targets covered on the way are skipped, UAVs wait instead
of colliding, and a UAV whose piece is done lands where it blocks nobody.
"""

from __future__ import annotations

import heapq
from typing import Any

import numpy as np

from planners.base import OfflinePlanner
from planners.flight_check import check_schedule
from planners.tours import BIG, TourModel, check_size, schedule


def grow_partition(tm: TourModel) -> np.ndarray:
    """(N,) UAV index per target: equal-size connected parts grown from the starts.

    The UAV with the smallest part (ties: lowest index) takes the unassigned cell next to its part that is
    nearest to its start; cells that are no target (starts, no-fly zones) can be crossed by anyone. A UAV
    walled in by the other parts takes the nearest free cell anywhere (its part then has several pieces).
    So the sizes differ by at most one, and parts are connected unless a UAV was walled in.
    """
    U, N = tm.U, tm.N
    sc = tm.sc
    assign = np.full(N, -1, np.int64)
    heaps: list[list[tuple[int, int]]] = [[] for _ in range(U)]
    seen = [np.zeros(sc.HW, bool) for _ in range(U)]
    crossable = ~sc.obstacle
    crossable[tm.targets] = False

    nxt = tm.graph.next_rows  # the cell each move leads to (the cell itself where blocked), as lists

    def expand(u: int, c: int) -> None:  # push the neighbours of c (through crossable cells) onto u's heap
        stack = [c]
        while stack:
            x = stack.pop()
            for n in nxt[x]:
                if seen[u][n] or n == x:
                    continue
                seen[u][n] = True
                k = int(tm.target_of[n])
                if k >= 0:
                    heapq.heappush(heaps[u], (int(dist[u, k]), k))
                elif crossable[n]:
                    stack.append(n)

    dist = tm.node_dist(np.arange(N, N + U)[:, None], np.arange(N)[None, :])  # (U, N) start -> target
    for u in range(U):
        seen[u][tm.starts[u]] = True
        expand(u, int(tm.starts[u]))
    sizes = np.zeros(U, np.int64)
    left = N
    while left:
        u = min(range(U), key=lambda v: (sizes[v], v))
        h = heaps[u]
        while h and assign[h[0][1]] >= 0:
            heapq.heappop(h)
        if h:
            _, k = heapq.heappop(h)
        else:  # walled in by the other parts: take the nearest free cell anywhere (a new piece)
            k = int(np.argmin(np.where(assign < 0, dist[u], BIG * 10)))
        assign[k] = u
        sizes[u] += 1
        left -= 1
        expand(u, int(tm.targets[k]))
    assign[assign < 0] = 0
    return assign


def boustrophedon(tm: TourModel, cells: np.ndarray, start: int) -> list[int]:
    """The shortest of the 8 lawnmower orders (rows or columns, 4 corners) of ``cells`` from ``start``."""
    if len(cells) == 0:
        return []
    best: list[int] = []
    best_len = BIG * 10
    for order in lawnmower_orders(tm, cells):
        o = np.asarray(order)
        length = int(tm.dist(start, o[0]) + tm.dist(o[:-1], o[1:]).sum())
        if length < best_len:
            best_len, best = length, order
    return best


def dfs_order(tm: TourModel, root: int) -> list[int]:
    """The targets in the order a depth-first walk of the map's cells from ``root`` first meets them (the
    spanning-tree coverage path of multi-robot STC, on cells): in a maze, one walk along every corridor."""
    nbr = tm.sc.graph.nbr
    is_target = np.zeros(tm.sc.HW, bool)
    is_target[tm.targets] = True
    seen = np.zeros(tm.sc.HW, bool)
    out, stack = [], [root]
    while stack:
        c = stack.pop()
        if seen[c]:
            continue
        seen[c] = True
        if is_target[c]:
            out.append(c)
        stack.extend(int(n) for n in nbr[c][::-1] if n >= 0 and not seen[n])
    missed = [int(c) for c in tm.targets if not seen[c]]  # only through no-fly cells: none on connected maps
    return out + missed


def split_path(tm: TourModel, order: list[int], uav_order: list[int]) -> list[list[int]]:
    """Split one coverage order into ``U`` consecutive pieces, piece ``k`` flown by UAV ``uav_order[k]``,
    with the smallest makespan (flight to the piece's first cell + the piece): a binary search on the
    makespan, filling pieces greedily in order (the path split of multi-robot STC, Hazon & Kaminka 2005)."""
    U = tm.U
    if not order:
        return [[] for _ in range(U)]
    cells = np.asarray(order)
    step = np.concatenate([[0], tm.dist(cells[:-1], cells[1:])])

    def fill(M: int) -> list[list[int]] | None:
        pieces: list[list[int]] = [[] for _ in range(U)]
        i = 0
        for k in range(U):
            u = uav_order[k]
            if i == len(cells):
                break
            t = int(tm.dist(tm.starts[u], cells[i]))
            if t > M:
                return None
            pieces[u].append(int(cells[i]))
            i += 1
            while i < len(cells) and t + step[i] <= M:
                t += int(step[i])
                pieces[u].append(int(cells[i]))
                i += 1
        return pieces if i == len(cells) else None

    # an upper bound that is surely feasible: BIG when some cell is unreachable, as the old table gave
    reach = tm.dist(tm.starts[:, None], np.arange(tm.sc.HW)[None, :])
    lo, hi = 1, int(step.sum() + reach.max(initial=0)) + 1
    best = fill(hi)
    while lo < hi:
        mid = (lo + hi) // 2
        got = fill(mid)
        if got is None:
            lo = mid + 1
        else:
            hi, best = mid, got
    assert best is not None
    return best


def lawnmower_orders(tm: TourModel, cells: np.ndarray) -> list[list[int]]:
    """The 8 boustrophedon orders of ``cells``: by rows or by columns, from each corner."""
    W = tm.sc.W
    r, c = np.divmod(cells, W)
    out = []
    for major, minor in ((r, c), (c, r)):
        for flip_major in (False, True):
            for flip_first in (False, True):
                a = -major if flip_major else major
                rank = np.unique(a, return_inverse=True)[1]
                odd = (rank % 2 == 1) ^ flip_first
                key = np.where(odd, -minor, minor)
                out.append([int(v) for v in cells[np.lexsort((key, a))]])
    return out


class BoustrophedonPlanner(OfflinePlanner):
    """Classical multi-UAV coverage: boustrophedon paths, split among the UAVs or per equal-area part."""

    name = "boustrophedon"
    label = "Boustrophedon split/partition (classical)"
    # no settings (Planner.Settings, empty): a fixed set of constructions, the shortest is flown

    def __init__(self, config: Any, seed: int = 0, **params: Any):
        super().__init__(config, seed, **params)
        check_size(self.scenario, self.name)  # refuse a map too large for the tour tables before any work

    def candidates(self, tm: TourModel) -> list[tuple[str, list[list[int]]]]:
        """Every construction tried: (name, per-UAV target orders)."""
        U = tm.U
        out: list[tuple[str, list[list[int]]]] = []
        for i, order in enumerate(lawnmower_orders(tm, tm.targets)):
            for name, perm in (("fwd", list(range(U))), ("rev", list(range(U))[::-1])):
                out.append((f"split/sweep{i}/{name}", split_path(tm, order, perm)))
        for root in sorted({int(tm.starts[0]), int(tm.starts[-1])}):  # spanning-tree orders: mazes are trees
            order = dfs_order(tm, root)
            for name, perm in (("fwd", list(range(U))), ("rev", list(range(U))[::-1])):
                out.append((f"split/tree{root}/{name}", split_path(tm, order, perm)))
        assign = grow_partition(tm)
        out.append(("partition", [boustrophedon(tm, tm.targets[assign == u], int(tm.starts[u])) for u in range(U)]))
        return out

    def _plan(self, starts: np.ndarray) -> np.ndarray:
        tm = TourModel(self.scenario, starts)
        cands = self.candidates(tm)
        ev = tm.evaluate(np.stack([tm.encode(o) for _, o in cands]), conflicts=False)
        scheds = [check_schedule(self.scenario, starts, schedule(tm, o)) for _, o in cands]
        best = min(range(len(cands)), key=lambda i: (*scheds[i].rank, ev["energy"][i], i))
        name, orders = cands[best]
        sch = scheds[best]
        self.info.update(n_evals=len(cands), construction=name, part_sizes=[len(o) for o in orders],
                         scheduled_makespan=sch.full_step, waits=sch.waits, repaired=sch.repaired)
        return sch.actions
