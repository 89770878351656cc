"""The compiled searches of :mod:`envs.graph` (numba): breadth-first searches over a move table and the
frontier distances of the observation. Only :mod:`envs.graph` calls them (it imports this module lazily, so
``import envs`` does not load numba)."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def bfs_sources(nbr, allowed, seeds, dist, queue, label):  # pragma: no cover - compiled
    """Breadth-first steps from the nearest of ``seeds`` over cells where ``allowed`` (the seeds count as
    reached whatever they hold; -1: not reached), and, unless ``label`` is empty, ``label[c]`` = the index
    of that seed (ties: the first to reach it)."""
    dist[:] = -1
    with_label = len(label) > 0
    if with_label:
        label[:] = -1
    tail = 0
    for i in range(len(seeds)):
        s = seeds[i]
        if dist[s] < 0:
            dist[s] = 0
            if with_label:
                label[s] = i
            queue[tail] = s
            tail += 1
    head = 0
    M = nbr.shape[1]
    while head < tail:
        c = queue[head]
        head += 1
        for m in range(M):
            n = nbr[c, m]
            if n >= 0 and allowed[n] and dist[n] < 0:
                dist[n] = dist[c] + 1
                if with_label:
                    label[n] = label[c]
                queue[tail] = n
                tail += 1


@njit(cache=True, nogil=True)
def bfs_from(nbr, allowed, src, dist, queue):  # pragma: no cover - compiled
    """Breadth-first distances from ``src`` over cells where ``allowed`` (-1: not reached; all -1 when
    ``src`` itself is not allowed)."""
    if not allowed[src]:
        dist[:] = -1
        return
    bfs_sources(nbr, allowed, np.full(1, src, np.int64), dist, queue, np.empty(0, np.int64))


@njit(cache=True, nogil=True)
def bfs_first(nxt, move_ids, source, allowed, dist, first, queue):  # pragma: no cover - compiled
    """The loop of :meth:`envs.graph.MoveGraph.first_moves`: FIFO order, moves in action order, so the same
    first moves as ever."""
    dist[:] = -1
    first[:] = -1
    dist[source] = 0
    queue[0] = source
    head, tail = 0, 1
    M = nxt.shape[1]
    while head < tail:
        c = queue[head]
        head += 1
        dc = dist[c] + 1
        fc = first[c]
        for k in range(M):
            n = nxt[c, k]
            if dist[n] < 0 and allowed[n]:
                dist[n] = dc
                first[n] = move_ids[k] if fc < 0 else fc
                queue[tail] = n
                tail += 1


@njit(cache=True, nogil=True)
def node_tables(nbr, free, passable, dests, sentinel, dist_out, hop_out):  # pragma: no cover - compiled
    """For each destination ``dests[j]``: ``dist_out[j, c]`` = steps from cell ``c`` to it (outside no-fly
    zones when ``c`` can get there that way, else through them; ``sentinel``: unreachable) and
    ``hop_out[j, c]`` = the first move (index into the move columns of ``nbr``, in action order) that keeps
    to a shortest path of the graph used, ``M`` when ``c`` is the destination or cannot reach it. The move
    graph is symmetric, so a search from the destination gives the distances to it."""
    HW, M = nbr.shape
    df = np.empty(HW, np.int64)
    da = np.empty(HW, np.int64)
    queue = np.empty(HW, np.int64)
    for j in range(len(dests)):
        e = dests[j]
        bfs_from(nbr, free, e, df, queue)
        bfs_from(nbr, passable, e, da, queue)
        for c in range(HW):
            if c == e:  # zero to itself, even on an obstacle (as the all-pairs table had it)
                dist_out[j, c] = 0
                hop_out[j, c] = M
                continue
            use_free = df[c] >= 0
            d = df[c] if use_free else da[c]
            if d < 0:
                dist_out[j, c] = sentinel
                hop_out[j, c] = M
                continue
            dist_out[j, c] = d
            h = M
            for m in range(M):
                n = nbr[c, m]
                if n < 0:
                    continue
                if use_free:
                    if free[n] and df[n] == d - 1:
                        h = m
                        break
                elif da[n] == d - 1:
                    h = m
                    break
            hop_out[j, c] = h


@njit(cache=True, nogil=True)
def frontier_kernel(covered, coverable, nbrs, cap, out):  # pragma: no cover - compiled
    """Multi-source BFS per copy: ``out[b, c]`` = moves from ``c`` to the nearest uncovered coverable cell
    through coverable cells (``nbrs[c]``: the coverable neighbours, -1 padded), capped at ``cap``."""
    B = covered.shape[0]
    HW = coverable.shape[0]
    M = nbrs.shape[1]
    q = np.empty(HW, np.int64)
    for b in range(B):
        head = 0
        tail = 0
        for c in range(HW):
            if coverable[c] and not covered[b, c]:
                out[b, c] = 0
                q[tail] = c
                tail += 1
            else:
                out[b, c] = cap
        while head < tail:
            c = q[head]
            head += 1
            d = out[b, c] + 1
            if d >= cap:
                continue
            for m in range(M):
                n = nbrs[c, m]
                if n >= 0 and out[b, n] > d:
                    out[b, n] = d
                    q[tail] = n
                    tail += 1


@njit(cache=True, nogil=True)
def belief_frontier_kernel(covered, belief, nbrs, cap, nfz_ok, out):  # pragma: no cover - compiled
    """:func:`frontier_kernel` on the belief: sources are uncovered free cells and unknown cells (code 3),
    the distances run through free and unknown cells (and no-fly ones, code 1, with ``nfz_ok``);
    ``nbrs[c]``: the in-map cells one move away, -1 padded."""
    B = belief.shape[0]
    HW = belief.shape[1]
    M = nbrs.shape[1]
    q = np.empty(HW, np.int64)
    for b in range(B):
        head = 0
        tail = 0
        for c in range(HW):
            v = belief[b, c]
            if v == 3 or (v == 0 and not covered[b, c]):
                out[b, c] = 0
                q[tail] = c
                tail += 1
            else:
                out[b, c] = cap
        while head < tail:
            c = q[head]
            head += 1
            d = out[b, c] + 1
            if d >= cap:
                continue
            for m in range(M):
                n = nbrs[c, m]
                if n < 0 or out[b, n] <= d:
                    continue
                v = belief[b, n]
                if v == 0 or v == 3 or (nfz_ok and v == 1):
                    out[b, n] = d
                    q[tail] = n
                    tail += 1
