"""The training VecEnv of an SB3 planner, built from its settings: the task map, the extra training maps
(``train_maps``) and the copies that fly a new generated map every episode (``episode_maps``)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from envs.config import EnvConfig
from envs.sim import Scenario

if TYPE_CHECKING:
    from planners.rl.settings import RLSettings

#: the most agent-steps one rollout may hold (n_copies x UAVs x n_steps): SB3 keeps every observation of a
#: rollout as float32, ~10 kB each for the 5-channel ego window, so this is ~2.8 GB at most
MAX_ROLLOUT = 2**18


def expand_train_maps(refs: list[str]) -> list[str]:
    """``random:H:W:A-B`` and ``maze:H:W:A-B`` stand for the maps of seeds A to B (many generated maps, for
    training that generalises, without a list of hundreds); other references are kept as they are."""
    out: list[str] = []
    for ref in refs:
        head, _, seeds = ref.rpartition(":")
        if head.split(":", 1)[0] in ("random", "maze") and "-" in seeds:
            try:
                a, b = (int(v) for v in seeds.split("-"))
            except ValueError:
                raise ValueError(f"train map {ref!r}: expected {head}:FIRST-LAST seeds") from None
            if b < a:
                raise ValueError(f"train map {ref!r}: the last seed is below the first")
            out += [f"{head}:{k}" for k in range(a, b + 1)]
        else:
            out.append(ref)
    return out


def task_for_map(cfg: EnvConfig, ref: str) -> Scenario | EnvConfig:
    """``cfg`` on another map: a name or path, ``random:H:W:SEED`` (:func:`envs.maps.random_map`) or
    ``maze:H:W:SEED`` (:func:`envs.maps.maze_map`)."""
    kind = ref.split(":", 1)[0]
    if kind in ("random", "maze"):
        from envs.maps import maze_map, random_map

        try:
            h, w, s = (int(v) for v in ref.split(":")[1:])
        except ValueError:
            raise ValueError(f"train map {ref!r}: expected {kind}:H:W:SEED") from None
        make = random_map if kind == "random" else maze_map
        return Scenario(cfg, grid=make(h, w, s, n_starts=max(8, cfg.n_uavs)))
    return cfg.replace(map=ref)


def shrunk_rollout(settings: RLSettings, n_uavs: int, budget: int) -> RLSettings | None:
    """The settings with the rollout (``n_copies x UAVs x n_steps``) shrunk to a budget smaller than it (smoke
    tests, tiny fits; a whole rollout would be trained otherwise); None when the budget holds a rollout."""
    s = settings
    if budget >= s.n_copies * n_uavs * s.n_steps:
        return None
    copies = max(1, min(s.n_copies, budget // (n_uavs * 8)))
    steps = max(8, -(-budget // (copies * n_uavs)))
    batch = getattr(s, "batch_size", None)  # the learners that take minibatches
    more = {} if batch is None else {"batch_size": min(batch, copies * n_uavs * steps)}
    return s.updated(n_copies=copies, n_steps=steps, **more)


def training_env(name: str, cfg: EnvConfig, settings: RLSettings, seed: int, tag_agents: bool) -> Any:
    """The training VecEnv of planner ``name`` with ``settings``: the task map (and ``train_maps``) with the
    training start rule, beside the copies that fly a new generated map every episode (``episode_maps``,
    ``episode_share``)."""
    from planners.rl.vec_env import (
        ConcatVecEnv,
        CoverageVecEnv,
        EpisodeMapsVecEnv,
        MultiMapVecEnv,
        parse_episode_maps,
    )

    s = settings
    kw: dict[str, Any] = {"tag_agents": tag_agents, "bootstrap_truncation": name != "pg",
                          "reward_scale": float(s.reward_scale), "shield": s.shield}
    n = s.n_copies
    em = s.episode_maps
    specs = parse_episode_maps([em] if isinstance(em, str) else list(em))
    n_gen = min(n, max(1, round(float(s.episode_share) * n))) if specs else 0
    if specs and s.episode_share < 1 and n > 1:
        n_gen = min(n_gen, n - 1)  # a share below 1 keeps the task map in training
    maps = expand_train_maps(list(s.train_maps))
    envs: list[Any] = []
    if n - n_gen > 0:
        envs.append(MultiMapVecEnv([cfg] + [task_for_map(cfg, m) for m in maps], n - n_gen, seed=seed, **kw)
                    if maps else CoverageVecEnv(cfg, n - n_gen, seed=seed, **kw))
    if n_gen:
        # its own stream, so the fixed maps' starts are those of the same seed without episode maps
        gen_seed = int(np.random.SeedSequence((seed, 0x6D617073)).generate_state(1)[0])
        envs.append(EpisodeMapsVecEnv(cfg, specs, n_gen, seed=gen_seed, **kw))
    return envs[0] if len(envs) == 1 else ConcatVecEnv(envs)
