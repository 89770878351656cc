"""The shared multi-UAV coverage environment: maps, the batched simulator, metrics, rollouts and the
PettingZoo and batched interfaces. Every planner runs in it and every metric is measured by it."""

from envs.config import EnergyConfig, EnvConfig, RewardConfig
from envs.maps import GridMap, MapError, builtin_maps, load_map, maze_map, parse_map, random_map
from envs.metrics import EpisodeMetrics, summarize
from envs.rollout import paths_to_actions, rollout
from envs.sim import IDLE, WAIT, CoverageSim, Scenario, StepResult


def parallel_env(map: str = "E1", n_uavs: int = 3, render_mode: str | None = None, **kwargs):  # type: ignore[no-untyped-def]
    """The PettingZoo ``ParallelEnv``: ``parallel_env(map="E1", n_uavs=3, actions=4, ...)``; keyword
    arguments are :class:`EnvConfig` fields (``reward`` may be a kind name such as ``"T1"``)."""
    from envs.pz import CoverageParallelEnv

    return CoverageParallelEnv(map=map, n_uavs=n_uavs, render_mode=render_mode, **kwargs)


def batched_env(map: str = "E1", n_uavs: int = 3, n_copies: int = 1, **kwargs):  # type: ignore[no-untyped-def]
    """The batched multi-agent env (:class:`envs.batched.BatchedCoverageEnv`): ``batched_env(map="E1", n_uavs=3,
    n_copies=64, view="ego")``; ``episode_maps``, ``action_mask``, ``shield`` and ``backend`` go to it, the other
    keyword arguments are :class:`EnvConfig` fields (``reward`` may be a kind name such as ``"T1"``)."""
    from envs.batched import BatchedCoverageEnv

    own = {k: kwargs.pop(k) for k in ("episode_maps", "action_mask", "shield", "backend") if k in kwargs}
    kind = kwargs.pop("reward") if isinstance(kwargs.get("reward"), str) else None
    cfg = EnvConfig(map=map, n_uavs=n_uavs, **kwargs)
    return BatchedCoverageEnv(cfg.replace(reward=kind) if kind else cfg, n_copies, **own)


def __getattr__(name: str):  # type: ignore[no-untyped-def]
    # the batched API on first use: it imports gymnasium (its spaces), which ``envs`` alone does not need
    if name == "BatchedCoverageEnv":
        from envs.batched import BatchedCoverageEnv

        return BatchedCoverageEnv
    raise AttributeError(f"module 'envs' has no attribute {name!r}")


__all__ = ["IDLE", "WAIT", "BatchedCoverageEnv", "CoverageSim", "EnergyConfig", "EnvConfig", "EpisodeMetrics",
           "GridMap", "MapError", "RewardConfig", "Scenario", "StepResult", "batched_env", "builtin_maps", "load_map",
           "paths_to_actions", "parallel_env", "maze_map", "parse_map", "random_map", "rollout", "summarize"]
