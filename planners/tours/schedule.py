"""Collision-free timing: :func:`schedule` flies per-UAV target orders step by step under the simulator's rules.

Each step is one named step of :class:`_Flight` over its small state (positions, tour pointers, what is
covered, who has landed): :meth:`~_Flight.targets` (the next target of each tour not covered yet),
:meth:`~_Flight.land` (a UAV whose tour is done lands, first flying to a cell where it blocks nobody),
:meth:`~_Flight.preferences` (shortest-path moves first, keeping the heading), :meth:`~_Flight.commit`
(moves committed in rounds by priority under :func:`envs.graph.safe_move`; the lowest-priority UAV left
yields, :meth:`~_Flight.give_way`) and :meth:`~_Flight.apply` (the moves made, the cells seen).
"""

from __future__ import annotations

import numpy as np

from envs.graph import bfs_order, safe_move
from envs.sim import IDLE, WAIT
from planners.tours.flown import Schedule
from planners.tours.limits import BIG
from planners.tours.model import TourModel, bfs_big


def schedule(model: TourModel, orders: list[list[int]]) -> Schedule:
    """Fly per-UAV target orders step by step under the simulator's rules without UAV collisions (orders
    of blocks: :meth:`planners.blocks.Blocks.schedule`)."""
    if model.blocks is not None:
        return model.blocks.schedule(model, orders)  # type: ignore[no-any-return]
    f = _Flight(model, orders)
    for t in range(f.sc.i_max):
        if f.n_cov == f.total:
            break
        tgt = f.targets()
        f.land(tgt)
        if all(f.parked):
            break
        f.apply(*f.commit(*f.preferences(tgt)))
        if f.n_cov == f.total:
            f.full_step = t + 1
    return f.result()


def first_idle_ok(actions: np.ndarray) -> bool:
    """True when every row of ``actions`` is IDLE from its first IDLE on (IDLE only after a plan ends)."""
    for row in np.asarray(actions):
        idle = np.flatnonzero(row == IDLE)
        if len(idle) and (row[idle[0]:] != IDLE).any():
            return False
    return True


Prefs = list[list[tuple[int, int]]]  #: per UAV: (action, cell) of its shortest-path moves, best first
Others = list[list[tuple[int, int, int]]]  #: per UAV: (distance change, action, cell) of its other moves


class _Flight:
    """The state of :func:`schedule` while it flies ``orders``, and its steps (module docstring)."""

    def __init__(self, model: TourModel, orders: list[list[int]]):
        sc = model.sc
        self.model, self.orders, self.sc = model, orders, sc
        self.U, self.HW = model.U, sc.HW
        U = self.U
        self.moves = model.moves
        self.hover = [a for a in range(sc.n_actions) if sc.action_hover[a]]
        # plain lists for the per-step loops (a numpy scalar read costs more than a list item)
        self.next_rows = model.graph.next_rows
        self.move_heads = [int(sc.action_heading[a]) for a in self.moves]
        self.nfz = sc.nfz.astype(np.int64).tolist()
        self.covered = np.zeros(self.HW + 1, bool)
        self.covered[sc.footprint[model.starts].ravel()] = True
        self.covered[self.HW] = False
        self.n_cov = int(self.covered[: self.HW].sum())
        self.total = sc.n_coverable
        self.pos = [int(s) for s in model.starts]
        self.ptr = [0] * U
        self.parked = [False] * U
        self.park_at = [-1] * U
        self.heading = [-1] * U
        self.stuck = [0] * U  # consecutive steps without moving
        tour_len = [0] * U
        for u in range(U):
            if orders[u]:
                seq = np.asarray([self.pos[u], *orders[u]], np.int64)
                tour_len[u] = int(model.dist(seq[:-1], seq[1:]).sum())
        self.prio = sorted(range(U), key=lambda u: (-tour_len[u], u))  # longest tour first
        self.acts: list[list[int]] = [[] for _ in range(U)]
        self.waits = self.bumps = self.forced = 0
        self.full_step: int | None = 0 if self.n_cov == self.total else None
        # distance fields, bounded caches: to a target around the landed UAVs, the cells usable around them,
        # to a target (a few kept: the UAVs' current targets)
        self.avoid_cache: dict[tuple[int, frozenset[int]], tuple[np.ndarray, np.ndarray]] = {}
        self.graphs: dict[frozenset[int], tuple[np.ndarray, np.ndarray]] = {}
        self.fields: dict[int, np.ndarray] = {}
        self.queue = np.empty(self.HW, np.int64)

    # ---- distances -------------------------------------------------------------------------------
    def field(self, b: int) -> np.ndarray:
        """Distances to ``b`` from every cell (a few kept: the UAVs' current targets)."""
        if b not in self.fields:
            if len(self.fields) >= 4 * self.U:
                del self.fields[next(iter(self.fields))]
            self.fields[b] = self.model.dist_to(b)
        return self.fields[b]

    def dist_avoiding(self, b: int, static: frozenset[int], p: int) -> np.ndarray:
        """Distances to ``b`` around the landed UAVs ``static``: outside no-fly zones when ``p`` can get
        there that way, else through them (as :attr:`TourModel.D` does without landed UAVs)."""
        key = (b, static)
        if key not in self.avoid_cache:
            if len(self.avoid_cache) >= 4 * self.U:  # bounded: a whole field per (target, landed set)
                del self.avoid_cache[next(iter(self.avoid_cache))]
            if static not in self.graphs:
                sc, starts = self.sc, self.model.starts
                keep = np.ones(self.HW, bool)
                keep[list(static)] = False
                free = ~sc.obstacle & ~sc.nfz & keep
                free[starts] &= keep[starts]
                self.graphs[static] = (free, ~sc.obstacle & keep)
            m_free, m_all = self.graphs[static]
            self.avoid_cache[key] = (bfs_big(self.model, m_free, b, self.queue),
                                     bfs_big(self.model, m_all, b, self.queue))
        d_free, d_all = self.avoid_cache[key]
        return d_free if d_free[p] < BIG else d_all

    def dist_from(self, src: int, avoid: set[int]) -> np.ndarray:
        """Steps from ``src`` over passable cells outside ``avoid`` (BIG: not reached)."""
        allowed = self.model._passable.copy()
        allowed[list(avoid)] = False
        allowed[src] = True
        return bfs_big(self.model, allowed, src, self.queue)

    # ---- landing ---------------------------------------------------------------------------------
    def blocks(self, cell: int, u: int, tgt: list[int]) -> bool:
        """Would a UAV landed on ``cell`` cut another flying UAV off a target it still has to reach, or
        lengthen its way there by more than 2 steps?"""
        pos, parked = self.pos, self.parked
        avoid = {pos[v] for v in range(self.U) if parked[v]} | {cell}
        for v in range(self.U):
            if v == u or parked[v] or tgt[v] < 0:
                continue
            if pos[v] == cell:
                return True
            left = [c for c in self.orders[v][self.ptr[v]:] if not self.covered[c]]
            if not left:
                continue
            around = self.dist_from(pos[v], avoid)
            if (around[left] > self.model.dist(pos[v], np.asarray(left)) + 2).any():
                return True
        return False

    def parking_cell(self, u: int, tgt: list[int]) -> int:
        """The nearest cell (by flight from the UAV's position) where it can land without blocking."""
        pos = self.pos
        if not self.blocks(pos[u], u, tgt):
            return pos[u]
        avoid = {pos[v] for v in range(self.U) if self.parked[v]}
        nxt = self.model.graph.next

        def neighbours(c: int) -> list[int]:
            return [n for n in map(int, nxt[c]) if n not in avoid]

        for c in bfs_order([pos[u]], neighbours):
            if c != pos[u] and not any(pos[v] == c for v in range(self.U)) and not self.blocks(c, u, tgt):
                return c
        return pos[u]

    # ---- the steps -------------------------------------------------------------------------------
    def targets(self) -> list[int]:
        """Each flying UAV's next target of its tour not covered yet (-1: its tour is done)."""
        orders, ptr, covered, parked = self.orders, self.ptr, self.covered, self.parked
        tgt = [-1] * self.U
        for u in range(self.U):
            if parked[u]:
                continue
            q, k = orders[u], ptr[u]
            while k < len(q) and covered[q[k]]:
                k += 1
            ptr[u] = k
            if k < len(q):
                tgt[u] = q[k]
        return tgt

    def land(self, tgt: list[int]) -> None:
        """Tour done: land here, or first fly to a cell where landing blocks nobody (its target then)."""
        for u in range(self.U):
            if self.parked[u] or tgt[u] >= 0:
                continue
            if self.park_at[u] < 0:
                self.park_at[u] = self.parking_cell(u, tgt)
            if self.pos[u] == self.park_at[u]:
                self.parked[u] = True
            else:
                tgt[u] = self.park_at[u]

    def preferences(self, tgt: list[int]) -> tuple[Prefs, Others]:
        """Candidate moves per UAV: shortest-path moves first (same heading, then outside no-fly zones), and
        the others by how much they lengthen the way."""
        U, pos, parked, moves = self.U, self.pos, self.parked, self.moves
        rows, heads, nfz = self.next_rows, self.move_heads, self.nfz
        static = frozenset(pos[u] for u in range(U) if parked[u])
        prefs: Prefs = [[] for _ in range(U)]
        others: Others = [[] for _ in range(U)]
        for u in range(U):
            if parked[u]:
                continue
            p, b, h = pos[u], tgt[u], self.heading[u]
            dist_b = self.field(b)
            if static:  # landed UAVs: use distances around them
                dist_b = self.dist_avoiding(b, static, p)
            dp = int(dist_b[p])
            best, rest = [], []
            for a, n, hd in zip(moves, rows[p], heads, strict=True):
                if n == p:
                    continue
                dn = int(dist_b[n])
                if dn == dp - 1:
                    best.append((0 if hd == h else 1, nfz[n], a, n))
                else:
                    rest.append((dn - dp, nfz[n], a, n))
            best.sort()
            rest.sort()
            prefs[u] = [(a, n) for _, _, a, n in best]
            others[u] = [(d, a, n) for d, _, a, n in rest]
        return prefs, others

    def commit(self, prefs: Prefs, others: Others) -> tuple[list[int], list[int]]:
        """The action and next cell of every UAV: first choices committed in rounds while safe, by a fixed
        priority, except that a UAV kept waiting 3 steps or more goes first (breaks corridor deadlocks); when
        none is safe, the lowest-priority UAV left gives way."""
        U, pos, stuck, parked = self.U, self.pos, self.stuck, self.parked
        choice = [IDLE] * U
        nxt = [-1] * U
        rank = {u: i for i, u in enumerate(self.prio)}
        undecided = sorted((u for u in self.prio if not parked[u]),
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
                        if safe_move(u, n, pos, nxt, undecided):
                            choice[u], nxt[u] = a, n
                            undecided.remove(u)
                            progress = True
                            break
            if not undecided:
                break
            self.give_way(undecided[-1], undecided, prefs, others, choice, nxt)
        return choice, nxt

    def give_way(self, u: int, undecided: list[int], prefs: Prefs, others: Others, choice: list[int],
                 nxt: list[int]) -> None:
        """UAV ``u`` yields: a declared hold (``WAIT``: a hover, or a stay against a wall or the border, not a
        collision), a sideways step or a step back; one pushed by another, or waiting 2 steps, moves before
        it waits. Boxed in, it pushes against a UAV that stays (the simulator counts a UAV collision)."""
        pos, hover, moves, nc = self.pos, self.hover, self.moves, self.sc.next_cell
        p = pos[u]
        pushed = any(prefs[v] and prefs[v][0][1] == p for v in undecided if v != u)
        side = [(a, n) for d, a, n in others[u] if d <= 0]
        back = [(a, n) for d, a, n in others[u] if d > 0]
        stay = [(WAIT, p)] if hover or any(nc[p, a] == p for a in moves) else []
        if pushed or self.stuck[u] >= 2:  # make room: any move before waiting in place
            options = side + back + stay
        else:
            options = (stay if hover else []) + side + stay + back
        undecided.remove(u)
        for a, n in options:
            if n == p or safe_move(u, n, pos, nxt, undecided):
                choice[u], nxt[u] = a, n
                break
        else:
            # boxed in: a hold that the simulator counts as a collision; the flight check repairs the plan
            choice[u], nxt[u] = WAIT, p
            self.forced += 1
        self.waits += 1
        if choice[u] == WAIT and not hover:
            self.bumps += 1

    def apply(self, choice: list[int], nxt: list[int]) -> None:
        """Make the committed moves: actions recorded, headings and positions updated, the cells seen covered."""
        head, fp, covered, HW = self.sc.action_heading, self.sc.footprint, self.covered, self.HW
        acts, stuck, pos, heading, parked = self.acts, self.stuck, self.pos, self.heading, self.parked
        n_new = 0
        for u in range(self.U):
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
                n_new += len(new)
        self.n_cov += n_new

    def result(self) -> Schedule:
        """The flown plan: IDLE only at the end (checked)."""
        U, acts = self.U, self.acts
        T = max((len(a) for a in acts), default=0)
        out = np.full((U, T), IDLE, np.int64)
        for u in range(U):
            out[u, :len(acts[u])] = acts[u]
        if not first_idle_ok(out):
            raise AssertionError("scheduler produced IDLE before the end of a plan")
        return Schedule(out, self.full_step, self.n_cov, self.waits, self.bumps, self.forced)
