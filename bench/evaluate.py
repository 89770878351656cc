"""Evaluation: run a planner for K episodes in the shared simulator and summarise the metrics."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from envs.maps import REACHABLE_PREFIX, load_map
from envs.metrics import EpisodeMetrics, summarize
from envs.sim import CoverageSim
from planners.base import Planner


@dataclass
class EvalResult:
    planner: str
    map: str
    n_uavs: int
    actions: int
    seed: int
    episodes: list[EpisodeMetrics]
    decision_ms: float
    plan_s: float
    fit_s: float
    info: dict[str, Any] = field(default_factory=dict)
    #: the first, untimed-in-``decision_ms`` decision (compilation, lazily built actors, caches)
    warmup_ms: float = 0.0

    def summary(self) -> dict[str, Any]:
        """The flat record ``uavbench evaluate --json`` prints."""
        out: dict[str, Any] = {"planner": self.planner, "map": self.map, "n_uavs": self.n_uavs,
                               "actions": self.actions, "seed": self.seed, "episodes": len(self.episodes)}
        out.update(summarize(self.episodes))
        out.update(decision_ms=self.decision_ms, warmup_ms=self.warmup_ms, plan_s=self.plan_s, fit_s=self.fit_s)
        out.update(self.info)
        if self.map.startswith(REACHABLE_PREFIX):  # unreachable = "ignore": coverage is over the reachable part
            out["unreachable_cells"] = load_map(self.map).dropped
        return out


def episode_seeds(seed: int, episodes: int) -> list[int]:
    """Independent per-episode seeds derived from one seed."""
    return [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(seed).spawn(episodes)]


def warm_up(planner: Planner, sim: CoverageSim, seed: int) -> float:
    """One decision that pays the one-off costs (numba compilation, the exported actor, caches) and is
    kept out of the planner's decision timings; returns its wall time in ms. The planner's generator is
    restored after it, so the evaluated episodes are those a cold run would give."""
    t = planner.timings
    sim.reset(seed=seed)
    state = planner.reset(sim)  # planning (offline planners) happens here and stays timed as planning
    d0, n0 = t.decision_s_total, t.n_decisions
    rng_state = planner.rng.bit_generator.state
    t0 = time.perf_counter()
    planner.act(sim, state)
    ms = 1e3 * (time.perf_counter() - t0)
    planner.rng.bit_generator.state = rng_state
    t.decision_s_total, t.n_decisions = d0, n0
    return ms


def evaluate(planner: Planner, episodes: int = 10, seed: int = 0, warmup: bool = True) -> EvalResult:
    """Run ``episodes`` episodes of ``planner`` (one copy at a time, so ``decision_ms`` is the latency of
    one joint decision) and return every episode's metrics with the planner's timings. With ``warmup``, a
    first decision pays the one-off costs outside ``decision_ms`` (reported as ``warmup_ms``)."""
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    sim = CoverageSim(planner.scenario, 1)
    seeds = episode_seeds(seed, episodes)
    warm = warm_up(planner, sim, seeds[0]) if warmup else 0.0
    out = []
    for s in seeds:
        sim.reset(seed=s)
        state = planner.reset(sim)
        while True:
            actions, state = planner.act(sim, state)
            if sim.step(actions).done[0]:
                break
        out.append(sim.episode_metrics(0))
    t = planner.timings
    cfg = planner.config
    return EvalResult(planner.name, cfg.map, cfg.n_uavs, cfg.actions, seed, out, t.decision_ms, t.plan_s,
                      t.fit_s, dict(planner.info), warm)
