"""Multi-UAV coverage as a PettingZoo ``ParallelEnv``.

=================  ====================================================================================
agents             ``uav_0`` ... ``uav_{n-1}`` (fixed; all leave together when the episode ends)
actions            ``Discrete(4|5|8)``: N, E, S, W (+ HOVER) (+ NE, SE, SW, NW)
observation        ``Box(0, 2, (4, h, w), uint8)``: obstacles/NFZ (2/1), self, other UAVs, covered
                   cells; ``view="full"`` is the whole map, ``view="ego"`` a window centred on the UAV;
                   ``frontier=True`` adds a fifth channel, moves to the nearest uncovered cell (high 63)
rewards            per UAV, the reward kind of the config (``T1``, ``T2``, ``T3`` or ``shaped``)
termination        every coverable cell covered; truncation at ``i_max`` steps
infos              ``{}`` during the episode; at its end each agent's info holds ``"metrics"``
=================  ====================================================================================

``from envs import parallel_env; env = parallel_env(map="E1", n_uavs=3, actions=4)``.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from pettingzoo import ParallelEnv

from envs.config import EnvConfig
from envs.sim import ACTION_NAMES, CoverageSim, Scenario


class CoverageParallelEnv(ParallelEnv):
    metadata = {"name": "uav_coverage_v0", "render_modes": ["rgb_array", "ansi"], "render_fps": 4}

    def __init__(self, map: str = "E1", n_uavs: int = 3, render_mode: str | None = None, **kwargs: Any):
        if isinstance(kwargs.get("reward"), str):
            kind = kwargs.pop("reward")
            cfg = EnvConfig(map=map, n_uavs=n_uavs, **kwargs).replace(reward=kind)
        else:
            cfg = EnvConfig(map=map, n_uavs=n_uavs, **kwargs)
        self.config = cfg
        self.scenario = Scenario(cfg)
        self.sim = CoverageSim(self.scenario, 1, seed=None)
        self.render_mode = render_mode
        self.possible_agents = [f"uav_{i}" for i in range(n_uavs)]
        self.agents: list[str] = []
        shape = self.sim.observation_shape()
        self._obs_space = gymnasium.spaces.Box(0, self.scenario.observation_high, shape, np.uint8)
        self._act_space = gymnasium.spaces.Discrete(cfg.actions)
        self.action_names = ACTION_NAMES[cfg.actions]

    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        return self._obs_space

    def action_space(self, agent: str) -> gymnasium.spaces.Discrete:
        return self._act_space

    def _obs_dict(self) -> dict[str, np.ndarray]:
        obs = self.sim.observe()[0]
        return {a: obs[i] for i, a in enumerate(self.possible_agents)}

    def reset(self, seed: int | None = None, options: dict | None = None):  # type: ignore[override]
        if seed is not None:
            self._obs_space.seed(seed)
            self._act_space.seed(seed)
        self.sim.reset(seed=seed)
        self.agents = list(self.possible_agents)
        return self._obs_dict(), {a: {} for a in self.agents}

    def step(self, actions: dict[str, int]):  # type: ignore[override]
        if not self.agents:
            raise RuntimeError("step() called on a finished episode; call reset()")
        a = np.array([[int(actions[ag]) for ag in self.possible_agents]])
        res = self.sim.step(a)
        obs = self._obs_dict()
        rew = {ag: float(res.reward[0, i]) for i, ag in enumerate(self.possible_agents)}
        term = {ag: bool(res.terminated[0]) for ag in self.possible_agents}
        trunc = {ag: bool(res.truncated[0]) for ag in self.possible_agents}
        infos: dict[str, dict[str, Any]] = {ag: {} for ag in self.possible_agents}
        if res.done[0]:
            m = self.sim.episode_metrics(0).to_dict()
            for ag in self.possible_agents:
                infos[ag]["metrics"] = m
            self.agents = []
        return obs, rew, term, trunc, infos

    def state(self) -> np.ndarray:
        """The global state: the first UAV's full image with all UAVs in channel 1."""
        obs = self.sim.observe("full")[0]
        st = obs[0].copy()
        st[1] = obs[:, 1].max(0)
        st[2] = 0
        return st

    def render(self) -> np.ndarray | str | None:
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode")
            return None
        from bench.render import frame_ansi, frame_rgb

        if self.render_mode == "ansi":
            return frame_ansi(self.sim)
        return frame_rgb(self.sim)

    def close(self) -> None:
        pass
