"""Tours on blocks of cells: how ``ga``, ``moead`` and ``boustrophedon`` plan maps too large for one node per
cell (up to 256x256).

A :class:`planners.tours.TourModel` keeps ``(nodes, H*W)`` distance and next-hop tables, 3 bytes a pair: one
node per target cell is 0.6 GB at 128x128 and 10 GB at 256x256. Past
:data:`planners.tours.limits.BLOCK_TABLE_BYTES` the targets are grouped into **blocks**: the map is cut into
``k x k`` tiles (``k`` the smallest side from 2 that brings the tables under the budget) and the targets of
a tile into its connected pieces (through target cells of the tile, with the task's moves). Each block is
one node of the tours, placed on its cell nearest the block's centroid, so the search (encoding, operators,
objectives, constructions) runs unchanged on about ``N / k^2`` nodes; a block's neighbours for the aimed
moves are the blocks one tile away.

A tour of blocks is flown cell by cell: from where it is, the UAV follows the shortest path towards the
next block's centre until it enters the block, then covers the block's cells still to be seen with the
Warnsdorff walk of ``darp`` (:func:`planners.darp.region_walk`, kept inside the block); cells seen on the
way are skipped. The UAVs' walks are then flown together without UAV collisions by
:func:`planners.flight.fly` (priority, holds as ``WAIT``, side steps), and the simulator gives the
full-coverage step that ranks the candidates. The objectives see block-to-block legs, not the cells inside
a block, so they rank tours rather than time them; the flown step count is what is reported.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from envs.rollout import rollout
from envs.sim import HEADINGS, Scenario

#: the largest block side tried
MAX_BLOCK = 16


def components(sc: Scenario, targets: np.ndarray, k: int) -> tuple[np.ndarray, int]:
    """(N,) block of each target (the connected pieces of the targets of each ``k x k`` tile, numbered in the
    order of their first cell) and the number of blocks."""
    N = len(targets)
    if N == 0:
        return np.zeros(0, np.int64), 0
    r, c = np.divmod(targets, sc.W)
    tile = (r // k) * -(-sc.W // k) + c // k
    of = np.full(sc.HW, -1, np.int64)
    of[targets] = np.arange(N)
    rows, cols = [], []
    for a in range(sc.n_actions):
        if not sc.action_moves[a]:
            continue
        j = of[sc.next_cell[targets, a]]
        ok = (j >= 0) & (j != np.arange(N))
        ok[ok] = tile[j[ok]] == tile[ok]
        rows.append(np.flatnonzero(ok))
        cols.append(j[ok])
    i, j = np.concatenate(rows), np.concatenate(cols)
    n, lab = connected_components(csr_matrix((np.ones(len(i)), (i, j)), shape=(N, N)), directed=False)
    return lab.astype(np.int64), int(n)


def block_side(sc: Scenario, targets: np.ndarray) -> int:
    """The smallest block side from 2 whose tables fit :data:`planners.tours.limits.BLOCK_TABLE_BYTES`
    (:data:`MAX_BLOCK` at most)."""
    from planners.tours.limits import BLOCK_TABLE_BYTES, node_bytes

    for k in range(2, MAX_BLOCK):
        if node_bytes(sc, components(sc, targets, k)[1]) <= BLOCK_TABLE_BYTES:
            return k
    return MAX_BLOCK


def block_count(sc: Scenario, targets: np.ndarray) -> int:
    """The number of blocks the targets make at :func:`block_side`."""
    return components(sc, targets, block_side(sc, targets))[1]


@dataclass
class Blocks:
    """The targets of a :class:`~planners.tours.TourModel` grouped into blocks (see the module docstring)."""

    sc: Scenario
    k: int  #: block side
    cells: np.ndarray  #: (N_cells,) the target cells
    block_of: np.ndarray  #: (HW,) the block of each cell (-1: no target)
    reps: np.ndarray  #: (n_blocks,) the node cell of each block (the nearest to its centroid)
    #: ``darp``'s partition that :meth:`partition_genome` made (None before it), flown by :meth:`partition_schedule`
    partition: Any = field(default=None, repr=False)

    @classmethod
    def build(cls, sc: Scenario, targets: np.ndarray, starts: np.ndarray) -> Blocks:
        k = block_side(sc, targets)
        lab, n = components(sc, targets, k)
        rc = np.stack(np.divmod(targets, sc.W), 1).astype(np.float64)
        size = np.bincount(lab, minlength=n)
        centre = np.stack([np.bincount(lab, rc[:, i], n) for i in range(2)], 1) / size[:, None]
        d2 = ((rc - centre[lab]) ** 2).sum(1)
        first = np.lexsort((targets, d2, lab))  # per block: nearest the centroid, then the lowest cell
        head = np.ones(len(first), bool)
        head[1:] = lab[first[1:]] != lab[first[:-1]]
        reps = targets[first[head]]
        block_of = np.full(sc.HW, -1, np.int64)
        block_of[targets] = lab
        return cls(sc, k, np.asarray(targets, np.int64), block_of, reps.astype(np.int64))

    def neighbours(self, moves: list[int]) -> np.ndarray:
        """(n_blocks, moves): the block one block side away from each block's centre by each move (-1: none)."""
        sc, k = self.sc, self.k
        r, c = np.divmod(self.reps, sc.W)
        out = np.full((len(self.reps), len(moves)), -1, np.int64)
        for m, a in enumerate(moves):
            dr, dc = HEADINGS[sc.action_heading[a]]
            r2, c2 = r + k * dr, c + k * dc
            ok = (r2 >= 0) & (r2 < sc.H) & (c2 >= 0) & (c2 < sc.W)
            b = np.where(ok, self.block_of[np.where(ok, r2 * sc.W + c2, 0)], -1)
            out[:, m] = np.where(b != np.arange(len(self.reps)), b, -1)
        return out

    def graph(self) -> Any:
        """The scenario's move graph (:class:`envs.graph.MoveGraph`)."""
        return self.sc.graph

    def partition_genome(self, model: Any) -> np.ndarray:
        """A genome from ``darp``'s partition (:func:`planners.darp.partition_walks`): each block goes to the
        UAV whose part holds its centre, in the order that UAV's walk first enters the block."""
        from planners.darp import partition_walks
        from planners.tours.construct import join_orders

        part = self.partition = partition_walks(self.graph(), model.starts)
        n = len(self.reps)
        owner = part.owner[self.reps]
        first = np.full(n, np.iinfo(np.int64).max)
        for u, walk in enumerate(part.walks):
            b = self.block_of[walk]
            mine = (b >= 0) & (owner[np.maximum(b, 0)] == u)
            idx = np.flatnonzero(mine)
            np.minimum.at(first, b[idx], idx)
        orders: list[list[int]] = [[] for _ in range(model.U)]
        for b in np.lexsort((np.arange(n), first)):  # by first entry; never entered (a footprint saw it): last
            orders[int(owner[b]) if owner[b] >= 0 else 0].append(int(b))
        return join_orders(orders, n)

    def walks(self, model: Any, orders: list[list[int]]) -> list[np.ndarray]:
        """Each UAV's cell walk for its tour of block centres (see the module docstring)."""
        from planners.darp import _walk

        sc, g = self.sc, self.graph()
        need = np.zeros(sc.HW + 1, np.bool_)
        need[self.cells] = True
        fp = sc.footprint
        buf = np.empty(4 * self.k * self.k + 16, np.int64)
        queue = np.empty(sc.HW, np.int64)
        prev = np.empty(sc.HW, np.int64)
        out = []
        for u, order in enumerate(orders):
            cur = int(model.starts[u])
            walk: list[int] = []
            for rep in order:
                b = int(self.block_of[rep])
                while self.block_of[cur] != b:  # towards the block's centre until inside the block
                    nxt = model.next_hop(cur, int(rep))
                    if nxt == cur:
                        break
                    cur = nxt
                    walk.append(cur)
                    need[fp[cur]] = False
                if self.block_of[cur] != b:
                    continue
                n = _walk(g.nbr, g.heading, self.block_of, b, cur, need, sc.nfz, fp, buf, queue, prev)
                if n:
                    walk += buf[:n].tolist()
                    cur = int(buf[n - 1])
            out.append(np.asarray(walk, np.int64))
        return out

    def schedule(self, model: Any, orders: list[list[int]]) -> Any:
        """The :class:`~planners.tours.Schedule` of per-UAV orders of block centres: walks flown together,
        timed by the simulator."""
        return self.timed(model, self.walks(model, orders))

    def partition_schedule(self, model: Any) -> Any:
        """``darp``'s own plan of the partition :meth:`partition_genome` came from (one walk per part, not per
        block), flown and timed as a :class:`~planners.tours.Schedule`; None before a partition was made."""
        return None if self.partition is None else self.timed(model, self.partition.walks)

    def timed(self, model: Any, walks: list[np.ndarray]) -> Any:
        """Cell walks flown together without UAV collisions, timed by the simulator."""
        from planners.flight import fly
        from planners.tours.flown import Schedule

        sc = self.sc
        longest = max((len(w) for w in walks), default=0)
        flight = fly(self.graph(), model.starts, walks, 2 * max(sc.i_max, longest + 1))
        m = rollout(sc, flight.actions, starts=model.starts)
        return Schedule(flight.actions, m.full_coverage_step, int(round(m.coverage * sc.n_coverable)), flight.waits,
                        0, flight.forced)
