"""Walks flown together without UAV collisions (:func:`fly`), for ``darp`` and the tours on blocks.

Each UAV follows its walk (a path of neighbouring cells), step by step; each step is one named step of
:class:`_Walks` over its small state: :meth:`~_Walks.land` (a walk done: land, or first park where no other
walk crosses), :meth:`~_Walks.round_landed` (a walk into a landed UAV goes round it), :meth:`~_Walks.commit`
(moves committed in rounds by priority under :func:`envs.graph.safe_move`; the lowest-priority UAV left
yields, :meth:`~_Walks.give_way`) and :meth:`~_Walks.apply`.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from envs.graph import MoveGraph, label, safe_move, shortest_path
from envs.sim import IDLE, WAIT


@dataclass
class Flight:
    """Walks flown together: actions and what happened on the way."""

    actions: np.ndarray  #: (U, T) int, IDLE only once a UAV's walk is done
    waits: int  #: steps some UAV held its cell or stepped aside for another
    forced: int  #: steps some UAV could neither move nor hold (the simulator counts a collision)


def fly(g: MoveGraph, starts: np.ndarray, walks: list[np.ndarray], limit: int) -> Flight:
    """Fly each UAV along its walk (a path of neighbouring cells), step by step, without UAV collisions:
    moves are committed in rounds (the longest walk first, a fixed order; a UAV held 3 steps or more goes
    first), a move only into a cell no committed UAV will occupy, that no undecided UAV stands on, never a
    swap. A UAV that cannot advance holds its cell (``WAIT``: a hover, or a stay where a wall or the border
    is next to it); one in the way of another, or with nowhere to hold, steps aside and comes back. A UAV
    whose walk is done lands (IDLE); a walk into a landed UAV goes round it."""
    f = _Walks(g, starts, walks)
    for _t in range(limit):
        f.land()
        if all(f.landed):
            break
        f.round_landed()
        f.apply(*f.commit())
    return f.result()


class _Walks:
    """The state of :func:`fly` and its steps (module docstring)."""

    def __init__(self, g: MoveGraph, starts: np.ndarray, walks: list[np.ndarray]):
        sc = g.sc
        self.g, self.U = g, len(starts)
        self.hover = [a for a in range(sc.n_actions) if sc.action_hover[a]]
        self.pos = [int(c) for c in starts]
        self.todo = [deque(int(c) for c in w) for w in walks]
        self.acts: list[list[int]] = [[] for _ in range(self.U)]
        self.landed = [False] * self.U
        self.stuck = [0] * self.U
        self.waits = self.forced = 0
        # a fixed priority, the longest walk first: no livelock
        self.rank = {u: i for i, u in enumerate(sorted(range(self.U), key=lambda v: (-len(walks[v]), v)))}

    def action(self, c: int, n: int) -> int:
        """The action that moves from ``c`` to its neighbour ``n``."""
        g = self.g
        for m, a in enumerate(g.moves):
            if g.nbr[c, m] == n:
                return a
        raise AssertionError("not a neighbour")

    def hold(self, c: int) -> int | None:
        """A declared hold at ``c``: a hover, or a stay against a wall or the border (None: none)."""
        return WAIT if self.hover or any(self.g.sc.next_cell[c, a] == c for a in self.g.moves) else None

    def land(self) -> None:
        """Walk done: land, unless on a cell another walk still crosses: park first (the nearest cell no other
        walk holds), or land here when there is nowhere to park (the others go round)."""
        g, U, pos, todo, landed = self.g, self.U, self.pos, self.todo, self.landed
        for u in range(U):
            if landed[u] or todo[u]:
                continue
            busy = {c for v in range(U) if v != u for c in todo[v]} | {pos[v] for v in range(U) if v != u}
            if pos[u] not in busy:
                landed[u] = True
                continue
            allowed = g.passable.copy()
            allowed[[pos[v] for v in range(U) if landed[v]]] = False
            _, d = label(g, pos[u], allowed)
            spots = [c for c in np.flatnonzero(d >= 0)[np.argsort(d[d >= 0], kind="stable")] if int(c) not in busy]
            way = shortest_path(g, pos[u], int(spots[0]), allowed) if spots else None
            if way:
                todo[u].extend(way)
            else:
                landed[u] = True

    def round_landed(self) -> None:
        """A walk into a landed UAV: skip its cell, go round it (when there is a way)."""
        g, todo = self.g, self.todo
        here = {self.pos[v] for v in range(self.U) if self.landed[v]}
        for u in range(self.U):
            if self.landed[u] or not todo[u] or todo[u][0] not in here:
                continue
            k = 0
            while k < len(todo[u]) and todo[u][k] in here:
                k += 1
            if k == len(todo[u]):
                todo[u].clear()
                continue
            allowed = g.passable.copy()
            allowed[list(here)] = False
            path = shortest_path(g, self.pos[u], todo[u][k], allowed)
            if path is not None:
                for _ in range(k + 1):
                    todo[u].popleft()
                todo[u].extendleft(reversed(path))

    def commit(self) -> tuple[list[int], list[int]]:
        """The action and next cell of every UAV: next cells of the walks committed in rounds while safe (a
        UAV held 3 steps or more first, then by rank); when none is safe, the lowest-priority one gives way."""
        U, pos, todo, landed, stuck = self.U, self.pos, self.todo, self.landed, self.stuck
        nxt = [pos[u] if landed[u] else -1 for u in range(U)]
        choice = [IDLE] * U
        undecided = sorted((u for u in range(U) if not landed[u] and todo[u]),
                           key=lambda u: (0 if stuck[u] >= 3 else 1, self.rank[u]))
        while undecided:
            progress = True
            while progress:
                progress = False
                for u in list(undecided):
                    n = todo[u][0]
                    if safe_move(u, n, pos, nxt, undecided):
                        choice[u], nxt[u] = self.action(pos[u], n), n
                        undecided.remove(u)
                        progress = True
            if not undecided:
                break
            self.give_way(undecided.pop(), undecided, choice, nxt)
        return choice, nxt

    def give_way(self, u: int, undecided: list[int], choice: list[int], nxt: list[int]) -> None:
        """UAV ``u`` yields: it holds its cell unless another wants it or it has waited 2 steps; else it steps
        aside, away from the cells the others want, and comes back (no side step: a hold, or, boxed in with
        nowhere to hold, a blocked move the simulator counts)."""
        g, U, pos, todo, landed = self.g, self.U, self.pos, self.todo, self.landed
        p = pos[u]
        pushed = any(todo[v] and todo[v][0] == p for v in range(U) if v != u and not landed[v])
        h = self.hold(p)
        if h is not None and not pushed and self.stuck[u] < 2:
            choice[u], nxt[u] = h, p
        else:
            side = [n for n in g.nbr[p] if n >= 0 and safe_move(u, int(n), pos, nxt, undecided)]
            wanted = {todo[v][0] for v in range(U) if v != u and not landed[v] and todo[v]}
            side.sort(key=lambda n: (int(n) in wanted, int(n)))
            if side:
                n = int(side[0])
                choice[u], nxt[u] = self.action(p, n), n
                todo[u].appendleft(p)
            elif h is not None:
                choice[u], nxt[u] = h, p
            else:  # boxed in: a hold the simulator counts as a collision; the flight check repairs the plan
                choice[u], nxt[u] = WAIT, p
                self.forced += 1
        self.waits += 1

    def apply(self, choice: list[int], nxt: list[int]) -> None:
        """Make the committed moves: actions recorded, walks advanced."""
        pos, todo = self.pos, self.todo
        for u in range(self.U):
            if self.landed[u]:
                self.acts[u].append(IDLE)
                continue
            n = nxt[u]
            self.acts[u].append(choice[u])
            self.stuck[u] = self.stuck[u] + 1 if n == pos[u] else 0
            if todo[u] and n == todo[u][0]:
                todo[u].popleft()
            pos[u] = n

    def result(self) -> Flight:
        """The flown actions, trailing columns where every UAV idles dropped (they carry nothing)."""
        U, acts = self.U, self.acts
        T = max((len(a) for a in acts), default=0)
        out = np.full((U, max(T, 1)), IDLE, np.int64)
        for u in range(U):
            out[u, : len(acts[u])] = acts[u]
        while out.shape[1] > 1 and (out[:, -1] == IDLE).all():
            out = out[:, :-1]
        return Flight(out, self.waits, self.forced)
