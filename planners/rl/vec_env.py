"""The SB3 bridge: a ``VecEnv`` over :class:`envs.sim.CoverageSim` that exposes every UAV of every copy
as one sub-env, so one policy is shared by all UAVs (parameter sharing).

Sub-env ``i`` is UAV ``i % n_uavs`` of copy ``i // n_uavs``. A copy that ends resets itself (all its UAVs
report ``done``); their infos carry ``terminal_observation``, ``TimeLimit.truncated``, the Monitor-style
``episode`` ({r, l, t}) that SB3 logs, and ``metrics`` (the :class:`envs.metrics.EpisodeMetrics` dict).
Owned here rather than routed through SuperSuit, whose multi-agent bridge breaks with SB3 releases.

Training on more than the task map: :class:`MultiMapVecEnv` holds one group of copies per fixed map
(setting ``train_maps``); :class:`EpisodeMapsVecEnv` gives each copy a new generated map every episode
(setting ``episode_maps``: ``KIND:MIN-MAX`` specs, ``KIND`` a generator of :data:`envs.maps.GENERATORS`,
``random``, ``maze`` or ``rooms``; a copy's maps come from its own generator, spawned from the planner's
seed, so the same seed gives the same maps). :class:`ConcatVecEnv` puts such VecEnvs side by side.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import gymnasium
import numpy as np
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvObs, VecEnvStepReturn

from envs.config import EnvConfig
from envs.episode_maps import EpisodeMapSampler, parse_episode_maps  # noqa: F401 (their home before, still read from here)
from envs.sim import CoverageSim, Scenario, joint_move_rule


def vec_spaces(scenario: Scenario, tag_agents: bool = False) -> tuple[gymnasium.spaces.Box, gymnasium.spaces.Discrete]:
    """The observation and action spaces of one sub-env (also how a loaded model's spaces are rebuilt)."""
    high = scenario.observation_high
    obs = gymnasium.spaces.Box(0, max(high, scenario.config.n_uavs) if tag_agents else high,
                               scenario.observation_shape(), np.uint8)
    return obs, gymnasium.spaces.Discrete(scenario.n_actions)


class CoverageVecEnv(VecEnv):
    """``n_copies`` x ``n_uavs`` sub-envs.

    :param task: the task (config or resolved scenario)
    :param n_copies: number of simulator copies
    :param seed: seeds the simulator's start generator
    :param tag_agents: write ``u + 1`` instead of 1 at the UAV's own cell in the self channel, so a
        decentralized policy can route each sample to UAV ``u``'s network
    :param reward_scale: rewards handed to the learner are multiplied by this (training only: the
        simulator's returns and metrics are unscaled); keeps value losses from swamping the policy gradient
    :param bootstrap_truncation: report ``TimeLimit.truncated`` at ``i_max`` so SB3 bootstraps the value
        there; off for Monte-Carlo methods (REINFORCE), which treat ``i_max`` as the end of the episode
    :param shield: the joint actions pass through :func:`envs.sim.shield.joint_move_rule` (no UAV-UAV
        collision); the learner's sample keeps the action it chose
    """

    def __init__(self, task: Scenario | EnvConfig, n_copies: int = 16, seed: int | None = 0,
                 tag_agents: bool = False, bootstrap_truncation: bool = True, reward_scale: float = 1.0,
                 shield: bool = False):
        self.sim = CoverageSim(task, n_copies, seed=seed)
        self.scenario = self.sim.sc
        self.n_copies, self.n_uavs = n_copies, self.sim.U
        self.tag_agents = tag_agents
        self.bootstrap_truncation = bootstrap_truncation
        self.reward_scale = float(reward_scale)
        self.shield = shield
        obs_space, act_space = vec_spaces(self.scenario, tag_agents)
        super().__init__(n_copies * self.n_uavs, obs_space, act_space)
        self._actions: np.ndarray | None = None
        self._seed = seed
        self._t_start = time.time()
        self.render_mode = None

    # ---- VecEnv API -----------------------------------------------------------------------------
    def reset(self) -> VecEnvObs:
        seed = self._seeds[0] if self._seeds and self._seeds[0] is not None else None
        self.sim.reset(seed=seed)
        self._reset_seeds()
        return self._flat_obs()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions).reshape(self.n_copies, self.n_uavs)

    def step_wait(self) -> VecEnvStepReturn:
        assert self._actions is not None, "step_async first"
        actions = joint_move_rule(self.scenario, self.sim.pos, self._actions) if self.shield else self._actions
        res = self.sim.step(actions)
        obs = self._flat_obs()
        done = res.done
        rewards = res.reward.reshape(-1)
        if self.reward_scale != 1.0:
            rewards = rewards * np.float32(self.reward_scale)
        dones = np.repeat(done, self.n_uavs)
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if done.any():
            now = round(time.time() - self._t_start, 6)
            for b in np.flatnonzero(done):
                m = self.sim.episode_metrics(int(b)).to_dict()
                trunc = bool(res.truncated[b]) and self.bootstrap_truncation
                for u in range(self.n_uavs):
                    i = b * self.n_uavs + u
                    infos[i] = {"terminal_observation": obs[i], "TimeLimit.truncated": trunc,
                                "episode": {"r": float(self.sim.ret[b, u]), "l": int(self.sim.t[b]), "t": now},
                                "metrics": m}
            self.sim.reset(mask=done)
            obs = obs.copy()
            fresh = self._flat_obs()
            sel = dones
            obs[sel] = fresh[sel]
        return obs, rewards, dones, infos

    def _flat_obs(self) -> np.ndarray:
        o = self.sim.observe()
        if self.tag_agents:
            o[:, :, 1] *= np.arange(1, self.n_uavs + 1, dtype=np.uint8)[None, :, None, None]
        return o.reshape(self.num_envs, *o.shape[2:])

    def close(self) -> None:
        pass

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        idx = self._get_indices(indices)
        if attr_name == "render_mode":
            return [None for _ in idx]
        return [getattr(self, attr_name) for _ in idx]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        fn = getattr(self, method_name)
        return [fn(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type[gymnasium.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def _get_indices(self, indices: VecEnvIndices) -> Sequence[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return list(indices)


class ConcatVecEnv(VecEnv):
    """VecEnvs of one observation shape and action set side by side as one VecEnv (sub-envs in order)."""

    def __init__(self, envs: Sequence[VecEnv]):
        if not envs:
            raise ValueError("ConcatVecEnv needs at least one VecEnv")
        spaces = {(e.observation_space.shape, e.action_space.n) for e in envs}  # type: ignore[attr-defined]
        if len(spaces) != 1:
            raise ValueError(f"maps give different observation shapes or action sets {sorted(spaces)}: "
                             f"use the ego view")
        self.envs = list(envs)
        self._bounds = np.cumsum([0] + [e.num_envs for e in self.envs])
        e0 = self.envs[0]
        super().__init__(int(self._bounds[-1]), e0.observation_space, e0.action_space)
        self.render_mode = None

    def reset(self) -> VecEnvObs:
        return np.concatenate([e.reset() for e in self.envs])

    def step_async(self, actions: np.ndarray) -> None:
        a = np.asarray(actions)
        for i, e in enumerate(self.envs):
            e.step_async(a[self._bounds[i]:self._bounds[i + 1]])

    def step_wait(self) -> VecEnvStepReturn:
        parts = [e.step_wait() for e in self.envs]
        obs = np.concatenate([p[0] for p in parts])
        rew = np.concatenate([p[1] for p in parts])
        done = np.concatenate([p[2] for p in parts])
        infos = [i for p in parts for i in p[3]]
        return obs, rew, done, infos

    def close(self) -> None:
        pass

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [None if attr_name == "render_mode" else getattr(self, attr_name) for _ in self._idx(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        fn = getattr(self, method_name)
        return [fn(*method_args, **method_kwargs) for _ in self._idx(indices)]

    def env_is_wrapped(self, wrapper_class: type[gymnasium.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._idx(indices)]

    def _idx(self, indices: VecEnvIndices) -> Sequence[int]:
        if indices is None:
            return range(self.num_envs)
        return [indices] if isinstance(indices, int) else list(indices)


class MultiMapVecEnv(ConcatVecEnv):
    """Several :class:`CoverageVecEnv` (one per task, e.g. one per map) side by side as one VecEnv.

    The tasks must give the same observation shape (the ``ego`` view does on any map) and action set.
    ``n_copies`` copies in all, split as evenly as possible over the tasks; sub-envs are the tasks' sub-envs
    in order. Used to train on extra maps (augmentation).
    """

    def __init__(self, tasks: Sequence[Scenario | EnvConfig], n_copies: int = 16, seed: int | None = 0, **kw: Any):
        if not tasks:
            raise ValueError("MultiMapVecEnv needs at least one task")
        k = len(tasks)
        counts = [n_copies // k + (1 if i < n_copies % k else 0) for i in range(k)]
        if min(counts) < 1:
            raise ValueError(f"{n_copies} copies cannot be split over {k} maps")
        ss = np.random.SeedSequence(seed)
        seeds = [int(s.generate_state(1)[0]) for s in ss.spawn(k)]
        super().__init__([CoverageVecEnv(t, c, seed=s, **kw) for t, c, s in zip(tasks, counts, seeds, strict=True)])


# ---- a new generated map every episode ---------------------------------------------------------------------
class EpisodeMapsVecEnv(ConcatVecEnv):
    """``n_copies`` copies, each flying a new generated map every episode (unlimited map diversity; jumanji's
    Cleaner draws a new maze per episode). Each copy is its own one-copy :class:`CoverageVecEnv`, rebuilt on a
    fresh map when its episode ends (the batched simulator's tables belong to one map); the terminal
    observation, ``episode`` and ``metrics`` of the ended episode are the old map's. The ego view keeps the
    observation shape the same on every map size.

    :param task: the config (UAVs, actions, reward, view, start rule; its map is not used)
    :param specs: :func:`parse_episode_maps` output
    :param seed: seeds every copy's map generator (same seed, same maps, in the same order per copy)
    :param kw: passed to every :class:`CoverageVecEnv`
    """

    def __init__(self, task: EnvConfig, specs: Sequence[tuple[str, int, int]], n_copies: int = 16,
                 seed: int | None = 0, **kw: Any):
        if task.view != "ego":
            raise ValueError("a new map every episode needs the ego view (the full view's shape is the map's)")
        if n_copies < 1:
            raise ValueError(f"episode maps: n_copies must be >= 1, got {n_copies}")
        self.task, self.kw, self.n_uavs = task, kw, task.n_uavs
        n_starts = max(8, task.n_uavs)
        self.samplers = [EpisodeMapSampler(specs, n_starts, np.random.default_rng(s))
                         for s in np.random.SeedSequence(seed).spawn(n_copies)]
        super().__init__([self._fresh(i) for i in range(n_copies)])

    def _fresh(self, i: int) -> CoverageVecEnv:
        grid, sim_seed = self.samplers[i].draw()
        return CoverageVecEnv(Scenario(self.task, grid=grid), 1, seed=sim_seed, **self.kw)

    def maps(self) -> list[str]:
        """The reference of the map every copy flies now."""
        return [e.scenario.map.name for e in self.envs]  # type: ignore[attr-defined]

    def step_wait(self) -> VecEnvStepReturn:
        obs, rew, done, infos = super().step_wait()
        U = self.n_uavs
        for i in np.flatnonzero(done[::U]):  # copy i ended its episode: the next one flies a new map
            env = self.envs[i] = self._fresh(int(i))
            obs[i * U:(i + 1) * U] = env._flat_obs()  # type: ignore[index]
        return obs, rew, done, infos
