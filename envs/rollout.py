"""Rollouts: execute fixed action sequences (what an offline planner produces) and return the metrics.

The same :class:`envs.sim.CoverageSim` and :class:`envs.metrics.EpisodeMetrics` measure every planner,
online or offline, so their numbers are comparable by construction.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from envs.config import EnvConfig
from envs.metrics import EpisodeMetrics
from envs.sim import ACTION_HEADINGS, HEADINGS, IDLE, WAIT, CoverageSim, Scenario


def as_scenario(task: Scenario | EnvConfig) -> Scenario:
    return task if isinstance(task, Scenario) else Scenario(task)


def rollout(task: Scenario | EnvConfig, actions: np.ndarray, starts: Sequence[int] | None = None,
            seed: int | None = None) -> EpisodeMetrics:
    """Fly ``actions`` (U, T) from ``starts`` (flat cells; default: the task's start rule with ``seed``).

    A UAV whose sequence has ended (or that is given ``IDLE``) stays idle. The episode stops at full
    coverage, at ``i_max``, or when every sequence has ended, whichever comes first.
    """
    sc = as_scenario(task)
    actions = np.asarray(actions, np.int64)
    if actions.ndim != 2 or actions.shape[0] != sc.U:
        raise ValueError(f"actions must have shape (n_uavs={sc.U}, T), got {actions.shape}")
    if actions.size and (actions.max() >= sc.n_actions or actions.min() < WAIT):
        raise ValueError(f"actions must lie in -2..{sc.n_actions - 1} (WAIT -2, IDLE -1)")
    sim = CoverageSim(sc, 1, seed=seed)
    if starts is not None:
        sim.reset(starts=np.asarray(starts, np.int64))
    T = actions.shape[1]
    for t in range(min(T, sc.i_max)):
        if sim.step(actions[None, :, t]).done[0]:
            break
    return sim.episode_metrics(0)


def paths_to_actions(task: Scenario | EnvConfig, paths: Sequence[Sequence[int]]) -> np.ndarray:
    """Turn per-UAV cell paths (flat indices, each starting at the UAV's start) into an (U, T) action
    array padded with ``IDLE``. Consecutive cells must be one move of the task's action set apart
    (a repeated cell is a hover, which needs the 5-action set)."""
    sc = as_scenario(task)
    heads = ACTION_HEADINGS[sc.n_actions]
    delta_to_action = {}
    for a, h in enumerate(heads):
        delta_to_action[(0, 0) if h < 0 else tuple(int(v) for v in HEADINGS[h])] = a
    T = max((len(p) - 1 for p in paths), default=0)
    out = np.full((len(paths), T), IDLE, np.int64)
    for u, path in enumerate(paths):
        for t in range(len(path) - 1):
            (r0, c0), (r1, c1) = divmod(int(path[t]), sc.W), divmod(int(path[t + 1]), sc.W)
            key = (r1 - r0, c1 - c0)
            if key not in delta_to_action:
                raise ValueError(f"UAV {u}: step {t} from cell {(r0, c0)} to {(r1, c1)} is not a move "
                                 f"of the {sc.n_actions}-action set")
            out[u, t] = delta_to_action[key]
    return out
