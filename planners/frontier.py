"""Planners that play on the team's belief map (``EnvConfig.sensing`` = a radius): ``frontier`` and the
belief form of ``greedy``. Both read only :meth:`CoverageSim.belief_codes` (what the UAVs have seen), the
coverage so far and the UAVs' cells; on a known map the belief is the truth.

``frontier``: multi-UAV frontier-based exploration (Yamauchi 1997) with coordinated assignment (Burgard et
al. 2005, "Coordinated multi-robot exploration"), for coverage. Every step and copy:

1. **targets**: every known free cell not yet covered, and every known passable cell one move from an unknown
   cell (an exploration frontier; with ``r >= 1`` a free one is always uncovered: a covered cell had a UAV on
   it, which revealed its neighbours);
2. **utility** of a target: 1 if it still needs covering, plus ``gain`` x the fraction of unknown cells in
   the sensor window round it (what a UAV there would reveal);
3. **cost**: a breadth-first search from each UAV through known free cells (known no-fly cells too when no
   target is reachable without them), in moves;
4. **coordinated assignment**: repeatedly the (UAV, target) pair with the highest ``utility - cost_weight x
   moves`` is fixed, then the utility of every target within ``spread`` cells (Chebyshev) of the chosen one
   is discounted linearly with distance (Burgard's visibility discount), so the next UAV goes elsewhere;
5. moves are committed in rounds as in ``greedy`` (no two UAVs ever meet).

``greedy`` on an unknown map: as on a known one (nearest unclaimed cell that may need covering, collisions
avoided), with every unknown cell treated as free and to be covered: optimistic paths through unknown
cells, corrected every step as the map is revealed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from envs.config import UNKNOWN
from envs.sim import CoverageSim
from planners.reference import GreedyPlanner, assign_nearest, bfs
from planners.settings import PlannerSettings, setting

FREE, NFZ, OBSTACLE = 0, 1, 2


class _BeliefMoves(GreedyPlanner):
    """The collision-free move commitment of :class:`GreedyPlanner`, with the fallback distances taken on the
    belief of the current decision (not the truth, not cached across steps)."""

    _allowed: np.ndarray | None = None

    def _dist_to(self, t: int) -> tuple[np.ndarray, np.ndarray]:
        if self._allowed is None:  # greedy on a known map: the truth, cached (planners/reference.py)
            return super()._dist_to(t)
        cache = self.__dict__.setdefault("_step_cache", {})
        if t not in cache:
            cache[t] = bfs(self.scenario, t, self._allowed)
        return cache[t]

    def _begin(self, allowed: np.ndarray) -> None:
        self._allowed = allowed
        self.__dict__["_step_cache"] = {}

    def _bfs_all(self, pos: np.ndarray, allowed: np.ndarray, todo: np.ndarray,
                 fallback: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """Each UAV's BFS through ``allowed``; a UAV that reaches none of ``todo`` that way searches again
        through ``fallback`` (no-fly cells too: a region reached only across a no-fly zone)."""
        dist, first = [], []
        for p in pos:
            a = allowed.copy()
            a[p] = True
            d, f = bfs(self.scenario, int(p), a)
            if len(todo) and (d[todo] < 0).all():
                a = fallback.copy()
                a[p] = True
                d, f = bfs(self.scenario, int(p), a)
            dist.append(d)
            first.append(f)
        return dist, first


class BeliefGreedyPlanner(_BeliefMoves):
    """``greedy`` (planners/reference.py) on known and unknown maps: on an unknown map, unknown cells count
    as free and to be covered."""

    name = "greedy"
    label = "Greedy (BFS)"
    sensing_modes = frozenset({"known", "radius"})

    def _act(self, sim: CoverageSim, state: Any) -> tuple[np.ndarray, Any]:
        if sim.belief is None:
            return super()._act(sim, state)
        out = np.zeros((sim.B, sim.U), np.int64)
        for b in range(sim.B):
            out[b] = self._decide_belief(sim.pos[b], sim.covered[b, : self.scenario.HW], sim.belief[b])
        return out, None

    def _decide_belief(self, pos: np.ndarray, covered: np.ndarray, bel: np.ndarray) -> np.ndarray:
        open_ = (bel == FREE) | (bel == UNKNOWN)
        todo = np.flatnonzero(((bel == FREE) & ~covered) | (bel == UNKNOWN))
        self._begin(open_ | (bel == NFZ))
        dist, first = self._bfs_all(pos, open_, todo, open_ | (bel == NFZ))
        target = assign_nearest(dist, todo)
        return self._commit(pos, target, dist, first)


@dataclass(frozen=True)
class FrontierSettings(PlannerSettings):
    """``frontier``'s settings (module docstring, steps 2-4)."""

    cost_weight: float = setting(0.25, "weight of a target's distance in moves against its utility", 0.0, 100.0)
    gain: float = setting(1.0, "utility per unit fraction of unknown cells in the sensor window round a target",
                          0.0, 100.0)
    spread: int = setting(6, "Chebyshev radius round a chosen target whose utilities are discounted (0: none)", 0,
                          64)


class FrontierPlanner(_BeliefMoves):
    """Coordinated multi-UAV frontier exploration and coverage on the belief map (module docstring)."""

    name = "frontier"
    label = "Frontier (coordinated)"
    sensing_modes = frozenset({"known", "radius"})
    Settings = FrontierSettings
    settings: FrontierSettings

    def __init__(self, config: Any, seed: int = 0, **params: Any):
        super().__init__(config, seed, **params)
        sc = self.scenario
        self._r = max(sc.sensing, 1)
        self._yy, self._xx = np.divmod(np.arange(sc.HW), sc.W)
        self._nb = np.where(sc.grid_nbrs >= 0, sc.grid_nbrs, sc.HW)

    def _act(self, sim: CoverageSim, state: Any) -> tuple[np.ndarray, Any]:
        out = np.zeros((sim.B, sim.U), np.int64)
        codes = sim.belief_codes()
        for b in range(sim.B):
            out[b] = self._decide_frontier(sim.pos[b], sim.covered[b, : self.scenario.HW], codes[b])
        return out, None

    def _window_unknown(self, unknown: np.ndarray) -> np.ndarray:
        """(HW,) fraction of unknown cells in the sensor window round every cell (an integral image)."""
        sc, r = self.scenario, self._r
        g = np.zeros((sc.H + 1, sc.W + 1))
        g[1:, 1:] = unknown.reshape(sc.H, sc.W).cumsum(0).cumsum(1)
        y0, y1 = np.clip(self._yy - r, 0, sc.H), np.clip(self._yy + r + 1, 0, sc.H)
        x0, x1 = np.clip(self._xx - r, 0, sc.W), np.clip(self._xx + r + 1, 0, sc.W)
        n = g[y1, x1] - g[y0, x1] - g[y1, x0] + g[y0, x0]
        return n / (2 * r + 1) ** 2

    def _decide_frontier(self, pos: np.ndarray, covered: np.ndarray, bel: np.ndarray) -> np.ndarray:
        U = len(pos)
        free, nfz, unknown = bel == FREE, bel == NFZ, bel == UNKNOWN
        unk_ext = np.append(unknown, False)
        near_unknown = unk_ext[self._nb].any(1)
        need = free & ~covered
        is_target = need | ((free | nfz) & near_unknown)
        todo = np.flatnonzero(is_target)
        self._begin(free | nfz)
        dist, first = self._bfs_all(pos, free, todo, free | nfz)
        target = np.full(U, -1, np.int64)
        if len(todo):
            util = need[todo] + self.settings.gain * self._window_unknown(unknown)[todo]
            D = np.array([d[todo] for d in dist], np.float64)
            D[D < 0] = np.inf
            ty, tx = self._yy[todo], self._xx[todo]
            spread = self.settings.spread
            free_u = np.ones(U, bool)
            taken = np.zeros(len(todo), bool)
            for _ in range(min(U, len(todo))):  # Burgard: best (utility - cost) pair, then discount
                score = util[None, :] - self.settings.cost_weight * D
                score[~free_u] = -np.inf
                score[:, taken] = -np.inf
                u, c = (int(v) for v in np.unravel_index(int(np.argmax(score)), score.shape))
                if not np.isfinite(score[u, c]):
                    break
                target[u], free_u[u], taken[c] = todo[c], False, True
                if spread > 0:
                    cheb = np.maximum(abs(ty - ty[c]), abs(tx - tx[c]))
                    util = util * (1.0 - np.clip(1.0 - cheb / (spread + 1.0), 0.0, 1.0))
            for u in map(int, np.flatnonzero(target < 0)):  # nothing of its own left: the nearest anyway
                if np.isfinite(D[u]).any():
                    target[u] = todo[int(np.argmin(D[u]))]
        return self._commit(pos, target, dist, first)
