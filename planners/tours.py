"""Tours: the encoding, decoding, objectives and collision-free timing shared by ``ga``, ``moead`` and ``darp``.

A plan is an ordered list of *target cells* per UAV (every coverable cell not seen from the starts is the
target of exactly one UAV), flown leg by leg along shortest paths. The evolutionary planners encode it as
one permutation of ``N + U - 1`` integers: ``0..N-1`` are targets, ``N..N+U-2`` are separators, and the
``k``-th run between separators is UAV ``k``'s tour (the classic multiple-TSP encoding). Every genome
covers every cell, so coverage can only be lost to the step limit ``i_max``.

==================  ==========================================================================================
:class:`TourModel`  distances and next hops towards targets and starts (avoiding no-fly zones where possible)
``evaluate``        objectives of a whole population at once (numpy, no Python loop over individuals)
``decode``          a genome -> per-UAV target orders
:func:`schedule`    per-UAV orders -> an (U, T) action array, collision-free under the simulator's rules
``seed_genomes``    constructive tours (earliest-UAV nearest-neighbour) to start a population from
operators           inversion, relocation, swap, order crossover; each takes an explicit numpy Generator
==================  ==========================================================================================

Objectives per genome (all minimised; legs are shortest-path lengths, so they ignore waits for other UAVs):

* ``uncovered``: targets reached after ``i_max`` (lost coverage), 0 for any plan that fits;
* ``makespan``: the longest UAV tour, in steps (mission time);
* ``energy``: moves x move energy + turns x turn energy (a turn counted on every heading change between
  one-step legs and once per longer leg), summed over UAVs;
* ``conflicts``: UAV-UAV conflicts (same cell or swap at one step) when the tours are flown as planned,
  with a finished UAV staying on its last cell; this is what :func:`schedule` must then resolve by waits.

:func:`schedule` flies the orders step by step with the simulator's rules: each UAV heads for the next
target of its tour not covered yet (targets seen on the way are skipped), preferring shortest-path moves
that keep its heading. Moves are committed in rounds by a fixed priority (the longest tour first): a move
is taken only into a cell no committed UAV will occupy, that no undecided UAV stands on, and never as a
swap. A UAV that cannot move waits: a declared hold (``WAIT``: a hover with 5 actions), else a sideways
step, else a hold against a wall or the border (``WAIT``: the simulator counts a wait, not a collision),
else a step back; a UAV that a
higher-priority one wants to pass steps aside first. So the flown plan has no UAV collisions unless a UAV
is boxed in on every side (then one is counted). A UAV whose tour is done lands (``IDLE`` for the rest of
the episode, never before), and others route around it.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit
from scipy.sparse import csr_matrix

from envs.sim import IDLE, WAIT, Scenario

BIG = 10**6  #: distance of an unreachable pair
#: the most bytes the distance and next-hop tables of one :class:`TourModel` may take (3 bytes per
#: node x cell, after grouping targets into blocks): beyond it the tour planners refuse the task with one
#: line (no map of up to 256 x 256 needs that)
MAX_TABLE_BYTES = 2 * 2**30
#: past this many bytes of per-cell node tables the targets are grouped into blocks (planners/blocks.py):
#: maps up to about 128 x 128 keep one target per cell, larger ones plan on blocks of k x k cells
BLOCK_TABLE_BYTES = 768 * 2**20


# =========================================================================================================
# The model: distances, next hops, targets
# =========================================================================================================
def _graph(sc: Scenario, allowed: np.ndarray) -> csr_matrix:
    """The move graph over cells where ``allowed`` (flat bool), as a sparse adjacency matrix."""
    src, dst = [], []
    cells = np.arange(sc.HW)
    for a in range(sc.n_actions):
        if not sc.action_moves[a]:
            continue
        n = sc.next_cell[:, a]
        ok = (n != cells) & allowed & allowed[n]
        src.append(cells[ok])
        dst.append(n[ok])
    s, d = np.concatenate(src), np.concatenate(dst)
    return csr_matrix((np.ones(len(s)), (s, d)), shape=(sc.HW, sc.HW))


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
def _bfs(nbr, allowed, src, dist, queue):  # pragma: no cover - compiled
    """Breadth-first distances from ``src`` over cells where ``allowed`` (-1: not reached; all -1 when
    ``src`` itself is not allowed)."""
    if not allowed[src]:
        dist[:] = -1
        return
    bfs_sources(nbr, allowed, np.full(1, src, np.int64), dist, queue, np.empty(0, np.int64))


@njit(cache=True, nogil=True)
def _node_tables(nbr, free, passable, dests, sentinel, dist_out, hop_out):  # pragma: no cover - compiled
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
        _bfs(nbr, free, e, df, queue)
        _bfs(nbr, passable, e, da, queue)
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
def _evaluate_kernel(G, N, node_cell, F, sentinel, big, i_max, starts, node_of, step_flat, H_flat, M1, HW,
                     do_conflicts, lengths, uncovered, turns, confl):  # pragma: no cover - compiled
    """:meth:`TourModel.evaluate` genome by genome: leg lengths from the node tables, per-UAV lengths,
    targets reached after ``i_max``, turns, and (``do_conflicts``) the conflicts of the tours flown
    without waiting, over ``T`` = the population's longest tour + 1 steps as the vectorised version."""
    P, L = G.shape
    U = lengths.shape[1]
    legs = np.empty((P, L), np.int64)
    into = np.empty((P, L), np.bool_)
    seq = np.empty((P, L + 1), np.int64)
    T = 1
    for p in range(P):
        seq[p, 0] = N
        k = 0
        for i in range(L):
            g = G[p, i]
            if g >= N:
                k += 1
                seq[p, i + 1] = N + k
            else:
                seq[p, i + 1] = g
        u = 0
        t = 0
        n_turn = 0
        prev_one = False
        prev_step = 0
        for i in range(L):
            a, b = seq[p, i], seq[p, i + 1]
            if b >= N:  # into the next UAV's start: a zero leg, the clock restarts
                legs[p, i] = 0
                into[p, i] = True
                u += 1
                t = 0
                prev_one = False
                continue
            d = np.int64(F[b, node_cell[a]])
            if d == sentinel:
                d = big
            legs[p, i] = d
            into[p, i] = False
            lengths[p, u] += d
            t += d
            if t > i_max:
                uncovered[p] += 1
            step = node_cell[b] - node_cell[a]
            if d == 1:
                if prev_one and step != prev_step:
                    n_turn += 1
                prev_one = True
                prev_step = step
            else:
                prev_one = False
                if d > 1:
                    n_turn += 1
        turns[p] = n_turn
        for v in range(U):
            if lengths[p, v] + 1 > T:
                T = lengths[p, v] + 1
    if not do_conflicts:
        return
    pos = np.empty((U, T), np.int64)
    for p in range(P):
        # each UAV's cells over time: its start, the legs walked by next hops, then its last cell
        u = 0
        pos[0, 0] = starts[0]
        t = 0
        last = starts[0]
        for i in range(L + 1):
            if i == L or into[p, i]:  # UAV u ends here: it stays on its last cell
                for s in range(t + 1, T):
                    pos[u, s] = last
                if i == L:
                    break
                u += 1
                pos[u, 0] = starts[u]
                t = 0
                last = starts[u]
                continue
            d = legs[p, i]
            if d == 0:
                continue
            cur = node_cell[seq[p, i]]
            jd = node_of[node_cell[seq[p, i + 1]]]
            for s in range(d):
                cur = step_flat[cur * M1 + H_flat[jd * HW + cur]]
                pos[u, t + 1 + s] = cur
            t += d
            last = cur
        c = 0
        for v in range(U):
            for w in range(v + 1, U):
                for s in range(1, T):
                    if pos[v, s] == pos[w, s] or (pos[v, s] == pos[w, s - 1] and pos[w, s] == pos[v, s - 1]):
                        c += 1
        confl[p] = c


@njit(cache=True, nogil=True)
def _normalise_kernel(genome, N, starts, targets, target_of, node_of, step_flat, H_flat, M1, HW,
                      out):  # pragma: no cover - compiled
    """:meth:`TourModel.normalise` into ``out``; returns the genome's length."""
    taken = np.zeros(N, np.bool_)
    u = 0
    n = 0
    cur = starts[0]
    for i in range(len(genome)):
        g = genome[i]
        if g >= N:
            u += 1
            out[n] = N + u - 1
            n += 1
            cur = starts[u]
            continue
        if taken[g]:
            continue
        end = targets[g]
        jd = node_of[end]
        while cur != end:
            cur = step_flat[cur * M1 + H_flat[jd * HW + cur]]
            k = target_of[cur]
            if k >= 0 and not taken[k]:
                taken[k] = True
                out[n] = k
                n += 1
    return n


@njit(cache=True, nogil=True)
def _nn_step(F, cur, targets, free, noise, jitter, use_noise, sentinel, big, c, node_of, step_flat, H_flat, M1, HW,
             target_of, taken):  # pragma: no cover - compiled
    """One step of the nearest-neighbour construction: the free target nearest node ``cur`` (distance +
    ``jitter`` x ``noise``, first of equals), the leg's length, and the walk from cell ``c`` to it, the free
    targets passed marked taken in ``taken`` (their count returned)."""
    N = len(targets)
    best = np.inf
    j = 0
    for t in range(N):
        if free[t]:
            d = np.float64(F[cur, targets[t]])
            if d == sentinel:
                d = np.float64(big)
            if use_noise:
                d = d + jitter * noise[t]
        else:
            d = np.float64(big)
        if d < best:
            best = d
            j = t
    end = targets[j]
    leg = np.int64(F[j, c])
    if leg == sentinel:
        leg = big
    jd = node_of[end]
    n = 0
    while c != end:
        c = step_flat[c * M1 + H_flat[jd * HW + c]]
        k = target_of[c]
        if k >= 0 and free[k]:
            free[k] = False
            taken[n] = k
            n += 1
    return j, leg, n


def _bfs_big(nbr: np.ndarray, allowed: np.ndarray, src: int, queue: np.ndarray) -> np.ndarray:
    """(HW,) int64 steps from ``src`` over cells where ``allowed`` (BIG: not reached; 0 at ``src`` even when
    it is not allowed, as a shortest-path search from it reads)."""
    dist = np.empty(len(allowed), np.int64)
    _bfs(nbr, allowed, src, dist, queue)
    dist[dist < 0] = BIG
    dist[src] = 0
    return dist


def table_dtype(sc: Scenario) -> Any:
    """The distance type of the node tables: uint16 while no shortest path can reach its sentinel (65535)."""
    return np.uint16 if int(np.count_nonzero(~sc.obstacle)) < np.iinfo(np.uint16).max else np.uint32


def node_bytes(sc: Scenario, n_targets: int) -> int:
    """Bytes of the distance and next-hop tables of ``n_targets`` targets and the starts."""
    return (n_targets + sc.U) * sc.HW * (np.dtype(table_dtype(sc)).itemsize + 1)


def table_bytes(sc: Scenario) -> int:
    """Bytes of the distance and next-hop tables of a :class:`TourModel` on this scenario (at most: every
    coverable cell a target; in blocks where those would pass :data:`BLOCK_TABLE_BYTES`)."""
    n = sc.n_coverable
    if node_bytes(sc, n) > BLOCK_TABLE_BYTES:
        from planners.blocks import block_count

        n = block_count(sc, np.flatnonzero(sc.coverable))
    return node_bytes(sc, n)


def check_size(sc: Scenario, planner: str) -> None:
    """Refuse (``ValueError``, one line) a scenario whose tour tables would pass :data:`MAX_TABLE_BYTES`."""
    need = table_bytes(sc)
    if need > MAX_TABLE_BYTES:
        raise ValueError(f"planner {planner!r}: {sc.H}x{sc.W} map with {sc.n_coverable:,} coverable cells needs "
                         f"{need / 2**30:.1f} GiB of distance tables, more than the {MAX_TABLE_BYTES / 2**30:.0f} GiB "
                         "the tour planners take (crop the map: uavbench maps import --crop)")


class _DistView:
    """``model.D[a, b]``: step distances from cells ``a`` to cells ``b`` (see :meth:`TourModel.dist`)."""

    def __init__(self, model: TourModel):
        self.model = model

    def __getitem__(self, key: tuple[Any, Any]) -> Any:
        a, b = key
        return self.model.dist(a, b)


class _HopView:
    """``model.hop[c, e]``: the next cell from ``c`` towards node cell ``e`` (see :meth:`TourModel.next_hop`)."""

    def __init__(self, model: TourModel):
        self.model = model

    def __getitem__(self, key: tuple[int, int]) -> int:
        return self.model.next_hop(int(key[0]), int(key[1]))


class _NoiseRows:
    """Rows of ``rng.random(shape)`` drawn only when read: the same numbers (PCG64 jumps ahead with
    ``advance``), and ``rng`` left as if the whole array had been drawn, so plans stay those of the dense
    array without holding it. Another bit generator draws the whole array."""

    def __init__(self, rng: np.random.Generator, shape: tuple[int, int]):
        self.n_cols = int(shape[1])
        bg = rng.bit_generator
        self.full: np.ndarray | None = None
        if not isinstance(bg, np.random.PCG64):
            self.full = rng.random(shape)
            return
        self.state0 = bg.state
        after = np.random.PCG64()
        after.state = self.state0
        after.advance(int(shape[0]) * self.n_cols)
        st = after.state
        # advance() drops the buffered 32-bit half-draw; drawing doubles keeps it: restore it
        st["has_uint32"], st["uinteger"] = self.state0["has_uint32"], self.state0["uinteger"]
        bg.state = st

    def row(self, i: int) -> np.ndarray:
        if self.full is not None:
            return self.full[i]
        if not hasattr(self, "_gen"):  # one generator, re-positioned per row (a new PCG64 seeds from the OS)
            self._bg = np.random.PCG64(0)
            self._gen = np.random.Generator(self._bg)
        self._bg.state = self.state0
        self._bg.advance(i * self.n_cols)
        return self._gen.random(self.n_cols)


class TourModel:
    """Everything the tour planners need for one scenario and one start configuration.

    Distances and next hops are kept only towards the *nodes* (targets and starts), as ``(nodes, HW)``
    tables of 2 + 1 bytes a pair, filled by one compiled breadth-first search per node (the move graph is
    symmetric): no ``(HW, HW)`` all-pairs table. A distance to any other cell is searched when asked and
    cached (:meth:`dist_to`).

    :param sc: the scenario
    :param starts: (U,) flat start cells
    """

    def __init__(self, sc: Scenario, starts: np.ndarray):
        self.sc = sc
        self.U = sc.U
        self.starts = np.asarray(starts, np.int64)
        HW = sc.HW
        moves = [a for a in range(sc.n_actions) if sc.action_moves[a]]
        self.moves = moves
        cells = np.arange(HW)
        nxt = sc.next_cell[:, moves]
        passable = ~sc.obstacle
        #: the move graph: the cell each move reaches (-1: blocked, or from an obstacle)
        self._nbr = np.where((nxt != cells[:, None]) & passable[:, None], nxt, -1).astype(np.int64)
        #: next cell by move index, the last column staying put (hop index M)
        self._step = np.concatenate([nxt, cells[:, None]], 1).astype(np.int64)
        # shortest paths avoid no-fly zones where possible (the starts count as outside them)
        self._free = passable & ~sc.nfz
        self._free[self.starts] = True
        self._passable = passable
        # targets: coverable cells not seen from the starts
        seen = np.zeros(HW + 1, bool)
        seen[sc.footprint[self.starts].ravel()] = True
        self.targets = np.flatnonzero(sc.coverable & ~seen[:HW])
        #: None, or the targets grouped into blocks (a map whose per-cell tables would pass
        #: :data:`BLOCK_TABLE_BYTES`): then the targets are the blocks' centre cells (planners/blocks.py)
        self.blocks: Any = None
        if node_bytes(sc, len(self.targets)) > BLOCK_TABLE_BYTES:
            from planners.blocks import Blocks

            self.blocks = Blocks.build(sc, self.targets, self.starts)
            self.targets = self.blocks.reps
        self.N = len(self.targets)
        self.target_of = np.full(HW, -1, np.int64)  # cell -> target index (-1: not a target)
        self.target_of[self.targets] = np.arange(self.N)
        nb = np.stack([sc.next_cell[self.targets, a] for a in moves], 1)  # (N, n_moves) neighbour cells
        self.nbr = np.where(nb != self.targets[:, None], self.target_of[nb], -1)  # neighbour targets or -1
        if self.blocks is not None:  # neighbours of a block: the blocks one block side away
            self.nbr = self.blocks.neighbours(moves)
        self.L = self.N + self.U - 1  #: genome length
        # node space: targets 0..N-1, then the starts N..N+U-1
        self.node_cell = np.concatenate([self.targets, self.starts])
        self.node_of = np.full(HW, -1, np.int64)  # cell -> node index (-1: not a node)
        self.node_of[self.node_cell] = np.arange(len(self.node_cell))
        self._dtype = table_dtype(sc)
        self._sentinel = int(np.iinfo(self._dtype).max)
        #: (nodes, HW): steps from each cell to each node; (nodes, HW) uint8: the move index towards it
        self.F, self.H = self._tables(self.node_cell)
        self._H_flat = self.H.reshape(-1)
        self._step_flat = self._step.reshape(-1)
        self._fields: dict[int, np.ndarray] = {}
        self.D = _DistView(self)  #: ``D[a, b]``: distances between cells (compatible indexing)
        self.hop = _HopView(self)  #: ``hop[c, e]``: next cell towards node cell ``e``
        e = sc.config.energy
        self.move_energy = float(e.move)
        self.turn_energy = float(e.turn90)
        self.i_max = sc.i_max
        self.lower_bound = sc.lower_bound(self.starts)

    def _tables(self, dests: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        F = np.empty((len(dests), self.sc.HW), self._dtype)
        H = np.empty((len(dests), self.sc.HW), np.uint8)
        _node_tables(self._nbr, self._free, self._passable, np.asarray(dests, np.int64), self._sentinel, F, H)
        return F, H

    def _big(self, d: np.ndarray) -> np.ndarray:
        """int64 distances with the table's sentinel read as :data:`BIG`."""
        d = np.array(d, np.int64)
        d[d == self._sentinel] = BIG
        return d

    # ---- distances and next hops ----------------------------------------------------------------
    def dist_to(self, b: int) -> np.ndarray:
        """(HW,) int64 steps from every cell to cell ``b`` (BIG: unreachable); searched and cached when
        ``b`` is not a node."""
        j = int(self.node_of[b])
        if j >= 0:
            return self._big(self.F[j])
        if b not in self._fields:
            self._fields[b] = self._big(self._tables(np.array([b]))[0][0])
        return self._fields[b]

    def dist(self, a: Any, b: Any) -> Any:
        """Steps from cells ``a`` to cells ``b`` (broadcast; an int for two ints), the distance of the old
        all-pairs table: outside no-fly zones where possible, BIG where unreachable."""
        a_arr, b_arr = np.broadcast_arrays(np.asarray(a, np.int64), np.asarray(b, np.int64))
        shape = a_arr.shape
        a_arr, b_arr = a_arr.ravel(), b_arr.ravel()
        jb, ja = self.node_of[b_arr], self.node_of[a_arr]
        out = np.empty(len(a_arr), np.int64)
        m = jb >= 0
        out[m] = self.F[jb[m], a_arr[m]]
        m2 = ~m & (ja >= 0)  # symmetric: from a node's table
        out[m2] = self.F[ja[m2], b_arr[m2]]
        out[(m | m2) & (out == self._sentinel)] = BIG
        for i in np.flatnonzero(~m & ~m2):
            out[i] = self.dist_to(int(b_arr[i]))[a_arr[i]]
        return int(out[0]) if not shape else out.reshape(shape)

    def next_hop(self, c: int, e: int) -> int:
        """The next cell from ``c`` on a shortest path to node cell ``e`` (``c`` itself at ``e``)."""
        return int(self._step[c, self.H[self.node_of[e], c]])

    def node_dist(self, i: Any, j: Any) -> np.ndarray:
        """int64 steps from node(s) ``i`` to node(s) ``j`` (broadcast)."""
        return self._big(self.F[j, self.node_cell[i]])

    # ---- genome <-> orders ----------------------------------------------------------------------
    def decode(self, genome: np.ndarray) -> list[list[int]]:
        """Per-UAV lists of target cells (flat indices) in visiting order."""
        orders: list[list[int]] = [[] for _ in range(self.U)]
        u = 0
        for g in np.asarray(genome):
            if g >= self.N:
                u += 1
            else:
                orders[u].append(int(self.targets[g]))
        return orders

    def encode(self, orders: list[list[int]]) -> np.ndarray:
        """The genome of per-UAV target orders (inverse of :meth:`decode`)."""
        index = {int(c): i for i, c in enumerate(self.targets)}
        out: list[int] = []
        for u, order in enumerate(orders):
            if u:
                out.append(self.N + u - 1)
            out += [index[int(c)] for c in order]
        g = np.asarray(out, np.int64)
        if len(g) != self.L or len(np.unique(g)) != self.L:
            raise ValueError("orders must list every target exactly once")
        return g

    def normalise(self, genome: np.ndarray) -> np.ndarray:
        """The genome with each UAV's targets in the order its shortest-path legs first pass over them
        (a target crossed on the way to another is taken then): never longer, often shorter."""
        g = np.ascontiguousarray(genome, np.int64)
        out = np.empty(len(g), np.int64)
        n = _normalise_kernel(g, self.N, self.starts, self.targets, self.target_of, self.node_of, self._step_flat,
                              self._H_flat, self._step.shape[1], self.sc.HW, out)
        return out[:n]

    # ---- batched objectives ---------------------------------------------------------------------
    def _legs(self, G: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """For a population (P, L): node sequence (P, L+1) with separators replaced by the next UAV's
        start, leg lengths (P, L) (0 into a start), UAV of each leg (P, L), and 'leg ends at a start'."""
        P = len(G)
        N = self.N
        sep = G >= N
        nodes = np.where(sep, N + np.cumsum(sep, 1), G)  # the k-th separator -> start node of UAV k
        seq = np.concatenate([np.full((P, 1), N, np.int64), nodes], 1)
        into_start = seq[:, 1:] >= N
        legs = np.where(into_start, 0, self.node_dist(seq[:, :-1], seq[:, 1:]))
        uav = np.cumsum(into_start, 1)
        return seq, legs, uav, into_start

    def evaluate(self, G: np.ndarray, conflicts: bool = True) -> dict[str, np.ndarray]:
        """Objectives of a population ``G`` (P, L) of genomes: ``uncovered``, ``makespan``, ``energy``,
        ``conflicts``, ``turns`` (P,) and ``lengths`` (P, U). One compiled loop over the genomes
        (:func:`_evaluate_kernel`); the same numbers as :meth:`evaluate_numpy`, its vectorised reference."""
        G = np.ascontiguousarray(G, np.int64)
        P, U = len(G), self.U
        lengths = np.zeros((P, U), np.int64)
        uncovered = np.zeros(P, np.int64)
        turns = np.zeros(P, np.int64)
        confl = np.zeros(P, np.int64)
        if P:
            _evaluate_kernel(G, self.N, self.node_cell, self.F, self._sentinel, BIG, int(self.i_max),
                             self.starts, self.node_of, self._step_flat, self._H_flat, self._step.shape[1],
                             self.sc.HW, bool(conflicts and U > 1), lengths, uncovered, turns, confl)
        energy = lengths.sum(1) * self.move_energy + turns * self.turn_energy
        return {"uncovered": uncovered, "makespan": lengths.max(1) if P else np.zeros(0, np.int64),
                "energy": energy.astype(np.float64), "lengths": lengths, "turns": turns, "conflicts": confl}

    def evaluate_numpy(self, G: np.ndarray, conflicts: bool = True) -> dict[str, np.ndarray]:
        """:meth:`evaluate` in vectorised numpy (the reference the compiled loop is tested against)."""
        G = np.asarray(G, np.int64)
        P, U = len(G), self.U
        seq, legs, uav, into_start = self._legs(G)
        rows = np.arange(P)[:, None]
        lengths = np.zeros((P, U), np.int64)
        np.add.at(lengths, (np.broadcast_to(rows, uav.shape), uav), legs)
        cs = np.cumsum(legs, 1)
        base = np.maximum.accumulate(np.where(into_start, cs, 0), 1)
        arrive = cs - base  # arrival time of each target at its UAV
        uncovered = ((arrive > self.i_max) & ~into_start).sum(1)
        # turns: heading change between consecutive one-step legs of a UAV; a longer leg counts one
        cell = self.node_cell[seq]
        step = cell[:, 1:] - cell[:, :-1]
        one = (legs == 1)
        same_uav = ~into_start[:, 1:] & ~into_start[:, :-1]
        turn_pair = one[:, 1:] & one[:, :-1] & same_uav & (step[:, 1:] != step[:, :-1])
        turns = turn_pair.sum(1) + ((legs > 1) & ~into_start).sum(1)
        energy = lengths.sum(1) * self.move_energy + turns * self.turn_energy
        out = {"uncovered": uncovered, "makespan": lengths.max(1), "energy": energy.astype(np.float64),
               "lengths": lengths, "turns": turns}
        out["conflicts"] = self._conflicts(seq, legs, uav, into_start, lengths) if conflicts else np.zeros(P, np.int64)
        return out

    def _conflicts(self, seq: np.ndarray, legs: np.ndarray, uav: np.ndarray, into_start: np.ndarray,
                   lengths: np.ndarray) -> np.ndarray:
        """UAV-UAV conflicts of the tours flown without waiting (vectorised time expansion)."""
        P, U = lengths.shape
        if U < 2:
            return np.zeros(P, np.int64)
        T = int(lengths.max()) + 1
        HW = self.sc.HW
        cs = np.cumsum(legs, 1)
        base = np.maximum.accumulate(np.where(into_start, cs, 0), 1)
        t0 = cs - base - legs  # departure time of each leg
        cell = self.node_cell[seq].astype(np.int32)
        # where each UAV ends: the cell of its last node (its start if it has no target)
        last_pos = np.full((P, U), -1, np.int64)
        L1 = seq.shape[1]
        nxt_is_start = np.concatenate([into_start, np.ones((P, 1), bool)], 1)  # node i is a UAV's last
        pi, li = np.nonzero(nxt_is_start)
        uv = np.concatenate([np.zeros((P, 1), np.int64), uav], 1)[pi, li]
        last_pos[pi, uv] = li
        del L1
        last = cell[np.arange(P)[:, None], last_pos]  # (P, U)
        tt = np.arange(T)
        pos = np.where(tt[None, None, :] > lengths[:, :, None], last[:, :, None], np.int32(-1)).astype(np.int32)
        pos[:, :, 0] = self.starts[None, :]
        pp, ll = np.nonzero(legs > 0)
        rem = legs[pp, ll]
        order = np.argsort(-rem, kind="stable")  # longest legs first: the active ones are a prefix
        pp, ll, rem = pp[order], ll[order], rem[order]
        cur = cell[pp, ll]
        dst = cell[pp, ll + 1]
        flat = (pp * U + uav[pp, ll]) * T + t0[pp, ll]
        counts = np.bincount(rem, minlength=int(rem.max(initial=0)) + 1)
        active = len(rem) - np.cumsum(counts)  # active[k] = legs longer than k
        jd = self.node_of[dst]  # legs end at targets: their next-hop rows
        M1 = self._step.shape[1]
        pos_flat = pos.reshape(-1)
        n = len(rem)
        k = 0
        while n > 0:
            cur = self._step_flat[cur[:n] * M1 + self._H_flat[jd[:n] * HW + cur[:n]]]
            flat = flat[:n] + 1
            pos_flat[flat] = cur
            k += 1
            n = int(active[k]) if k < len(active) else 0
        a, b = pos[:, :, None, :], pos[:, None, :, :]
        same = a[..., 1:] == b[..., 1:]
        swap = (a[..., 1:] == b[..., :-1]) & (b[..., 1:] == a[..., :-1])
        iu = np.triu(np.ones((U, U), bool), 1)
        return ((same | swap) & iu[None, :, :, None]).sum((1, 2, 3))

    # ---- construction ---------------------------------------------------------------------------
    def seed_genomes(self, rng: np.random.Generator, k: int, noise: float = 0.5) -> np.ndarray:
        """``k`` genomes built by the earliest-UAV nearest-neighbour rule: the UAV that is free first
        takes its nearest unassigned target (distances jittered by up to ``noise`` steps, 0 for the first
        genome, so ties are broken at random and the genomes differ)."""
        out = np.empty((k, self.L), np.int64)
        for i in range(k):
            jitter = 0.0 if i == 0 else noise * (1 + i / max(k - 1, 1))
            out[i] = self._nearest_neighbour(rng, jitter)
        return out

    def greedy_genome(self) -> np.ndarray:
        """The tours of a step-by-step greedy flight (as the ``greedy`` reference planner, without its
        collision handling): every step the (UAV, uncovered target) pairs are matched nearest first,
        each UAV takes one step towards its target, and each UAV's tour lists the targets in the order it
        covers them."""
        N, U = self.N, self.U
        HW = self.sc.HW
        covered = np.zeros(N, bool)
        pos = self.starts.copy()
        orders: list[list[int]] = [[] for _ in range(U)]
        big = BIG * 10
        for _ in range(self.i_max * 2):
            todo = np.flatnonzero(~covered)
            if len(todo) == 0:
                break
            M = np.ascontiguousarray(self._big(self.F[todo[:, None], pos[None, :]]).T)  # (U, n) UAV -> target
            goal = np.full(U, -1, np.int64)
            for _ in range(min(U, len(todo))):
                w, j = (int(v) for v in np.unravel_index(int(np.argmin(M)), M.shape))
                if M[w, j] >= big:
                    break
                goal[w] = todo[j]
                M[w, :] = big
                M[:, j] = big
            for u in range(U):
                if goal[u] < 0:  # no target of its own: head for the nearest one anyway
                    goal[u] = todo[int(np.argmin(self.F[todo, pos[u]]))]
                c = self.next_hop(int(pos[u]), int(self.targets[goal[u]]))
                pos[u] = c
                k = int(self.target_of[c]) if c < HW else -1
                if k >= 0 and not covered[k]:
                    covered[k] = True
                    orders[u].append(k)
        orders[0] += [int(x) for x in np.flatnonzero(~covered)]  # not reached: cannot happen on a valid map
        return join_orders(orders, N)

    def insertion_genomes(self, rng: np.random.Generator, k: int, jitter: float = 0.0) -> np.ndarray:
        """``k`` genomes by farthest-first insertion: targets taken farthest from the starts first (the
        order jittered by up to ``jitter`` steps after the first genome), each inserted where the makespan
        grows least (ties: the tour length grows least)."""
        return np.stack([self._insertion(rng, jitter if i else 0.0) for i in range(k)])

    def _insertion(self, rng: np.random.Generator, jitter: float) -> np.ndarray:
        N, U = self.N, self.U
        DN = self.node_dist
        far = DN(np.arange(N, N + U)[:, None], np.arange(N)[None, :]).min(0).astype(np.float64)
        if jitter > 0:
            far = far + jitter * rng.random(N)
        tours: list[list[int]] = [[N + u] for u in range(U)]  # node lists, starting at the start node
        length = np.zeros(U)
        for x in np.argsort(-far, kind="stable"):
            best = None
            span = length.max()
            for u in range(U):
                t = np.asarray(tours[u])
                d_in = DN(t, x)  # from each node to x
                delta = d_in.astype(np.float64).copy()  # appending after node i (last: just d_in)
                if len(t) > 1:
                    delta[:-1] += DN(x, t[1:]) - DN(t[:-1], t[1:])
                i = int(np.argmin(delta))
                key = (max(span, length[u] + delta[i]), delta[i], u)
                if best is None or key < best[0]:
                    best = (key, u, i)
            assert best is not None
            (_, dl, _), u, i = best
            tours[u].insert(i + 1, int(x))
            length[u] += dl
        return self.normalise(join_orders([t[1:] for t in tours], N))

    def _nearest_neighbour(self, rng: np.random.Generator, jitter: float) -> np.ndarray:
        N, U = self.N, self.U
        n_nodes = len(self.node_cell)
        # the jitter of node pairs: rows of rng.random((n, n)) drawn when read, never the whole array
        noise = _NoiseRows(rng, (n_nodes, n_nodes)) if jitter > 0 else None
        free = np.ones(N, bool)
        cur = np.arange(N, N + U)
        time = np.zeros(U)
        orders: list[list[int]] = [[] for _ in range(U)]
        taken = np.empty(N, np.int64)
        no_noise = np.zeros(0)
        M1 = self._step.shape[1]
        left = N
        while left:
            u = int(np.argmin(time + 1e-6 * np.arange(U)))
            # the nearest free target (node -> each target, symmetric), jittered; then the walk to it, which
            # takes the targets passed on the way
            nz = noise.row(int(cur[u])) if noise is not None else no_noise
            j, d, n = _nn_step(self.F, int(cur[u]), self.targets, free, nz, float(jitter), noise is not None,
                               self._sentinel, BIG, int(self.node_cell[cur[u]]), self.node_of, self._step_flat,
                               self._H_flat, M1, self.sc.HW, self.target_of, taken)
            time[u] += d
            orders[u] += taken[:n].tolist()
            left -= n
            cur[u] = j
        return join_orders(orders, N)


# =========================================================================================================
# Variation operators (one genome at a time, explicit generator)
# =========================================================================================================
def join_orders(orders: list[list[int]], n_targets: int) -> np.ndarray:
    """The genome of per-UAV target orders: UAV 0's targets, separator ``N``, UAV 1's, ``N + 1``, ..."""
    g: list[int] = []
    for u, order in enumerate(orders):
        if u:
            g.append(n_targets + u - 1)
        g += order
    return np.asarray(g, np.int64)


def mut_inversion(g: np.ndarray, rng: np.random.Generator, max_len: int | None = None) -> np.ndarray:
    """Reverse a random slice (a 2-opt move; across a separator it exchanges tour ends between UAVs)."""
    L = len(g)
    m = max(2, min(L, max_len or L))
    i = int(rng.integers(0, L - 1))
    j = min(L, i + int(rng.integers(2, m + 1)))
    out = g.copy()
    out[i:j] = out[i:j][::-1]
    return out


def mut_relocate(g: np.ndarray, rng: np.random.Generator, max_seg: int = 3) -> np.ndarray:
    """Move a random segment of 1..``max_seg`` genes to a random position (or-opt; it may move cells to
    another UAV, which rebalances tour lengths)."""
    L = len(g)
    k = int(rng.integers(1, min(max_seg, L - 1) + 1))
    i = int(rng.integers(0, L - k + 1))
    seg = g[i:i + k]
    rest = np.concatenate([g[:i], g[i + k:]])
    j = int(rng.integers(0, len(rest) + 1))
    if rng.random() < 0.5:
        seg = seg[::-1]
    return np.concatenate([rest[:j], seg, rest[j:]])


def mut_swap(g: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Exchange two random genes."""
    i, j = rng.choice(len(g), 2, replace=False)
    out = g.copy()
    out[i], out[j] = out[j], out[i]
    return out


def mutate(g: np.ndarray, rng: np.random.Generator, n_moves: int = 2) -> np.ndarray:
    """1..``n_moves`` random moves drawn from inversion (short slices), relocation and swap."""
    out = g
    for _ in range(int(rng.integers(1, n_moves + 1))):
        r = rng.random()
        if r < 0.45:
            out = mut_inversion(out, rng, max_len=max(4, len(g) // 4))
        elif r < 0.9:
            out = mut_relocate(out, rng)
        else:
            out = mut_swap(out, rng)
    return out


def mutate_batch(G: np.ndarray, rng: np.random.Generator, n_moves: int = 3, max_inv: int | None = None,
                 max_seg: int = 3, nbr: np.ndarray | None = None, guided: float = 0.0) -> np.ndarray:
    """Vectorised mutation of a whole population (P, L): each row gets 1..``n_moves`` moves, each an
    inversion of a slice of 2..``max_inv`` genes (a 2-opt move), a relocation of a segment of 1..``max_seg``
    genes to another place (or-opt; it moves cells between UAVs too, rebalancing tours), or a swap.
    With ``nbr`` (the model's (N, moves) neighbour-target table), a share ``guided`` of the inversions and
    relocations is aimed: they make a random gene adjacent in its tour to one of its grid neighbours (the
    neighbour-list moves of TSP local search), which is where improving moves are."""
    G = np.array(G, np.int64)  # a contiguous copy, moved in place by the compiled kernel
    P, L = G.shape
    if L < 3:
        return G
    max_inv = max(2, min(L, max_inv or max(4, L // 4)))
    todo = rng.integers(1, n_moves + 1, size=P)
    guide = nbr is not None and guided > 0
    table = np.ascontiguousarray(nbr if nbr is not None else np.full((1, 1), -1, np.int64), np.int64)
    zeros = np.zeros(P, np.int64)
    for m in range(n_moves):
        # the draws of the vectorised version, in its order (so a seed gives the same genomes)
        kind = rng.random(size=P)
        if guide:
            g_at = np.asarray(rng.integers(0, L, size=P), np.int64)
            col = np.asarray(rng.integers(0, table.shape[1], size=P), np.int64)
            u_use = np.asarray(rng.random(size=P), np.float64)
        else:
            g_at, col, u_use = zeros, zeros, np.ones(P)
        ln = np.asarray(rng.integers(2, max_inv + 1, size=P), np.int64)
        i = np.asarray(rng.integers(0, L - 1, size=P), np.int64)
        k = np.asarray(rng.integers(1, max_seg + 1, size=P), np.int64)
        ua = rng.random(size=P)
        ub = rng.random(size=P)
        side = np.asarray(rng.integers(0, 2, size=P), np.int64) if guide else zeros
        x = np.asarray(rng.integers(0, L, size=P), np.int64)
        y_off = np.asarray(rng.integers(1, L, size=P), np.int64)
        _mutate_kernel(G, todo > m, kind, guide, float(guided), table, g_at, col, u_use, ln, i, k, ua, ub, side,
                       x, y_off)
    return G


@njit(cache=True, nogil=True)
def _mutate_kernel(G, act, kind, guide, guided, table, g_at, col, u_use, ln, i0, k0, ua, ub, side, x,
                   y_off):  # pragma: no cover - compiled
    """One move of :func:`mutate_batch` on every row of ``G`` (in place) from the drawn numbers: an
    inversion (kind < 0.45), a relocation (< 0.9) or a swap, aimed at a grid neighbour when ``guide``."""
    P, L = G.shape
    NT = table.shape[0]
    where = np.empty(L, np.int64)
    row = np.empty(L, np.int64)
    for p in range(P):
        if not act[p]:
            continue
        use = False
        q = 0
        ga = g_at[p]
        if guide:
            for K in range(L):
                where[G[p, K]] = K
            gene = G[p, ga]
            if gene < NT:
                nb = table[gene, col[p]]
                use = nb >= 0 and u_use[p] < guided
                q = where[nb] if use else where[0]
            else:
                q = where[0]
        for K in range(L):
            row[K] = G[p, K]
        kd = kind[p]
        if kd < 0.45:  # inversion of [i, j)
            i = i0[p]
            j = min(L, i + ln[p])
            if guide and use:
                i, j = min(ga, q) + 1, max(ga, q) + 1
            for K in range(i, j):
                G[p, K] = row[i + j - 1 - K]
        elif kd < 0.9:  # relocation: segment [a, a+k) moved to start at b; a rotation of [lo, hi)
            k = min(k0[p], L - 1)
            a = np.int64(ua[p] * (L - k + 1))
            b = np.int64(ub[p] * (L - k + 1))
            if guide:
                a_g = min(ga, L - k)
                if use and (q < a_g or q >= a_g + k):
                    q2 = (q if q < a_g else q - k) + side[p]
                    a, b = a_g, min(max(q2, 0), L - k)
            lo, hi = min(a, b), max(a, b) + k
            shift = k if b >= a else hi - lo - k
            span = max(hi - lo, 1)
            for K in range(lo, hi):
                G[p, K] = row[lo + (K - lo + shift) % span]
        else:  # swap
            xx = x[p]
            yy = (xx + y_off[p]) % L
            G[p, xx], G[p, yy] = row[yy], row[xx]


def mut_tail_exchange(g: np.ndarray, rng: np.random.Generator, n_targets: int) -> np.ndarray:
    """Exchange the tails of two UAVs' tours at random cut points (the 2-opt* move of vehicle routing):
    a whole region changes hands in one move, which inversions and relocations cannot do."""
    sep = np.flatnonzero(g >= n_targets)
    bounds = np.concatenate([[-1], sep, [len(g)]])  # tour u occupies (bounds[u], bounds[u+1])
    U = len(bounds) - 1
    if U < 2:
        return g.copy()
    u, v = sorted(int(x) for x in rng.choice(U, 2, replace=False))
    tours = [g[bounds[k] + 1:bounds[k + 1]] for k in range(U)]
    a, b = tours[u], tours[v]
    i, j = int(rng.integers(0, len(a) + 1)), int(rng.integers(0, len(b) + 1))
    tours[u], tours[v] = np.concatenate([a[:i], b[j:]]), np.concatenate([b[:j], a[i:]])
    out: list[np.ndarray] = []
    for k in range(U):
        if k:
            out.append(g[sep[k - 1]:sep[k - 1] + 1])
        out.append(tours[k])
    return np.concatenate(out).astype(np.int64)


def cx_ordered(a: np.ndarray, b: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Order crossover (OX1): a slice of ``a`` kept in place, the other genes in ``b``'s order."""
    L = len(a)
    i, j = sorted(int(v) for v in rng.choice(L + 1, 2, replace=False))
    child = np.empty(L, np.int64)
    keep = a[i:j]
    mask = np.ones(L, bool)
    mask[keep] = False
    rest = b[mask[b]]
    child[i:j] = keep
    child[:i] = rest[:i]
    child[j:] = rest[i:]
    return child


# =========================================================================================================
# Collision-free timing
# =========================================================================================================
@dataclass
class Schedule:
    """A flown plan: actions and what the scheduler saw while timing it."""

    actions: np.ndarray  #: (U, T) int, IDLE only after a UAV has finished
    full_step: int | None  #: the step at which every coverable cell was covered (None: not reached)
    covered: int  #: coverable cells covered
    waits: int  #: steps some UAV could not advance (a hold or a detour)
    bumps: int  #: holds against a wall or the border (``WAIT`` without a hover in the action set)
    forced: int  #: steps some UAV was boxed in and had to collide

    @property
    def makespan(self) -> float:
        return float(self.full_step) if self.full_step is not None else float("inf")


def _safe(u: int, n: int, pos: list[int], nxt: list[int], undecided: list[int]) -> bool:
    """May UAV ``u`` step into cell ``n``? Not into a cell a committed UAV will occupy, not as a swap with a
    committed UAV, not onto an undecided UAV (it might stay)."""
    for v in range(len(pos)):
        if v == u:
            continue
        if nxt[v] >= 0:
            if nxt[v] == n or (nxt[v] == pos[u] and pos[v] == n):
                return False
        elif v in undecided and pos[v] == n:
            return False
    return True


def schedule(model: TourModel, orders: list[list[int]]) -> Schedule:
    """Fly per-UAV target orders step by step under the simulator's rules without UAV collisions (orders
    of blocks: :meth:`planners.blocks.Blocks.schedule`)."""
    if model.blocks is not None:
        return model.blocks.schedule(model, orders)
    sc = model.sc
    U, HW = model.U, sc.HW
    cell_dist = model.dist
    nc = sc.next_cell
    moves = model.moves
    hover = [a for a in range(sc.n_actions) if sc.action_hover[a]]
    head = sc.action_heading
    nfz = sc.nfz
    fp = sc.footprint
    covered = np.zeros(HW + 1, bool)
    covered[fp[model.starts].ravel()] = True
    covered[HW] = False
    n_cov = int(covered[:HW].sum())
    total = sc.n_coverable
    pos = [int(s) for s in model.starts]
    ptr = [0] * U
    parked = [False] * U
    heading = [-1] * U
    tour_len = [0] * U
    for u in range(U):
        if orders[u]:
            seq = np.asarray([pos[u], *orders[u]], np.int64)
            tour_len[u] = int(cell_dist(seq[:-1], seq[1:]).sum())
    prio = sorted(range(U), key=lambda u: (-tour_len[u], u))  # longest tour first
    stuck = [0] * U  # consecutive steps without moving
    acts: list[list[int]] = [[] for _ in range(U)]
    avoid_cache: dict[tuple[int, frozenset[int]], tuple[np.ndarray, np.ndarray]] = {}
    waits = bumps = forced = 0
    full_step = 0 if n_cov == total else None

    graphs: dict[frozenset[int], tuple[np.ndarray, np.ndarray]] = {}  # cells usable around landed UAVs
    queue = np.empty(HW, np.int64)

    def dist_avoiding(b: int, static: frozenset[int], p: int) -> np.ndarray:
        """Distances to ``b`` around the landed UAVs ``static``: outside no-fly zones when ``p`` can get
        there that way, else through them (as :attr:`TourModel.D` does without landed UAVs)."""
        key = (b, static)
        if key not in avoid_cache:
            if len(avoid_cache) >= 4 * U:  # bounded: a whole field per (target, landed set)
                del avoid_cache[next(iter(avoid_cache))]
            if static not in graphs:
                keep = np.ones(HW, bool)
                keep[list(static)] = False
                free = ~sc.obstacle & ~sc.nfz & keep
                free[model.starts] &= keep[model.starts]
                graphs[static] = (free, ~sc.obstacle & keep)
            m_free, m_all = graphs[static]
            avoid_cache[key] = (_bfs_big(model._nbr, m_free, b, queue), _bfs_big(model._nbr, m_all, b, queue))
        d_free, d_all = avoid_cache[key]
        return d_free if d_free[p] < BIG else d_all

    park_at = [-1] * U
    fields: dict[int, np.ndarray] = {}

    def field(b: int) -> np.ndarray:
        """Distances to ``b`` from every cell (a few kept: the UAVs' current targets)."""
        if b not in fields:
            if len(fields) >= 4 * U:
                del fields[next(iter(fields))]
            fields[b] = model.dist_to(b)
        return fields[b]

    def dist_from(src: int, avoid: set[int]) -> np.ndarray:
        """Steps from ``src`` over passable cells outside ``avoid`` (BIG: not reached)."""
        allowed = model._passable.copy()
        allowed[list(avoid)] = False
        allowed[src] = True
        return _bfs_big(model._nbr, allowed, src, queue)

    def blocks(cell: int, u: int, tgt: list[int]) -> bool:
        """Would a UAV landed on ``cell`` cut another flying UAV off a target it still has to reach, or
        lengthen its way there by more than 2 steps?"""
        avoid = {pos[v] for v in range(U) if parked[v]} | {cell}
        for v in range(U):
            if v == u or parked[v] or tgt[v] < 0:
                continue
            if pos[v] == cell:
                return True
            left = [c for c in orders[v][ptr[v]:] if not covered[c]]
            if not left:
                continue
            around = dist_from(pos[v], avoid)
            if (around[left] > cell_dist(pos[v], np.asarray(left)) + 2).any():
                return True
        return False

    def parking_cell(u: int, tgt: list[int]) -> int:
        """The nearest cell (by flight from the UAV's position) where it can land without blocking."""
        if not blocks(pos[u], u, tgt):
            return pos[u]
        avoid = {pos[v] for v in range(U) if parked[v]}
        dist = {pos[u]: 0}
        q = deque([pos[u]])
        while q:
            c = q.popleft()
            if c != pos[u] and not any(pos[v] == c for v in range(U)) and not blocks(c, u, tgt):
                return c
            for a in moves:
                n = int(nc[c, a])
                if n not in dist and n not in avoid:
                    dist[n] = dist[c] + 1
                    q.append(n)
        return pos[u]

    for t in range(sc.i_max):
        if n_cov == total:
            break
        tgt = [-1] * U
        for u in range(U):
            if parked[u]:
                continue
            q, k = orders[u], ptr[u]
            while k < len(q) and covered[q[k]]:
                k += 1
            ptr[u] = k
            if k < len(q):
                tgt[u] = q[k]
        for u in range(U):  # tour done: land here, or first fly to a cell where landing blocks nobody
            if parked[u] or tgt[u] >= 0:
                continue
            if park_at[u] < 0:
                park_at[u] = parking_cell(u, tgt)
            if pos[u] == park_at[u]:
                parked[u] = True
            else:
                tgt[u] = park_at[u]
        if all(parked):
            break
        static = frozenset(pos[u] for u in range(U) if parked[u])
        # candidate moves per UAV: shortest-path moves first (same heading, then outside no-fly zones)
        prefs: list[list[tuple[int, int]]] = [[] for _ in range(U)]
        others: list[list[tuple[int, int, int]]] = [[] for _ in range(U)]
        for u in range(U):
            if parked[u]:
                continue
            p, b = pos[u], tgt[u]
            dist_b = field(b)
            if static:  # landed UAVs: use distances around them
                dist_b = dist_avoiding(b, static, p)
            dp = int(dist_b[p])
            best, rest = [], []
            for a in moves:
                n = int(nc[p, a])
                if n == p:
                    continue
                dn = int(dist_b[n])
                if dn == dp - 1:
                    best.append((0 if head[a] == heading[u] else 1, int(nfz[n]), a, n))
                else:
                    rest.append((dn - dp, int(nfz[n]), a, n))
            best.sort()
            rest.sort()
            prefs[u] = [(a, n) for _, _, a, n in best]
            others[u] = [(d, a, n) for d, _, a, n in rest]
        # commit in rounds by priority
        choice = [IDLE] * U
        nxt = [-1] * U
        # fixed priority, except that a UAV kept waiting 3 steps or more goes first (breaks corridor deadlocks)
        rank = {u: i for i, u in enumerate(prio)}
        undecided = sorted((u for u in prio if not parked[u]),
                           key=lambda u: (0, -stuck[u], rank[u]) if stuck[u] >= 3 else (1, 0, rank[u]))
        for u in range(U):
            if parked[u]:
                nxt[u] = pos[u]

        while undecided:
            progress = True
            while progress:  # first choices that are safe now
                progress = False
                for u in list(undecided):
                    for a, n in prefs[u]:
                        if _safe(u, n, pos, nxt, undecided):
                            choice[u], nxt[u] = a, n
                            undecided.remove(u)
                            progress = True
                            break
            if not undecided:
                break
            u = undecided[-1]  # the lowest priority UAV left yields
            p = pos[u]
            pushed = any(prefs[v] and prefs[v][0][1] == p for v in undecided if v != u)
            options: list[tuple[int, int]] = []
            side = [(a, n) for d, a, n in others[u] if d <= 0]
            back = [(a, n) for d, a, n in others[u] if d > 0]
            # a declared hold (WAIT): a hover, or a stay against a wall or the border (not a collision)
            stay = [(WAIT, p)] if hover or any(nc[p, a] == p for a in moves) else []
            if pushed or stuck[u] >= 2:  # make room: any move before waiting in place
                options = side + back + stay
            else:
                options = (stay if hover else []) + side + stay + back
            undecided.remove(u)
            for a, n in options:
                if n == p or _safe(u, n, pos, nxt, undecided):
                    choice[u], nxt[u] = a, n
                    break
            else:  # boxed in: push against a UAV that stays (the simulator counts a UAV collision)
                stayers = [(a, n) for _, a, n in others[u] if any(nxt[v] == n == pos[v] for v in range(U))]
                a, n = (stayers or prefs[u] or [(moves[0], p)])[0]
                choice[u], nxt[u] = a, p
                forced += 1
            waits += 1
            if choice[u] == WAIT and not hover:
                bumps += 1
        # apply
        for u in range(U):
            if parked[u]:
                acts[u].append(IDLE)
                continue
            a = choice[u]
            acts[u].append(a)
            n = nxt[u]
            stuck[u] = 0 if n != pos[u] else stuck[u] + 1
            if n != pos[u]:
                heading[u] = int(head[a])
            pos[u] = n
            cells = fp[n]
            new = cells[~covered[cells]]
            if len(new):
                new = new[new < HW]
                covered[new] = True
                n_cov += len(new)
        if n_cov == total:
            full_step = t + 1
    T = max((len(a) for a in acts), default=0)
    out = np.full((U, T), IDLE, np.int64)
    for u in range(U):
        out[u, :len(acts[u])] = acts[u]
    # IDLE only at the end: drop trailing columns where everybody idles, check the rule
    for u in range(U):
        row = out[u]
        idle = np.flatnonzero(row == IDLE)
        if len(idle) and (row[idle[0]:] != IDLE).any():
            raise AssertionError("scheduler produced IDLE before the end of a plan")
    return Schedule(out, full_step, n_cov, waits, bumps, forced)


def first_idle_ok(actions: np.ndarray) -> bool:
    """True when every row of ``actions`` is IDLE from its first IDLE on (IDLE only after a plan ends)."""
    for row in np.asarray(actions):
        idle = np.flatnonzero(row == IDLE)
        if len(idle) and (row[idle[0]:] != IDLE).any():
            return False
    return True
