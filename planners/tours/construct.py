"""Constructive tours that start a population: earliest-UAV nearest-neighbour, the greedy flight, farthest-first
insertion (a mixin of :class:`planners.tours.model.TourModel`), and the genome of per-UAV orders."""

from __future__ import annotations

from typing import Any

import numpy as np

from planners.tours.kernels import nn_step
from planners.tours.limits import BIG


def join_orders(orders: list[list[int]], n_targets: int) -> np.ndarray:
    """The genome of per-UAV target orders: UAV 0's targets, separator ``N``, UAV 1's, ``N + 1``, ..."""
    g: list[int] = []
    for u, order in enumerate(orders):
        if u:
            g.append(n_targets + u - 1)
        g += order
    return np.asarray(g, np.int64)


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


class Constructions:
    """The constructions of :class:`~planners.tours.model.TourModel` (its tables are read through ``self``)."""

    N: int
    U: int
    L: int
    sc: Any
    starts: np.ndarray
    targets: np.ndarray
    target_of: np.ndarray
    node_cell: np.ndarray
    node_of: np.ndarray
    F: np.ndarray
    i_max: int
    _sentinel: int
    _step: np.ndarray
    _step_flat: np.ndarray
    _H_flat: np.ndarray

    def _big(self, d: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def next_hop(self, c: int, e: int) -> int:
        raise NotImplementedError

    def node_dist(self, i: Any, j: Any) -> np.ndarray:
        raise NotImplementedError

    def normalise(self, genome: np.ndarray) -> np.ndarray:
        raise NotImplementedError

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
            j, d, n = nn_step(self.F, int(cur[u]), self.targets, free, nz, float(jitter), noise is not None,
                               self._sentinel, BIG, int(self.node_cell[cur[u]]), self.node_of, self._step_flat,
                               self._H_flat, M1, self.sc.HW, self.target_of, taken)
            time[u] += d
            orders[u] += taken[:n].tolist()
            left -= n
            cur[u] = j
        return join_orders(orders, N)
