"""A single-agent Gymnasium view of the task for one central controller: the joint action of all UAVs
(``MultiDiscrete``) and all UAVs' images stacked. Used to run SB3's ``check_env`` on the simulator and by
anyone who wants a plain ``gymnasium.Env``."""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np

from envs.config import EnvConfig
from envs.sim import CoverageSim, Scenario


class CoverageEnv(gymnasium.Env):
    metadata = {"render_modes": ["rgb_array", "ansi"], "render_fps": 4}

    def __init__(self, config: EnvConfig | None = None, render_mode: str | None = None):
        self.config = config or EnvConfig()
        self.sim = CoverageSim(Scenario(self.config), 1)
        c, h, w = self.sim.observation_shape()
        self.observation_space = gymnasium.spaces.Box(0, self.sim.sc.observation_high, (self.sim.U * c, h, w), np.uint8)
        self.action_space = gymnasium.spaces.MultiDiscrete([self.config.actions] * self.sim.U)
        self.render_mode = render_mode

    def _obs(self) -> np.ndarray:
        o = self.sim.observe()[0]
        return o.reshape(-1, *o.shape[2:])

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):  # type: ignore[override]
        super().reset(seed=seed)
        self.sim.reset(seed=seed)
        return self._obs(), {}

    def step(self, action: np.ndarray):  # type: ignore[override]
        res = self.sim.step(np.asarray(action)[None])
        info: dict[str, Any] = {}
        if res.done[0]:
            info["metrics"] = self.sim.episode_metrics(0).to_dict()
        return (self._obs(), float(res.reward[0].sum()), bool(res.terminated[0]), bool(res.truncated[0]), info)

    def render(self) -> np.ndarray | str | None:
        from envs.render import frame_ansi, frame_rgb

        if self.render_mode == "ansi":
            return frame_ansi(self.sim)
        if self.render_mode == "rgb_array":
            return frame_rgb(self.sim)
        return None
