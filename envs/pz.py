"""Multi-UAV coverage as a PettingZoo ``ParallelEnv``: a view of one copy of the batched env
(:class:`envs.batched.BatchedCoverageEnv`, without auto-reset), its arrays as dicts per agent.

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

from envs.batched import BatchedCoverageEnv
from envs.config import EnvConfig
from envs.metrics import METRIC_KEYS, METRIC_NAMES, flat_metrics  # noqa: F401 (read from here too)
from envs.sim import ACTION_NAMES, Scenario

OBS_DTYPES: dict[str, Any] = {"uint8": np.uint8, "float32": np.float32}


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
        #: one copy of the batched env, without auto-reset: this env is a view of it (dicts per agent)
        self.batched = BatchedCoverageEnv(self.scenario, 1, autoreset=False)
        self.sim = self.batched.sims[0]
        self._n_actions = cfg.actions
        self._no_metrics = flat_metrics(None)  # the infos' metrics while an episode runs
        self._running_tmpl = {"coverage": 0.0, "collisions": 0, "nfz_entries": 0, **self._no_metrics}
        self.render_mode = render_mode
        self.obs_dtype = OBS_DTYPES[obs_dtype]
        self.channels_last = channels_last
        self._plain = self.obs_dtype is np.uint8 and not channels_last  # the simulator's images as they are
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

    def _obs_dict(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        return dict(zip(self.possible_agents, obs[0] if self._plain else self._convert(obs[0]), strict=True))

    def _infos(self, info: dict[str, np.ndarray]) -> dict[str, dict[str, Any]]:
        """The batched env's infos of the copy as flat numbers per agent, the same keys and types every step
        from reset on (the episode's metrics: 0 until its last step)."""
        coverage = float(info["coverage"][0])
        flat = {k: float(info[k][0]) for k in METRIC_NAMES} if info["_final_obs"][0] else self._no_metrics
        col, nfz = info["collisions"][0].tolist(), info["nfz_entries"][0].tolist()  # Python ints
        return {ag: {"coverage": coverage, "collisions": col[i], "nfz_entries": nfz[i], **flat}
                for i, ag in enumerate(self.possible_agents)}

    def reset(self, seed: int | None = None, options: dict | None = None):  # type: ignore[override]
        if seed is not None:
            self._obs_space.seed(seed)
            self._act_space.seed(seed)
        obs, info = self.batched.reset(seed=seed)
        self.agents = list(self.possible_agents)
        return self._obs_dict(obs), self._infos(info)

    def _running_infos(self) -> dict[str, dict[str, Any]]:
        """:meth:`_infos` of a step in which the episode goes on, read from the simulator's counters (what the
        batched env's infos hold, without building its arrays)."""
        sim, tmpl = self.sim, self._running_tmpl
        coverage = int(sim.n_covered[0]) / self.scenario.n_coverable
        col, nfz = (sim.c_obstacle[0] + sim.c_uav[0]).tolist(), sim.c_nfz[0].tolist()
        out = {}
        for i, ag in enumerate(self.possible_agents):
            d = tmpl.copy()  # the keys in the order of reset's infos; a copy is a third of building the dict
            d["coverage"], d["collisions"], d["nfz_entries"] = coverage, col[i], nfz[i]
            out[ag] = d
        return out

    def step(self, actions: dict[str, int]):  # type: ignore[override]
        if not self.agents:
            raise RuntimeError("step() called on a finished episode; call reset()")
        agents = self.possible_agents
        a = [int(actions[ag]) for ag in agents]
        if min(a) < 0 or max(a) >= self._n_actions:
            raise ValueError(f"actions must lie in 0..{self._n_actions - 1}, got {a}")
        b = self.batched
        obs, reward, terminated, truncated = b._advance(np.array([a]))
        te, tr = bool(terminated[0]), bool(truncated[0])
        if te or tr:
            obs, reward, terminated, truncated, info = b._ended(obs, reward, terminated, truncated,
                                                                terminated | truncated)
            infos = self._infos(info)
            if self.metrics_info:
                m = self.sim.episode_metrics(0).to_dict()
                for ag in agents:
                    infos[ag]["metrics"] = m
            self.agents = []
        else:
            infos = self._running_infos()
        rew = dict(zip(agents, reward[0].tolist(), strict=True))  # Python floats
        return self._obs_dict(obs), rew, dict.fromkeys(agents, te), dict.fromkeys(agents, tr), infos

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
