"""Multi-UAV coverage as a PettingZoo ``ParallelEnv``.

=================  ====================================================================================
agents             ``uav_0`` ... ``uav_{n-1}`` (fixed; all leave together when the episode ends)
actions            ``Discrete(4|5|8)``: N, E, S, W (+ HOVER) (+ NE, SE, SW, NW)
observation        ``Box(0, 2, (4, h, w), uint8)``: obstacles/NFZ (2/1), self, other UAVs, covered
                   cells; ``view="full"`` is the whole map, ``view="ego"`` a window centred on the UAV;
                   ``frontier=True`` adds a fifth channel, moves to the nearest uncovered cell (high 63).
                   Opt-in for stock models of other libraries: ``obs_dtype="float32"`` (same values) and
                   ``channels_last=True`` (``(h, w, C)``); the defaults are what the shipped models read.
                   ``sensing=R`` (an unknown map): every image is drawn from the team's belief, unknown
                   cells 3 in channel 0 (high 3, or 63 with the frontier channel)
state              ``state()`` / ``state_space``: the whole map with every UAV in channel 1 (same dtype
                   and layout as the observations)
rewards            per UAV, the reward kind of the config (``T1``, ``T2``, ``T3`` or ``shaped``)
termination        every coverable cell covered; truncation at ``i_max`` steps
infos              numbers only, the same keys and types every step from ``reset`` on (what TorchRL, BenchMARL
                   and SuperSuit accept by default): ``coverage`` (team, float), ``collisions`` and
                   ``nfz_entries`` (this UAV's counts so far, int), and the episode's metrics flattened,
                   ``metric_<name>`` (float) for every scalar of :class:`~envs.metrics.EpisodeMetrics`
                   (:data:`METRIC_KEYS`): 0 until the episode's last step, the episode's figures there
                   (``metric_full_coverage_step``: -1 when full coverage was not reached). Opt-in,
                   ``metrics_info=True``: the last step's infos also hold ``"metrics"``, the whole dict
                   (per-UAV lists included); TorchRL refuses it (a dict, and a key not seen at reset)
=================  ====================================================================================

``from envs import parallel_env; env = parallel_env(map="E1", n_uavs=3, actions=4)``.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from pettingzoo import ParallelEnv

from envs.config import EnvConfig
from envs.metrics import EpisodeMetrics
from envs.sim import ACTION_NAMES, CoverageSim, Scenario

OBS_DTYPES: dict[str, Any] = {"uint8": np.uint8, "float32": np.float32}
#: the episode metrics flattened into every step's infos as ``metric_<name>`` (the scalars of EpisodeMetrics)
METRIC_KEYS = ("coverage", "full_coverage", "full_coverage_step", "steps", "lower_bound", "makespan_ratio",
               "collisions_obstacle", "collisions_uav", "waits", "nfz_entries", "revisits", "turns", "energy",
               "episode_return")


def flat_metrics(m: EpisodeMetrics | None) -> dict[str, float]:
    """``metric_<name>`` -> float for :data:`METRIC_KEYS` (all 0 for ``None``: an episode still running;
    ``full_coverage_step`` -1 when full coverage was not reached)."""
    if m is None:
        return {f"metric_{k}": 0.0 for k in METRIC_KEYS}
    d = m.to_dict()
    if d["full_coverage_step"] is None:
        d["full_coverage_step"] = -1
    return {f"metric_{k}": float(d[k]) for k in METRIC_KEYS}


class CoverageParallelEnv(ParallelEnv):
    metadata = {"name": "uav_coverage_v0", "render_modes": ["rgb_array", "ansi"], "render_fps": 4}

    def __init__(self, map: str = "E1", n_uavs: int = 3, render_mode: str | None = None,
                 obs_dtype: str = "uint8", channels_last: bool = False, metrics_info: bool = False, **kwargs: Any):
        if obs_dtype not in OBS_DTYPES:
            raise ValueError(f"obs_dtype must be one of {', '.join(OBS_DTYPES)}, got {obs_dtype!r}")
        for flag, v in (("channels_last", channels_last), ("metrics_info", metrics_info)):
            if not isinstance(v, bool):
                raise ValueError(f"{flag} must be true or false, got {v!r}")
        self.metrics_info = metrics_info
        if isinstance(kwargs.get("reward"), str):
            kind = kwargs.pop("reward")
            cfg = EnvConfig(map=map, n_uavs=n_uavs, **kwargs).replace(reward=kind)
        else:
            cfg = EnvConfig(map=map, n_uavs=n_uavs, **kwargs)
        self.config = cfg
        self.scenario = Scenario(cfg)
        self.sim = CoverageSim(self.scenario, 1, seed=None)
        self.render_mode = render_mode
        self.obs_dtype = OBS_DTYPES[obs_dtype]
        self.channels_last = channels_last
        self.possible_agents = [f"uav_{i}" for i in range(n_uavs)]
        self.agents: list[str] = []
        high = self.scenario.observation_high
        self._obs_space = gymnasium.spaces.Box(0, high, self._layout(self.sim.observation_shape()), self.obs_dtype)
        self.state_space = gymnasium.spaces.Box(0, high, self._layout(self.sim.observation_shape("full")),
                                                self.obs_dtype)
        self._act_space = gymnasium.spaces.Discrete(cfg.actions)
        self.action_names = ACTION_NAMES[cfg.actions]

    def _layout(self, shape: tuple[int, int, int]) -> tuple[int, int, int]:
        c, h, w = shape
        return (h, w, c) if self.channels_last else (c, h, w)

    def _convert(self, img: np.ndarray) -> np.ndarray:
        """(..., C, h, w) uint8 to the configured dtype and layout (a no-op for the defaults)."""
        if self.channels_last:
            img = np.moveaxis(img, -3, -1)
        return np.ascontiguousarray(img, dtype=self.obs_dtype)

    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        return self._obs_space

    def action_space(self, agent: str) -> gymnasium.spaces.Discrete:
        return self._act_space

    def _obs_dict(self) -> dict[str, np.ndarray]:
        obs = self._convert(self.sim.observe()[0])
        return {a: obs[i] for i, a in enumerate(self.possible_agents)}

    def _infos(self, final: EpisodeMetrics | None = None) -> dict[str, dict[str, Any]]:
        """Flat numbers, the same keys and types every step from reset on (``final``: the ended episode's)."""
        sim = self.sim
        coverage = float(sim.n_covered[0] / self.scenario.n_coverable)
        flat = flat_metrics(final)
        return {ag: {"coverage": coverage, "collisions": int(sim.c_obstacle[0, i] + sim.c_uav[0, i]),
                     "nfz_entries": int(sim.c_nfz[0, i]), **flat} for i, ag in enumerate(self.possible_agents)}

    def reset(self, seed: int | None = None, options: dict | None = None):  # type: ignore[override]
        if seed is not None:
            self._obs_space.seed(seed)
            self._act_space.seed(seed)
        self.sim.reset(seed=seed)
        self.agents = list(self.possible_agents)
        return self._obs_dict(), self._infos()

    def step(self, actions: dict[str, int]):  # type: ignore[override]
        if not self.agents:
            raise RuntimeError("step() called on a finished episode; call reset()")
        a = np.array([[int(actions[ag]) for ag in self.possible_agents]])
        res = self.sim.step(a)
        obs = self._obs_dict()
        rew = {ag: float(res.reward[0, i]) for i, ag in enumerate(self.possible_agents)}
        term = {ag: bool(res.terminated[0]) for ag in self.possible_agents}
        trunc = {ag: bool(res.truncated[0]) for ag in self.possible_agents}
        final = self.sim.episode_metrics(0) if res.done[0] else None
        infos = self._infos(final)
        if final is not None and self.metrics_info:
            m = final.to_dict()
            for ag in self.possible_agents:
                infos[ag]["metrics"] = m
        if final is not None:
            self.agents = []
        return obs, rew, term, trunc, infos

    def state(self) -> np.ndarray:
        """The global state: the first UAV's full image with all UAVs in channel 1."""
        obs = self.sim.observe("full")[0]
        st = obs[0].copy()
        st[1] = obs[:, 1].max(0)
        st[2] = 0
        return self._convert(st)

    def render(self) -> np.ndarray | str | None:
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode")
            return None
        from envs.render import frame_ansi, frame_rgb

        if self.render_mode == "ansi":
            return frame_ansi(self.sim)
        return frame_rgb(self.sim)

    def close(self) -> None:
        pass
