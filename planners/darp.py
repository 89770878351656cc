"""``darp``: a classical planner for large maps: a balanced partition of the map among the UAVs (in the
spirit of DARP, Kapoutsis et al. 2017) and one coverage walk per part.

1. **Partition** (:func:`grow_regions`): every UAV grows its part from its start, breadth-first (so a part
   holds the cells nearest its start that nobody took first); the UAV whose part is smallest against its
   quota takes its next cell. Cells are handed out until every passable cell reachable from a start has an
   owner; a UAV walled in by the others' parts stops growing. So every part is connected (through its own
   cells only) and holds its start; no-fly cells are owned too (to be crossed) but do not count.
2. **Walk** (:func:`region_walk`): each UAV covers its part alone, never leaving it: it steps to the
   neighbouring cell of its part still to be seen with the fewest such neighbours of its own (Warnsdorff's
   rule: walls and corners first, so no single cells are left behind), keeping its heading on ties; with
   none next to it, it flies to the nearest such cell of its part by breadth-first search (outside no-fly
   cells where it can).
3. **Balance**: the walks' lengths (the part's cells plus the detours) set new quotas, ``quota *= (mean /
   length) ** 0.5``, and the partition is grown again, ``rounds`` times; the partition with the shortest
   makespan is flown (DARP's iterative re-weighting, on walk lengths instead of cell counts).

Parts are disjoint and no walk leaves its part, so no two UAVs ever meet or swap, no move is blocked and
no UAV waits: the plan is collision-free without a scheduler. Memory is a few ``(U, H*W)`` arrays (no
node tables), so it plans a 256x256 map with 64 UAVs (see docs/evolutionary.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from envs.graph import MoveGraph, label, shortest_path
from planners.base import OfflinePlanner
from planners.flight import fly
from planners.settings import PlannerSettings, setting


@njit(cache=True, nogil=True)
def _push(nbr, passable, owner, seen, queues, tail, u, c):  # pragma: no cover - compiled
    """Queue for part ``u`` the free neighbours of ``c`` it has not queued yet."""
    for m in range(nbr.shape[1]):
        n = nbr[c, m]
        if n >= 0 and passable[n] and not seen[u, n] and owner[n] < 0:
            seen[u, n] = True
            queues[u, tail[u]] = n
            tail[u] += 1


@njit(cache=True, nogil=True)
def _grow(nbr, passable, counts, stems, quota, owner, sizes, queues):  # pragma: no cover - compiled
    """Balanced breadth-first region growing (see :func:`grow_regions`). ``stems`` (U, K), -1 padded:
    the cells each part starts with, seed end first; fills ``owner`` and ``sizes``."""
    U, K = stems.shape
    HW = nbr.shape[0]
    owner[:] = -1
    seen = np.zeros((U, HW), np.bool_)
    head = np.zeros(U, np.int64)
    tail = np.zeros(U, np.int64)
    sizes[:] = 0
    for u in range(U):
        for k in range(K):
            s = stems[u, k]
            if s >= 0 and owner[s] < 0:
                owner[s] = u
                sizes[u] += counts[s]
                seen[u, s] = True
    for u in range(U):
        for k in range(K):
            s = stems[u, k]
            if s < 0 or owner[s] != u:
                continue
            _push(nbr, passable, owner, seen, queues, tail, u, s)
    while True:
        best = -1
        best_r = 0.0
        for u in range(U):
            while head[u] < tail[u] and owner[queues[u, head[u]]] >= 0:  # taken by another part meanwhile
                head[u] += 1
            if head[u] < tail[u]:
                r = sizes[u] / quota[u]
                if best < 0 or r < best_r:
                    best, best_r = u, r
        if best < 0:
            return
        u = best
        c = queues[u, head[u]]
        head[u] += 1
        owner[c] = u
        sizes[u] += counts[c]
        _push(nbr, passable, owner, seen, queues, tail, u, c)


@njit(cache=True, nogil=True)
def _warnsdorff(nbr, heading_of, owner, u, cur, need, head_dir):  # pragma: no cover - compiled
    """The neighbour of ``cur`` in part ``u`` still to be seen with the fewest such neighbours of its own,
    keeping the heading on ties (-1: none)."""
    M = nbr.shape[1]
    best = -1
    best_key = 0
    for m in range(M):
        n = nbr[cur, m]
        if n < 0 or owner[n] != u or not need[n]:
            continue
        deg = 0
        for m2 in range(M):
            x = nbr[n, m2]
            if x >= 0 and x != cur and owner[x] == u and need[x]:
                deg += 1
        key = deg * 2 + (0 if heading_of[m] == head_dir else 1)
        if best < 0 or key < best_key:
            best, best_key = n, key
    return best


@njit(cache=True, nogil=True)
def _nearest_needed(nbr, owner, u, cur, need, nfz, queue, prev, mark, stamp):  # pragma: no cover - compiled
    """The nearest cell still to be seen by breadth-first search through part ``u`` from ``cur``, outside
    no-fly cells, else through them (-1: none), ``prev`` its search tree; and the last ``mark`` stamp used."""
    M = nbr.shape[1]
    found = -1
    for avoid in (True, False):
        stamp += 1
        mark[cur] = stamp
        prev[cur] = -1
        qh, qt = 0, 1
        queue[0] = cur
        while qh < qt and found < 0:
            c = queue[qh]
            qh += 1
            for m in range(M):
                n = nbr[c, m]
                if n < 0 or owner[n] != u or mark[n] == stamp or (avoid and nfz[n]):
                    continue
                mark[n] = stamp
                prev[n] = c
                if need[n]:
                    found = n
                    break
                queue[qt] = n
                qt += 1
        if found >= 0:
            break
    return found, stamp


@njit(cache=True, nogil=True)
def _see(path, lo, hi, footprint, need, owner, u):  # pragma: no cover - compiled
    """Mark the cells seen from ``path[lo:hi]`` as seen; the number of part ``u``'s cells among them."""
    seen = 0
    for i in range(lo, hi):
        c = path[i]
        for k in range(footprint.shape[1]):
            x = footprint[c, k]
            if need[x]:
                need[x] = False
                if owner[x] == u:
                    seen += 1
    return seen


@njit(cache=True, nogil=True)
def _walk(nbr, heading_of, owner, u, start, need, nfz, footprint, path, queue, prev):  # pragma: no cover
    """UAV ``u``'s coverage walk of its part (see :func:`region_walk`); ``need`` (HW + 1,) is cleared as
    cells are seen. Returns the number of cells written to ``path`` (the start excluded)."""
    HW, M = nbr.shape
    for k in range(footprint.shape[1]):
        need[footprint[start, k]] = False
    left = 0
    for c in range(HW):
        if need[c] and owner[c] == u:
            left += 1
    n_path = 0
    cur = start
    head_dir = -1
    mark = np.full(HW, -1, np.int64)
    stamp = 0
    while left > 0:
        best = _warnsdorff(nbr, heading_of, owner, u, cur, need, head_dir)
        if best >= 0:
            for m in range(M):
                if nbr[cur, m] == best:
                    head_dir = heading_of[m]
                    break
            steps_to = 1
            path[n_path] = best
        else:
            found, stamp = _nearest_needed(nbr, owner, u, cur, need, nfz, queue, prev, mark, stamp)
            if found < 0:  # nothing left that the part can reach (cannot happen: parts are connected)
                return n_path
            steps_to = 0
            c = found
            while c != cur:
                steps_to += 1
                c = prev[c]
            c = found
            for i in range(steps_to - 1, -1, -1):
                path[n_path + i] = c
                c = prev[c]
            last = path[n_path + steps_to - 2] if steps_to > 1 else cur
            for m in range(M):
                if nbr[last, m] == found:
                    head_dir = heading_of[m]
                    break
        left -= _see(path, n_path, n_path + steps_to, footprint, need, owner, u)
        n_path += steps_to
        cur = path[n_path - 1]
    return n_path


def spread_seeds(g: MoveGraph, starts: np.ndarray, k: int, lloyd: int = 3) -> np.ndarray:
    """``k`` cells spread over the coverable cells the starts reach: farthest-point sampling by steps (the
    first the cell farthest from the starts), then ``lloyd`` rounds moving each seed to the cell of its
    nearest-seed region closest to the region's centroid."""
    sc = g.sc
    _, d0 = label(g, starts)
    cand = np.flatnonzero(sc.coverable & (d0 >= 0))
    if len(cand) == 0:
        return np.asarray(starts[:k], np.int64)
    seeds = [int(cand[np.argmax(d0[cand])])]
    while len(seeds) < min(k, len(cand)):
        _, d = label(g, seeds)
        seeds.append(int(cand[np.argmax(d[cand])]))
    rc = np.stack(np.divmod(cand, sc.W), 1).astype(np.float64)
    for _ in range(lloyd):
        lab, _ = label(g, seeds)
        lc = lab[cand]
        new = []
        for i in range(len(seeds)):
            mine = np.flatnonzero(lc == i)
            if len(mine) == 0:
                new.append(seeds[i])
                continue
            centre = rc[mine].mean(0)
            new.append(int(cand[mine[np.argmin(((rc[mine] - centre) ** 2).sum(1))]]))
        if new == seeds or len(set(new)) < len(new):
            break
        seeds = new
    return np.asarray(seeds, np.int64)


def match_seeds(g: MoveGraph, starts: np.ndarray, seeds: np.ndarray) -> np.ndarray:
    """(U,) the seed of each UAV: the matching of least total steps from the starts (Hungarian); -1 for a
    UAV left without one (fewer seeds than UAVs)."""
    from scipy.optimize import linear_sum_assignment

    to_seed = np.stack([label(g, s)[1][starts] for s in seeds], 1).astype(np.float64)  # (U, seeds)
    to_seed[to_seed < 0] = 1e9
    rows, cols = linear_sum_assignment(to_seed)
    out = np.full(len(starts), -1, np.int64)
    out[rows] = seeds[cols]
    return out


def grow_regions(g: MoveGraph, stem: Any, quota: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(HW,) owner UAV of every cell (-1: obstacle or unreachable) and (U,) coverable cells per part,
    grown from the ``stem`` cells of each UAV (:func:`_grow`)."""
    sc = g.sc
    arr = np.asarray(stem, np.int64).reshape(len(stem), -1)
    U = len(arr)
    owner = np.empty(sc.HW, np.int64)
    sizes = np.empty(U, np.int64)
    queues = np.empty((U, sc.HW), np.int32)
    _grow(g.nbr, g.passable, sc.coverable.astype(np.int64), arr, np.asarray(quota, np.float64), owner, sizes, queues)
    return owner, sizes


def region_walk(g: MoveGraph, owner: np.ndarray, u: int, start: int) -> np.ndarray:
    """UAV ``u``'s walk (cells, the start excluded) that sees every coverable cell of its part."""
    sc = g.sc
    need = np.zeros(sc.HW + 1, np.bool_)
    need[: sc.HW] = sc.coverable & (owner == u)
    n_part = int((owner == u).sum())
    path = np.empty(max(4 * n_part + 4, 16), np.int64)  # a walk never passes 2 x its part (a spanning tree)
    queue = np.empty(sc.HW, np.int64)
    prev = np.empty(sc.HW, np.int64)
    n = _walk(g.nbr, g.heading, owner, u, int(start), need, sc.nfz, sc.footprint, path, queue, prev)
    return path[:n].copy()


@dataclass
class Partition:
    """The partition :func:`partition_walks` keeps and its walks."""

    owner: np.ndarray  #: (HW,) the UAV owning each cell (-1: none)
    sizes: np.ndarray  #: (U,) coverable cells per part
    walks: list[np.ndarray]  #: per UAV: the flight to its part, then the part's walk
    span: int  #: the longest walk
    round: int  #: the balancing round it came from
    history: list[int]  #: the longest walk of every round


def partition_walks(g: MoveGraph, starts: np.ndarray, rounds: int = 8, step: float = 0.5,
                    seeds: bool = True) -> Partition:
    """Steps 1-4 of the module docstring: seeds, the balanced partition, each UAV's flight to its part and
    walk of it, ``rounds`` of re-weighting; the partition with the shortest longest walk."""
    sc = g.sc
    U = len(starts)
    if seeds:  # parts grown round seeds spread over the map, each UAV flies to its own
        seed = match_seeds(g, starts, spread_seeds(g, starts, U))
    else:  # parts grown round the starts
        seed = np.asarray(starts, np.int64)
    grow_from = np.where(seed >= 0, seed, starts)
    quota = np.ones(U)
    best: Partition | None = None
    history: list[int] = []
    free = g.passable & ~sc.nfz
    for r in range(rounds):
        owner, sizes = grow_regions(g, grow_from, quota)
        walks = []
        for u in range(U):
            mine = owner == u
            _, d = label(g, starts[u])
            cells = np.flatnonzero(mine & (d >= 0))
            if len(cells) == 0:
                walks.append(np.zeros(0, np.int64))
                continue
            entry = int(cells[np.argmin(d[cells])])  # the cell of its part nearest the UAV
            way = shortest_path(g, int(starts[u]), entry, free | mine) or shortest_path(
                g, int(starts[u]), entry, g.passable) or []
            walks.append(np.concatenate([np.asarray(way, np.int64), region_walk(g, owner, u, entry)]))
        lengths = np.array([len(w) for w in walks], np.float64)
        span = int(lengths.max(initial=0))
        history.append(span)
        if best is None or span < best.span:
            best = Partition(owner, sizes, walks, span, r, history)
        active = lengths > 0
        if not active.any() or lengths[active].min() == span:
            break
        gain = (lengths[active].mean() / np.maximum(lengths, 1)) ** step
        quota = np.where(active, quota * gain, quota)
    assert best is not None
    return best


@dataclass(frozen=True)
class DARPSettings(PlannerSettings):
    """``darp``'s settings."""

    rounds: int = setting(8, "balancing rounds: partitions grown, each with new quotas from the walks' lengths",
                          1, 1000)
    seeds: bool = setting(True, "grow the parts round seeds spread over the map (each UAV flies to its own); "
                          "false: round the starts")
    step: float = setting(0.5, "exponent of the quota update, quota *= (mean / length) ** step", 0.0, 4.0)


class DARPPlanner(OfflinePlanner):
    """Balanced partition grown from the starts (DARP-style) + one Warnsdorff coverage walk per part."""

    name = "darp"
    label = "DARP-style partition + walks (classical)"
    Settings = DARPSettings
    settings: DARPSettings

    def _plan(self, starts: np.ndarray) -> np.ndarray:
        sc = self.scenario
        g = sc.graph
        s = self.settings
        part = partition_walks(g, starts, s.rounds, float(s.step), s.seeds)
        flight = fly(g, starts, part.walks, max(sc.i_max, part.span + 1) * 2)
        self.info.update(n_evals=len(part.history), round=part.round, makespans=part.history,
                         part_sizes=[int(s) for s in part.sizes], planned_makespan=part.span, waits=flight.waits,
                         forced=flight.forced)
        return flight.actions
