"""The move graph of a task and every search over it: reachability, breadth-first distances, first moves and
next hops, labels of the nearest source, all pairs, the frontier distances of the observation, and the
safe-move rule the collision-free planners commit moves by.

=========================  ===============================================================================
:func:`reachable_from`      cells of a grid connected to sources (4- or 8-connected): the map validator
:class:`MoveGraph`          a scenario's moves as tables, and the searches on them (compiled, numba):
                            distances from sources (the lower bound), first moves (``greedy``), labels and
                            shortest paths (``darp``), distance and next-hop tables (the tour planners)
:func:`reachable`           cells reached from sources over any neighbour table (the belief's planning map)
:func:`frontier_distance`   the ``frontier`` observation channel (and :func:`belief_frontier_distance`)
:func:`safe_move`           may a UAV step into a cell, given the moves already committed?
=========================  ===============================================================================

The compiled loops live in ``envs/_graph_kernels.py`` and are imported on first use, so that ``import envs``
does not load numba.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Hashable, Iterable, Iterator, Sequence
from functools import cached_property
from typing import Any, TypeVar

import numpy as np

#: 4-neighbourhood (side moves) and the 8-neighbourhood (with diagonals) of a grid, N, E, S, W first
NEIGH4 = ((-1, 0), (0, 1), (1, 0), (0, -1))
NEIGH8 = NEIGH4 + ((-1, 1), (1, 1), (1, -1), (-1, -1))

T = TypeVar("T", bound=Hashable)


_compiled: Any = None


def _kernels() -> Any:
    """``envs/_graph_kernels.py``, imported on first use (kept: a search may run thousands of times a plan)."""
    global _compiled
    if _compiled is None:
        from envs import _graph_kernels

        _compiled = _graph_kernels
    return _compiled


# --------------------------------------------------------------------------------------------------
# Grids (the map validator)
# --------------------------------------------------------------------------------------------------


def reachable_from(passable: np.ndarray, sources: list[tuple[int, int]], diagonal: bool = False) -> np.ndarray:
    """(H, W) bool: cells connected to any source through passable cells, 4-connected (side moves), or
    8-connected with ``diagonal`` (a diagonal move checks only its destination, as in the simulator)."""
    h, w = passable.shape
    flat = passable.ravel()
    seen = np.zeros(h * w, bool)
    neigh = NEIGH8 if diagonal else NEIGH4
    queue: deque[int] = deque()
    for r, c in sources:
        i = r * w + c
        if flat[i] and not seen[i]:
            seen[i] = True
            queue.append(i)
    while queue:
        r, c = divmod(queue.popleft(), w)
        for dr, dc in neigh:
            nr, nc = r + dr, c + dc
            if 0 <= nr < h and 0 <= nc < w:
                j = nr * w + nc
                if flat[j] and not seen[j]:
                    seen[j] = True
                    queue.append(j)
    return seen.reshape(h, w)


def bfs_order(sources: Iterable[T], neighbours: Callable[[T], Iterable[T]]) -> Iterator[T]:
    """The nodes a breadth-first search from ``sources`` reaches, in the order it takes them off its queue
    (FIFO, ``neighbours`` in their order); lazy, so a caller can stop at the first node it wants."""
    queue = deque(sources)
    seen = set(queue)
    while queue:
        c = queue.popleft()
        yield c
        for n in neighbours(c):
            if n not in seen:
                seen.add(n)
                queue.append(n)


# --------------------------------------------------------------------------------------------------
# A scenario's move graph
# --------------------------------------------------------------------------------------------------


class MoveGraph:
    """The moves of a scenario (``sc.graph``) as tables over flat cells, with the searches on them.

    ``next[c, m]``: the cell move ``m`` (the ``m``-th of :attr:`moves`, in action order) leads to from ``c``
    (``c`` itself when blocked); ``nbr[c, m]``: the same, -1 where blocked or from an obstacle; ``step``:
    ``next`` with a last column that stays put (hop index ``M``).
    """

    def __init__(self, sc: Any):
        self.sc = sc
        self.HW = int(sc.HW)
        self.moves: list[int] = [a for a in range(sc.n_actions) if sc.action_moves[a]]
        self.move_ids = np.array(self.moves, np.int64)
        cells = np.arange(sc.HW)
        nxt = sc.next_cell[:, self.moves]
        self.passable = ~sc.obstacle
        self.next = np.ascontiguousarray(nxt, np.int64)
        self.nbr = np.ascontiguousarray(np.where((nxt != cells[:, None]) & self.passable[:, None], nxt, -1), np.int64)
        self.step = np.concatenate([nxt, cells[:, None]], 1).astype(np.int64)
        self.heading = np.asarray(sc.action_heading[self.moves], np.int64)
        #: a search's work buffer, shared by the callers of one thread (``greedy``'s per-step searches)
        self.queue = np.empty(self.HW, np.int64)

    @cached_property
    def next_rows(self) -> list[list[int]]:
        """:attr:`next` as Python lists (for per-step loops in Python, where a list item is cheaper)."""
        return self.next.tolist()  # type: ignore[no-any-return]

    def distances(self, sources: np.ndarray) -> np.ndarray:
        """(HW,) steps from the nearest of ``sources`` with the scenario's moves (-1: unreachable)."""
        dist = np.empty(self.HW, np.int64)
        _kernels().bfs_sources(self.next, np.ones(self.HW, np.bool_), np.unique(np.asarray(sources, np.int64)),
                               dist, np.empty(self.HW, np.int64), np.empty(0, np.int64))
        return dist

    def bfs(self, src: int, allowed: np.ndarray, queue: np.ndarray | None = None) -> np.ndarray:
        """(HW,) steps from ``src`` over cells where ``allowed`` (-1: not reached; all -1 when ``src`` is not
        allowed). ``queue``: an (HW,) int64 work buffer to reuse."""
        dist = np.empty(self.HW, np.int64)
        _kernels().bfs_from(self.nbr, allowed, int(src), dist, np.empty(self.HW, np.int64) if queue is None else queue)
        return dist

    def first_moves(self, source: int, allowed: np.ndarray, queue: np.ndarray | None = None) -> tuple[
            np.ndarray, np.ndarray]:
        """Distances and first moves from ``source`` over cells where ``allowed`` (flat bool): ``dist`` (HW,)
        (-1 unreachable) and ``first`` (HW,), the action to take at ``source`` to follow a shortest path to
        each cell (-1 for the source and unreachable cells); FIFO order, moves in action order."""
        dist = np.empty(self.HW, np.int64)
        first = np.empty(self.HW, np.int64)
        _kernels().bfs_first(self.next, self.move_ids, int(source), np.ascontiguousarray(allowed, np.bool_), dist,
                             first, np.empty(self.HW, np.int64) if queue is None else queue)
        return dist, first

    def node_tables(self, free: np.ndarray, passable: np.ndarray, dests: np.ndarray, sentinel: int,
                    dist_out: np.ndarray, hop_out: np.ndarray) -> None:
        """For each of ``dests``: steps from every cell to it (outside no-fly zones where ``free`` gets there,
        else through ``passable``; ``sentinel``: unreachable) and the move index of a first step on a shortest
        path (``M``: none), into ``dist_out`` and ``hop_out`` (dests, HW)."""
        _kernels().node_tables(self.nbr, free, passable, np.asarray(dests, np.int64), sentinel, dist_out, hop_out)

    def actions(self, walk: np.ndarray, start: int) -> np.ndarray:
        """The actions that fly ``walk`` (a path of neighbouring cells) from ``start``."""
        cells = np.concatenate([[start], walk]).astype(np.int64)
        hit = self.nbr[cells[:-1]] == cells[1:, None]  # (len, M): the move that reaches the next cell
        if not hit.any(1).all():
            raise AssertionError("walk has a step between cells that are not neighbours")
        return self.move_ids[hit.argmax(1)]


def adjacency(sc: Any, allowed: np.ndarray) -> Any:
    """The moves of scenario ``sc`` between cells where ``allowed`` as a sparse (HW, HW) adjacency matrix
    (scipy)."""
    from scipy.sparse import csr_matrix

    g: MoveGraph = sc.graph
    cells = np.arange(g.HW)
    src, dst = [], []
    for m in range(len(g.moves)):
        n = g.next[:, m]
        ok = (n != cells) & allowed & allowed[n]
        src.append(cells[ok])
        dst.append(n[ok])
    s, d = np.concatenate(src), np.concatenate(dst)
    return csr_matrix((np.ones(len(s)), (s, d)), shape=(g.HW, g.HW))


def all_pairs(sc: Any, allowed: np.ndarray, unreachable: int = -1) -> np.ndarray:
    """(HW, HW) int64 steps between every two cells of scenario ``sc`` through ``allowed`` cells (scipy's
    Dijkstra on :func:`adjacency`; ``unreachable`` where there is no path). Quadratic memory: for small maps
    and tests (the tour planners keep tables towards their nodes only)."""
    from scipy.sparse.csgraph import shortest_path as csgraph_shortest_path

    d = csgraph_shortest_path(adjacency(sc, allowed), method="D", directed=True, unweighted=True)
    return np.where(np.isfinite(d), d, unreachable).astype(np.int64)


def label(g: MoveGraph, seeds: Any, allowed: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(HW,) index of the nearest of ``seeds`` and (HW,) steps to it through ``allowed`` cells (default:
    passable), -1 where none is reached."""
    lab = np.empty(g.HW, np.int64)
    dist = np.empty(g.HW, np.int64)
    _kernels().bfs_sources(g.nbr, g.passable if allowed is None else allowed,
                           np.atleast_1d(np.asarray(seeds, np.int64)), dist, np.empty(g.HW, np.int64), lab)
    return lab, dist


def shortest_path(g: MoveGraph, a: int, b: int, allowed: np.ndarray) -> list[int] | None:
    """Cells of a shortest path from ``a`` to ``b`` through ``allowed`` cells, ``a`` excluded (None: none)."""
    allowed = allowed.copy()
    allowed[a] = True
    _, d = label(g, b, allowed)
    if d[a] < 0:
        return None
    path, c = [], a
    while d[c] > 0:
        c = int(next(n for n in g.nbr[c] if n >= 0 and allowed[n] and d[n] == d[c] - 1))
        path.append(c)
    return path


def reachable(nbrs: np.ndarray, allowed: np.ndarray, sources: np.ndarray) -> np.ndarray:
    """(HW,) bool: the cells reached from ``sources`` (whatever they hold) through ``allowed`` cells over the
    neighbour table ``nbrs`` (-1 padded)."""
    HW = len(allowed)
    dist = np.empty(HW, np.int64)
    _kernels().bfs_sources(np.ascontiguousarray(nbrs, np.int64), np.ascontiguousarray(allowed, np.bool_),
                           np.asarray(sources, np.int64), dist, np.empty(HW, np.int64), np.empty(0, np.int64))
    return dist >= 0


# --------------------------------------------------------------------------------------------------
# The frontier channel
# --------------------------------------------------------------------------------------------------


def _relax(d: np.ndarray, nbrs: np.ndarray, through: np.ndarray, cap: int) -> np.ndarray:
    """Bellman relaxation over all copies at once, one sweep per distance: the readable reference of the
    compiled breadth-first searches (``through``: the cells distances run through, (HW,) or (B, HW))."""
    B, HW = d.shape
    nb = np.where(nbrs >= 0, nbrs, HW)
    pad = np.full((B, 1), cap, np.int64)
    for _ in range(cap):
        nd = np.minimum(d, np.concatenate([d, pad], 1)[:, nb].min(2) + 1)
        nd = np.where(through, np.minimum(nd, cap), cap)
        if np.array_equal(nd, d):
            break
        d = nd
    return d


def frontier_distance(covered: np.ndarray, coverable: np.ndarray, cells: np.ndarray, nbrs: np.ndarray, cap: int,
                      compiled: bool = True) -> np.ndarray:
    """(B, HW) uint8: every cell's distance in moves, through ``cells`` over ``nbrs`` (the neighbours among
    them, -1 padded), to the nearest uncovered coverable cell of its copy, capped at ``cap``. ``covered``:
    (B, HW + 1) (a sentinel column last). ``compiled``: the numba search, else the numpy reference."""
    B, HW = covered.shape[0], len(coverable)
    out = np.empty((B, HW), np.uint8)
    if compiled:
        _kernels().frontier_kernel(covered, coverable, nbrs, cap, out)
        return out
    d = np.where(coverable & ~covered[:, :HW], 0, cap).astype(np.int64)
    out[:] = _relax(d, nbrs, cells, cap)
    return out


def belief_frontier_distance(covered: np.ndarray, belief: np.ndarray, nbrs: np.ndarray, cap: int, nfz_ok: bool,
                             unknown: int, compiled: bool = True) -> np.ndarray:
    """:func:`frontier_distance` on the belief (codes: free 0, no-fly 1, obstacle 2, ``unknown``): distances
    through cells not known to be blocked (free or unknown; no-fly too with ``nfz_ok``) to the nearest cell
    that may still need covering (an uncovered free cell, or an unknown one); ``nbrs``: in-map neighbours."""
    B, HW = belief.shape
    out = np.empty((B, HW), np.uint8)
    if compiled:
        _kernels().belief_frontier_kernel(covered, belief, nbrs, cap, nfz_ok, out)
        return out
    through = (belief == 0) | (belief == unknown) | ((belief == 1) & nfz_ok)
    src = ((belief == 0) & ~covered[:, :HW]) | (belief == unknown)
    out[:] = _relax(np.where(src, 0, cap).astype(np.int64), nbrs, through, cap)
    return out


# --------------------------------------------------------------------------------------------------
# Several UAVs on the graph
# --------------------------------------------------------------------------------------------------


def safe_move(u: int, n: int, pos: Sequence[int] | np.ndarray, nxt: Sequence[int] | np.ndarray, undecided: Any) -> bool:
    """May UAV ``u`` step into cell ``n``? Not into a cell a committed UAV (``nxt[v] >= 0``) will occupy, not
    as a swap with a committed UAV, not onto a UAV still ``undecided`` (it might stay): the simulator's
    conflict rule (same cell, or a swap) turned into the rule moves are committed by, one UAV at a time.
    Only the UAVs whose next cell or cell is ``n`` are looked at (found by C-level search), so a call costs
    about O(U) machine work, not O(U) Python steps (O(U^2) with a list ``undecided``): 100 UAVs stay cheap."""
    if n < 0:  # no cell: nobody is there or going there
        return True
    if any(v != u for v in _indices(nxt, n)):
        return False
    for v in _indices(pos, n):
        if v == u:
            continue
        if nxt[v] >= 0:
            if nxt[v] == pos[u]:  # a swap
                return False
        elif v in undecided:
            return False
    return True


def _indices(seq: Sequence[int] | np.ndarray, x: int) -> list[int]:
    """The positions of ``x`` in ``seq`` (a list, tuple or 1-D array)."""
    if isinstance(seq, np.ndarray):
        return np.flatnonzero(seq == x).tolist()  # type: ignore[no-any-return]
    out, i = [], -1
    try:
        while True:
            i = seq.index(x, i + 1)
            out.append(i)
    except ValueError:
        return out
