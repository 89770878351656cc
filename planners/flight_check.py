"""The one flight rule of every offline plan: what a planner schedules is what the simulator flies.

:func:`valid_flight` flies a plan in the simulator itself (:func:`envs.rollout.rollout`, the rules every
planner is measured by). A plan that flies without a UAV or an obstacle collision is kept as it is. One that
collides (a boxed-in UAV of the tour scheduler, a forced move of the walks) would leave its plan at the first
collision and fly the rest from the wrong cells; it is *repaired* before it is flown: each UAV's path as
planned (its actions flown alone, :func:`intended_paths`) is re-timed by :func:`retime`, prioritized planning
over a reservation table of (step, cell) with the simulator's conflict rule (two UAVs on one cell, or a swap):
UAVs are timed one after the other (the longest path first), each follows its own cells and, where the next
one is taken, a search in space and time (holds only where the simulator allows a stay, side steps) finds the
earliest way on around the UAVs timed before it; one that cannot get on is moved to the front and the timing
starts again. The repaired plan covers the cells the plan covered and is flown again to check it; a plan that
still cannot be flown cleanly raises :class:`FlightError` (one line), never flown silently.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from envs.config import EnvConfig
from envs.rollout import rollout
from envs.sim import IDLE, WAIT, CoverageSim, Scenario
from planners.tours.flown import Schedule


class FlightError(ValueError):
    """A plan that cannot be flown as planned (and could not be repaired): the one-line reason."""


@dataclass
class Flown:
    """A plan checked in the simulator: the actions to fly and what flying them gives."""

    actions: np.ndarray  #: (U, T) the plan flown (repaired when ``repaired``)
    full_step: int | None  #: the step of full coverage when flown (None: not reached by the step limit)
    coverage: float  #: the fraction of coverable cells covered
    waits: int  #: declared holds
    repaired: bool  #: the plan as given collided and was re-timed

    @property
    def makespan(self) -> float:
        """The full-coverage step (infinite when not reached): the key planners rank their candidates by."""
        return float(self.full_step) if self.full_step is not None else float("inf")


def valid_flight(sc: Scenario, starts: np.ndarray, actions: np.ndarray, what: str = "plan") -> Flown:
    """Fly ``actions`` from ``starts``; with a collision, repair the plan (module docstring) and fly it again.
    Raises :class:`FlightError` when no collision-free flight of the plan is found."""
    actions = np.asarray(actions, np.int64)
    cells = [int(c) for c in starts]
    m = rollout(sc, actions, cells)
    if m.collisions_uav == 0 and m.collisions_obstacle == 0:
        return Flown(actions, m.full_coverage_step, m.coverage, m.waits, False)
    fixed = retime(sc, starts, intended_paths(sc, starts, actions))
    if fixed is not None:
        r = rollout(sc, fixed, cells)
        # the repaired plan crosses every cell the plan crossed (coverage is lost only to the step limit)
        if r.collisions_uav == 0 and r.collisions_obstacle == 0:
            return Flown(fixed, r.full_coverage_step, r.coverage, r.waits, True)
    raise FlightError(f"{what}: flown as planned it collides ({m.collisions_uav} UAV, {m.collisions_obstacle} "
                      f"obstacle collisions) and no collision-free timing of its paths was found")


def intended_paths(sc: Scenario, starts: np.ndarray, actions: np.ndarray) -> list[list[int]]:
    """Each UAV's cell at every step as planned: its actions flown alone (a blocked move, a hold and ``IDLE``
    stay), from its start up to its last move (then it has landed)."""
    out = []
    nc = sc.next_cell
    for u in range(len(starts)):
        p = int(starts[u])
        traj = [p]
        last = 0
        for a in actions[u]:
            n = int(nc[p, int(a)])
            traj.append(n)
            if n != p:
                last = len(traj)
            p = n
        out.append(traj[: max(last, 1)])
    return out


def retime(sc: Scenario, starts: np.ndarray, plans: list[list[int]], tries: int | None = None) -> np.ndarray | None:
    """A collision-free (U, T) action array flying each UAV through the cells of ``plans[u]`` (its cell at
    every step as planned) in order, as close to the plan's timing as the others allow (module docstring)."""
    U = len(plans)
    order = sorted(range(U), key=lambda u: (-len(plans[u]), u))
    for _ in range(tries if tries is not None else min(U, 8) + 1):
        timed = _Reservations(sc, plans)
        failed = next((u for u in order if not timed.time(u, plans[u])), None)
        if failed is None:
            return timed.actions()
        order.remove(failed)
        order.insert(0, failed)
    return None


class _Reservations:
    """The (step, cell) held by the UAVs timed so far (*hard*: never entered) and by the plans of those not
    timed yet (*soft*: kept clear when possible); a landed UAV holds its cell for good."""

    def __init__(self, sc: Scenario, plans: list[list[int]]):
        self.sc = sc
        self.U = len(plans)
        hover = bool(sc.action_hover.any())
        self.moves = [a for a in range(sc.n_actions) if sc.action_moves[a]]
        self.next = np.ascontiguousarray(sc.next_cell[:, self.moves], np.int64)
        self.nbrs = [tuple(sorted({n for n in row if n != c})) for c, row in enumerate(self.next.tolist())]
        #: a UAV may hold here without a collision (a hover, or a stay against a wall or the border)
        self.holdable = np.full(sc.HW, True) if hover else ~sc.blocked[:, WAIT]
        self.occ: dict[tuple[int, int], int] = {}  # hard: (step, cell) -> UAV
        self.landed: dict[int, int] = {}  # hard: cell -> the step from which a landed UAV holds it
        self.last = np.full(sc.HW, -1, np.int64)  # the last step a cell is held hard (landed: a large number)
        self.soft: dict[tuple[int, int], int] = {}  # the plans not timed yet: (step, cell) -> UAV
        self.soft_landed: dict[int, tuple[int, int]] = {}  # cell -> (step, UAV)
        for u, plan in enumerate(plans):
            for t, c in enumerate(plan):
                self.soft[(t, c)] = u
            self.soft_landed[plan[-1]] = (len(plan) - 1, u)
        self.plans = plans
        self.traj: dict[int, list[int]] = {}
        self.t_end = max(len(p) for p in plans)  # the last step any reservation changes
        self.horizon = 4 * (sc.H + sc.W) + 64

    # ---- the rule ---------------------------------------------------------------------------------
    def taken(self, t: int, c: int, soft: bool) -> bool:
        """Is cell ``c`` held at step ``t`` (hard, or soft too)?"""
        s = self.landed.get(c)
        if (t, c) in self.occ or (s is not None and s <= t):
            return True
        if soft:
            ls = self.soft_landed.get(c)
            return (t, c) in self.soft or (ls is not None and ls[0] <= t)
        return False

    def can_step(self, t: int, p: int, n: int, soft: bool = False) -> bool:
        """May a UAV on ``p`` at step ``t`` be on ``n`` at ``t + 1`` (``n == p``: a hold)?"""
        if self.taken(t + 1, n, soft):
            return False
        if n == p:
            return bool(self.holdable[p])
        v = self.occ.get((t, n))
        if v is not None and self.occ.get((t + 1, p)) == v:
            return False  # a swap
        if soft:
            v = self.soft.get((t, n))
            return v is None or self.soft.get((t + 1, p)) != v
        return True

    def way_on(self, t: int, c: int, soft: bool = False) -> bool:
        """From ``c`` at step ``t`` is some next step possible (a UAV is never left boxed in)?"""
        return self.can_step(t, c, c, soft) or any(self.can_step(t, c, n, soft) for n in self.nbrs[c])

    # ---- timing one UAV -----------------------------------------------------------------------------
    def time(self, u: int, plan: list[int]) -> bool:
        """Time UAV ``u`` through the cells of ``plan``; reserve its trajectory (False: it cannot)."""
        self.unplan(u)
        traj = [plan[0]]
        for k in range(1, len(plan)):
            n = plan[k]
            t, p = len(traj) - 1, traj[-1]
            if n == p:  # a hold of the plan: kept where it is allowed and clear, else dropped
                if self.can_step(t, p, p, True):
                    traj.append(p)
                continue
            s = self.landed.get(n)
            if s is not None and s <= t + 1:
                continue  # a landed UAV is on it: seen already, go round
            if n in self.nbrs[p] and self.can_step(t, p, n, True) and self.way_on(t + 1, n, True):
                traj.append(n)
                continue
            if n in self.nbrs[p] and self.can_step(t, p, n) and self.way_on(t + 1, n):
                traj.append(n)
                continue
            seg = self.search(t, p, lambda c, _t, n=n: c == n)
            if seg is None:
                return False
            traj.extend(seg)
        # landing: the cell must stay free from now on, else park where nobody comes any more
        t, p = len(traj) - 1, traj[-1]
        if self.last[p] > t or self.taken(t + 1, p, False):
            seg = self.search(t, p, lambda c, tt: self.last[c] <= tt and c not in self.landed)
            if seg is None:
                return False
            traj.extend(seg)
        self.reserve(u, traj)
        return True

    def unplan(self, u: int) -> None:
        """Drop the soft reservations of ``u``'s plan (it is being timed)."""
        plan = self.plans[u]
        for t, c in enumerate(plan):
            if self.soft.get((t, c)) == u:
                del self.soft[(t, c)]
        if self.soft_landed.get(plan[-1], (0, -1))[1] == u:
            del self.soft_landed[plan[-1]]

    def search(self, t0: int, p: int, goal) -> list[int] | None:  # type: ignore[no-untyped-def]
        """The earliest way from ``p`` at step ``t0`` to a cell where ``goal(cell, step)`` holds and some next
        step is possible, around the hard reservations: a breadth-first search over (step, cell) with holds;
        the cells after ``p``."""
        layer = {p: -1}
        layers = [layer]
        for t in range(t0, t0 + self.horizon):
            nxt: dict[int, int] = {}
            for c in layer:
                if self.can_step(t, c, c):
                    nxt.setdefault(c, c)
                for n in self.nbrs[c]:
                    if n not in nxt and self.can_step(t, c, n):
                        nxt[n] = c
            if not nxt or (t > self.t_end and nxt.keys() == layer.keys()):
                return None  # boxed in, or nothing will change any more
            layers.append(nxt)
            hit = [c for c in nxt if goal(c, t + 1) and self.way_on(t + 1, c)]
            if hit:
                c = min(hit)
                out = [c]
                for lay in reversed(layers[2:]):
                    c = lay[c]
                    out.append(c)
                out.reverse()
                return out
            layer = nxt
        return None

    def reserve(self, u: int, traj: list[int]) -> None:
        """Hold the cells of ``traj`` step by step, its last cell for good."""
        for t, c in enumerate(traj):
            self.occ[(t, c)] = u
            self.last[c] = max(self.last[c], t)
        end = traj[-1]
        self.landed[end] = len(traj) - 1
        self.last[end] = 1 << 40
        self.traj[u] = traj
        self.t_end = max(self.t_end, len(traj))

    def actions(self) -> np.ndarray:
        """The (U, T) actions of the trajectories: a move, ``WAIT`` for a hold, ``IDLE`` once landed."""
        T = max(len(tr) for tr in self.traj.values()) - 1
        out = np.full((self.U, max(T, 1)), IDLE, np.int64)
        for u, tr in self.traj.items():
            for t in range(len(tr) - 1):
                p, n = tr[t], tr[t + 1]
                if n == p:
                    out[u, t] = WAIT
                else:
                    m = int(np.flatnonzero(self.next[p] == n)[0])
                    out[u, t] = self.moves[m]
        return out


def check_schedule(sc: Scenario, starts: np.ndarray, sch: Schedule) -> Schedule:
    """``sch`` as the simulator flies it (repaired where it collides, :func:`valid_flight`): its actions,
    full-coverage step and waits replaced; one that cannot be flown cleanly is never reached first (its full
    step None, counted forced)."""
    try:
        f = valid_flight(sc, starts, sch.actions)
    except FlightError:
        sch.full_step, sch.forced = None, max(sch.forced, 1)
        return sch
    sch.actions, sch.full_step, sch.waits, sch.forced, sch.repaired = f.actions, f.full_step, f.waits, 0, f.repaired
    sch.covered = int(round(f.coverage * sc.n_coverable))
    return sch


def greedy_schedule(config: EnvConfig, starts: np.ndarray) -> Schedule | None:
    """The ``greedy`` planner's own flight from ``starts`` (its episode on the known map, as a plan), checked
    like any plan (None: it cannot be flown cleanly); the search planners fly it when it covers sooner."""
    from planners.registry import make_planner

    planner = make_planner("greedy", config)
    sim = CoverageSim(planner.scenario, 1)
    sim.reset(starts=np.asarray(starts, np.int64))
    state = planner.reset(sim)
    acts = []
    while True:
        a, state = planner.act(sim, state)
        acts.append(a[0])
        if sim.step(a).done[0]:
            break
    sch = Schedule(np.stack(acts, 1), None, 0, 0, 0, 0)
    sch = check_schedule(planner.scenario, starts, sch)
    return sch if sch.forced == 0 else None
