"""The tour model: the targets of one start configuration, distances and next hops towards them, the genome
encoding and the objectives of a population (see :mod:`planners.tours`)."""

from __future__ import annotations

from typing import Any

import numpy as np

from envs.sim import Scenario
from planners.tours import limits  # the size limits, read when used (a test may lower them)
from planners.tours.construct import Constructions
from planners.tours.kernels import evaluate_kernel, normalise_kernel
from planners.tours.limits import BIG, node_bytes, table_dtype


def bfs_big(model: Any, allowed: np.ndarray, src: int, queue: np.ndarray) -> np.ndarray:
    """(HW,) int64 steps from ``src`` over cells where ``allowed`` (BIG: not reached; 0 at ``src`` even when
    it is not allowed, as a shortest-path search from it reads)."""
    dist = model.graph.bfs(src, allowed, queue)
    dist[dist < 0] = BIG
    dist[src] = 0
    return dist


def table_bytes(sc: Scenario) -> int:
    """Bytes of the distance and next-hop tables of a :class:`TourModel` on this scenario (at most: every
    coverable cell a target; in blocks where those would pass :data:`planners.tours.limits.BLOCK_TABLE_BYTES`)."""
    n = sc.n_coverable
    if node_bytes(sc, n) > limits.BLOCK_TABLE_BYTES:
        from planners.blocks import block_count

        n = block_count(sc, np.flatnonzero(sc.coverable))
    return node_bytes(sc, n)


def check_size(sc: Scenario, planner: str) -> None:
    """Refuse (``ValueError``, one line) a scenario whose tour tables would pass
    :data:`planners.tours.limits.MAX_TABLE_BYTES`."""
    need, most = table_bytes(sc), limits.MAX_TABLE_BYTES
    if need > most:
        raise ValueError(f"planner {planner!r}: {sc.H}x{sc.W} map with {sc.n_coverable:,} coverable cells needs "
                         f"{need / 2**30:.1f} GiB of distance tables, more than the {most / 2**30:.0f} GiB "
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


class TourModel(Constructions):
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
        g = sc.graph
        self.graph = g
        moves = g.moves
        self.moves = moves
        passable = g.passable
        #: the move graph: the cell each move reaches (-1: blocked, or from an obstacle)
        self._nbr = g.nbr
        #: next cell by move index, the last column staying put (hop index M)
        self._step = g.step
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
        if node_bytes(sc, len(self.targets)) > limits.BLOCK_TABLE_BYTES:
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
        self.graph.node_tables(self._free, self._passable, dests, self._sentinel, F, H)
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
        n = normalise_kernel(g, self.N, self.starts, self.targets, self.target_of, self.node_of, self._step_flat,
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
        (:func:`~planners.tours.kernels.evaluate_kernel`); the same numbers as :meth:`evaluate_numpy`, its
        vectorised reference."""
        G = np.ascontiguousarray(G, np.int64)
        P, U = len(G), self.U
        lengths = np.zeros((P, U), np.int64)
        uncovered = np.zeros(P, np.int64)
        turns = np.zeros(P, np.int64)
        confl = np.zeros(P, np.int64)
        if P:
            evaluate_kernel(G, self.N, self.node_cell, self.F, self._sentinel, BIG, int(self.i_max),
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
