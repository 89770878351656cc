"""``nearest``: every UAV flies, by breadth-first search, to the nearest uncovered cell no teammate has
claimed this step; where a teammate is in the way it takes another free step, else holds.

A template for a uavbench plug-in: one :class:`planners.Planner` subclass with typed settings, declared by
entry point in ``pyproject.toml``."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from envs.sim import WAIT, CoverageSim
from planners import Planner
from planners.settings import PlannerSettings, setting


@dataclass(frozen=True)
class NearestSettings(PlannerSettings):
    avoid_nfz: bool = setting(True, "fly around no-fly zones while an uncovered cell is reachable without them")
    claim: bool = setting(True, "a UAV does not head for a cell a teammate heads for this step")


class NearestPlanner(Planner):
    """Nearest unclaimed uncovered cell by BFS; never a step into a teammate's cell (now or next)."""

    name = "nearest"  # must equal the entry point's name
    label = "Nearest cell (plug-in)"
    Settings = NearestSettings
    settings: NearestSettings

    def _act(self, sim: CoverageSim, state: Any) -> tuple[np.ndarray, Any]:
        out = np.full((sim.B, sim.U), WAIT, np.int64)
        for b in range(sim.B):
            out[b] = self._decide(sim.pos[b], sim.covered[b, : self.scenario.HW])
        return out, None

    def _decide(self, pos: np.ndarray, covered: np.ndarray) -> np.ndarray:
        sc = self.scenario
        todo = sc.coverable & ~covered
        claimed: set[int] = set()
        occupied = {int(p) for p in pos}  # cells a UAV stands on or steps into this step
        actions = np.full(len(pos), WAIT, np.int64)
        for u, p in enumerate(int(x) for x in pos):
            first = None
            ways = ([~sc.obstacle & ~sc.nfz] if self.settings.avoid_nfz else []) + [~sc.obstacle]
            # no unclaimed cell left: the nearest claimed one (a UAV idle in a corridor would block the way)
            for allowed, taken in [(w, claimed) for w in ways] + [(w, set()) for w in ways]:
                first = self._first_move(p, allowed, todo, taken)
                if first is not None:
                    break
            if first is None:
                continue
            action, target = first
            # its path's step first; where a teammate is in the way, any other free step (two UAVs that
            # face each other in a corridor would otherwise both wait for ever)
            for a in [action] + [a for a in range(sc.n_actions) if sc.action_moves[a] and a != action]:
                nxt = int(sc.next_cell[p, a])
                if nxt != p and nxt not in occupied:
                    actions[u] = a
                    occupied.discard(p)
                    occupied.add(nxt)
                    break
            if self.settings.claim:
                claimed.add(target)
        return actions

    def _first_move(self, start: int, allowed: np.ndarray, todo: np.ndarray,
                    claimed: set[int]) -> tuple[int, int] | None:
        """(the first action of a shortest path to the nearest unclaimed uncovered cell, that cell), or None."""
        sc = self.scenario
        moves = [a for a in range(sc.n_actions) if sc.action_moves[a]]
        first = {start: -1}
        queue = deque([start])
        while queue:
            c = queue.popleft()
            if c != start and todo[c] and c not in claimed:
                return first[c], c
            for a in moves:
                n = int(sc.next_cell[c, a])
                if n != c and n not in first and (allowed[n] or n == start):
                    first[n] = a if c == start else first[c]
                    queue.append(n)
        return None
