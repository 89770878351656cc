"""The shared multi-UAV coverage environment: maps, the batched simulator, metrics, rollouts and the
PettingZoo interface. Every planner runs in it and every metric is measured by it."""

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


__all__ = ["IDLE", "WAIT", "CoverageSim", "EnergyConfig", "EnvConfig", "EpisodeMetrics", "GridMap", "MapError",
           "RewardConfig", "Scenario", "StepResult", "builtin_maps", "load_map", "paths_to_actions",
           "parallel_env", "maze_map", "parse_map", "random_map", "rollout", "summarize"]
