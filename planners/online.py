"""Receding-horizon forms of the tour planners for unknown maps: ``ga_online``, ``moead_online`` and
``boustrophedon_online``.

They wrap :class:`planners.ga.GAPlanner`, :class:`planners.moead.MOEADPlanner` and
:class:`planners.classical.BoustrophedonPlanner` unchanged and feed them the *belief* instead of the true
map. Per copy:

1. **plan** on the planning map: known obstacles and no-fly cells as known, every unknown cell free and to
   be covered, cells already covered passable but no longer targets, cells no UAV can reach in the belief
   (an unknown pocket walled in by known obstacles) left out; the UAVs start where they are, and the step
   limit is what is left of the episode's;
2. **fly** the plan's actions;
3. **replan** before a step when the belief has changed a planned path (a cell of any UAV's remaining path,
   planned as free, is now a known obstacle or no-fly cell), when a UAV is not where the plan put it, or
   when the plan ends before the map is covered.

Every plan and replan runs inside :meth:`Planner.act`, so it is timed into the decision time;
``timings.plan_s`` holds the mean time of one (re)plan and ``info["replans"]`` their count. On a known map
the belief is the truth and the first plan is flown to the end (no replan is ever needed).
"""

from __future__ import annotations

import time
from typing import Any, ClassVar

import numpy as np

from envs.graph import reachable
from envs.maps import GridMap
from envs.sim import IDLE, CoverageSim, Scenario
from planners.base import OfflinePlanner, Planner
from planners.settings import PlannerSettings, defaults_of

OBSTACLE, NFZ = 2, 1


class _Plan:
    """One copy's plan: actions (U, T) from step ``t0``, the cells they visit (U, T + 1), and the belief
    codes they were planned on."""

    def __init__(self, actions: np.ndarray, cells: np.ndarray, t0: int, codes: np.ndarray):
        self.actions, self.cells, self.t0, self.codes = actions, cells, t0, codes


class OnlineTourPlanner(Planner):
    """A tour planner (``inner``) replanned on the belief map (module docstring)."""

    inner: ClassVar[type[OfflinePlanner]]
    sensing_modes = frozenset({"known", "radius"})
    #: generations of every (re)plan unless the settings or ``fit(budget)`` say otherwise: a replan is paid
    #: for in decision time, so it is smaller than the offline planner's one plan
    online_generations: ClassVar[int] = 30

    def __init__(self, config: Any, seed: int = 0, **params: Any):
        super().__init__(config, seed, **params)
        settings = dict(params)
        if self._has_generations() and "generations" not in params:
            settings["generations"] = self.online_generations
        # the inner planner is built on the known form of the task only to hold its settings; every plan it
        # makes is on a planning scenario built from the belief (its ``scenario`` is replaced each time)
        self.inner_planner = self.inner(config.replace(sensing="known"), seed=seed, **settings)
        self.info["replans"] = 0

    @classmethod
    def check_settings(cls, params: dict[str, Any]) -> PlannerSettings:
        return cls.inner.check_settings(params)  # refused in the inner planner's name, as it plans

    @classmethod
    def _has_generations(cls) -> bool:
        return "generations" in defaults_of(cls.inner.Settings)

    def _fit(self, budget: int | None) -> None:
        if budget is not None and self._has_generations():
            inner = self.inner_planner
            inner.settings = inner.settings.updated(generations=int(budget))

    # ---- the planning map -------------------------------------------------------------------------
    def planning_scenario(self, codes: np.ndarray, covered: np.ndarray, pos: np.ndarray,
                          steps_left: int) -> Scenario:
        """The task as the team knows it (module docstring, step 1) for UAVs on ``pos``."""
        sc = self.scenario
        obstacle = codes == OBSTACLE
        reach = self._reachable(~obstacle, pos)
        obstacle |= ~reach
        nfz = (codes == NFZ) & ~obstacle
        starts = tuple((int(p) // sc.W, int(p) % sc.W) for p in pos)
        grid = GridMap(name="belief", obstacle=obstacle.reshape(sc.H, sc.W), nfz=nfz.reshape(sc.H, sc.W),
                       starts=starts, source="belief")
        cfg = self.config.replace(sensing="known", i_max=max(1, int(steps_left)), starts="map")
        plan_sc = Scenario(cfg, grid)
        plan_sc.coverable = plan_sc.coverable & ~covered  # covered cells: passable, no longer targets
        plan_sc.n_coverable = int(plan_sc.coverable.sum())
        plan_sc._build_footprint()
        return plan_sc

    def _reachable(self, passable: np.ndarray, pos: np.ndarray) -> np.ndarray:
        return reachable(self.scenario.grid_nbrs, passable, pos)

    # ---- acting -----------------------------------------------------------------------------------
    def _reset(self, sim: CoverageSim) -> Any:
        return [None] * sim.B

    def _act(self, sim: CoverageSim, state: Any) -> tuple[np.ndarray, Any]:
        if state is None or len(state) != sim.B:
            state = self._reset(sim)
        codes = sim.belief_codes()
        out = np.full((sim.B, sim.U), IDLE, np.int64)
        for b in range(sim.B):
            plan = state[b]
            t = int(sim.t[b])
            if plan is None or plan.t0 > t or self._stale(plan, t, sim.pos[b], codes[b]):
                plan = state[b] = self._replan(sim, b, codes[b])
            k = t - plan.t0
            if k < plan.actions.shape[1]:
                out[b] = plan.actions[:, k]
        return out, state

    def _stale(self, plan: _Plan, t: int, pos: np.ndarray, codes: np.ndarray) -> bool:
        k = t - plan.t0
        if k >= plan.actions.shape[1] or (plan.actions[:, k:] == IDLE).all():
            return True  # the plan is over and the map is not covered yet (or the episode would have ended)
        if not np.array_equal(plan.cells[:, k], pos):
            return True
        if codes is plan.codes:
            return False
        ahead = plan.cells[:, k:].ravel()
        return bool(((codes[ahead] != plan.codes[ahead]) & (codes[ahead] != 0)).any())

    def _replan(self, sim: CoverageSim, b: int, codes: np.ndarray) -> _Plan:
        sc = self.scenario
        t = int(sim.t[b])
        t0 = time.perf_counter()
        plan_sc = self.planning_scenario(codes, sim.covered[b, : sc.HW], sim.pos[b], sc.i_max - t)
        inner = self.inner_planner
        inner.scenario = plan_sc
        if hasattr(inner, "_models"):
            inner._models.clear()  # the GA caches its tour model per starts: a new map each time
        actions = np.asarray(inner._plan(np.asarray(sim.pos[b], np.int64)), np.int64)
        self.timings.plan_s_total += time.perf_counter() - t0
        self.timings.n_plans += 1
        self.info["replans"] += 1
        if actions.ndim != 2 or actions.shape[1] == 0:
            actions = np.full((sim.U, 1), IDLE, np.int64)
        cells = np.empty((sim.U, actions.shape[1] + 1), np.int64)
        cells[:, 0] = sim.pos[b]
        for k in range(actions.shape[1]):
            cells[:, k + 1] = plan_sc.next_cell[cells[:, k], actions[:, k]]
        return _Plan(actions, cells, t, codes.copy() if sim.belief is not None else codes)


def _online(inner_cls: type[OfflinePlanner], name: str, label: str, generations: int) -> type[OnlineTourPlanner]:
    # the inner planner's settings dataclass (docs and all)
    cls = type(f"{inner_cls.__name__}Online", (OnlineTourPlanner,), {
        "__doc__": f"{inner_cls.__name__} replanned on the belief map (receding horizon; planners/online.py).",
        "__module__": __name__, "name": name, "label": label, "inner": inner_cls, "Settings": inner_cls.Settings,
        "max_budget": inner_cls.max_budget, "online_generations": generations})
    return cls


def _ga() -> type[OfflinePlanner]:
    from planners.ga import GAPlanner

    return GAPlanner


def _moead() -> type[OfflinePlanner]:
    from planners.moead import MOEADPlanner

    return MOEADPlanner


def _boustrophedon() -> type[OfflinePlanner]:
    from planners.classical import BoustrophedonPlanner

    return BoustrophedonPlanner


GAOnlinePlanner = _online(_ga(), "ga_online", "GA online (receding horizon)", 30)
MOEADOnlinePlanner = _online(_moead(), "moead_online", "MOEA/D online (receding horizon)", 40)
BoustrophedonOnlinePlanner = _online(_boustrophedon(), "boustrophedon_online",
                                     "Boustrophedon online (receding horizon)", 0)
