"""What the SB3 planners share: the shipped models' folder, the private random state swapped in around every SB3
call, the learning-rate schedule, the training-map references, and the learning-curve callback."""

from __future__ import annotations

import contextlib
import platform
import random
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.callbacks import BaseCallback

from envs.config import EnvConfig
from envs.sim import Scenario

MODEL_DIR = Path(__file__).resolve().parents[2] / "results" / "models"


def package_versions() -> dict[str, str]:
    import gymnasium
    import sb3_contrib
    import stable_baselines3

    try:
        from importlib.metadata import version

        ub = version("uavbench")
    except Exception:  # pragma: no cover - not installed
        ub = "unknown"
    return {"uavbench": ub, "python": platform.python_version(), "numpy": np.__version__,
            "torch": torch.__version__, "stable_baselines3": stable_baselines3.__version__,
            "sb3_contrib": sb3_contrib.__version__, "gymnasium": gymnasium.__version__}


@contextlib.contextmanager
def private_rng(owner: Any) -> Iterator[None]:
    """Swap the owner's private torch/numpy/random states into the global generators for the duration
    (SB3 samples actions and shuffles minibatches from them), then restore the caller's states."""
    saved = (torch.get_rng_state(), np.random.get_state(), random.getstate())  # noqa: NPY002
    torch.set_rng_state(owner._rng_torch)
    np.random.set_state(owner._rng_np)  # noqa: NPY002
    random.setstate(owner._rng_py)
    try:
        yield
    finally:
        owner._rng_torch, owner._rng_py = torch.get_rng_state(), random.getstate()
        owner._rng_np = np.random.get_state()  # noqa: NPY002
        torch.set_rng_state(saved[0])
        np.random.set_state(saved[1])  # noqa: NPY002
        random.setstate(saved[2])


def seed_states(seed: int) -> tuple[torch.Tensor, Any, Any]:
    g = torch.Generator().manual_seed(seed)
    rs = np.random.RandomState(seed)
    r = random.Random(seed)
    return g.get_state(), rs.get_state(), r.getstate()


class LinearDecay:
    """A learning rate falling linearly to zero over each ``learn`` call (SB3 passes the progress remaining,
    1 -> 0), as rl-baselines3-zoo's ``lin_`` schedules; rebuilt from the settings when a model is loaded."""

    def __init__(self, initial: float):
        self.initial = initial

    def __call__(self, progress_remaining: float) -> float:
        return self.initial * max(0.0, float(progress_remaining))


def pretrained_path(ref: str) -> Path:
    """A ``pretrained`` model: the path as given, else relative to the repository (``results/models/...``)."""
    path = Path(ref)
    if not path.is_absolute() and not path.exists() and (MODEL_DIR.parents[1] / path).exists():
        return MODEL_DIR.parents[1] / path
    return path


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


#: the most agent-steps one rollout may hold (n_copies x UAVs x n_steps): SB3 keeps every observation of a
#: rollout as float32, ~10 kB each for the 5-channel ego window, so this is ~2.8 GB at most
MAX_ROLLOUT = 2**18


class TrainingCurve(BaseCallback):
    """The learning curve of a training, appended to ``curve`` after every rollout: the agent-step counter
    (``timesteps``), the training's wall-clock seconds so far (``wall_s``), and the number, mean team return
    and mean coverage of the episodes that ended in the rollout (``episodes``, ``episode_return``,
    ``coverage``; None when none ended). Stochastic policy, on the training maps and starts. The runner stores
    it in the record (``info["curve"]``); Figs 7, 9 and 10 draw it.

    :param every: agent-steps at least between two points: rollouts shorter than that are pooled into one
        point (A2C's rollouts of a few hundred agent-steps would otherwise make a long training's curve,
        saved in the model zip, megabytes long)
    """

    def __init__(self, curve: dict[str, list[Any]], every: int = 0):
        super().__init__(verbose=0)
        self.curve = curve
        self.every = int(every)
        self._returns: list[float] = []
        self._coverage: list[float] = []
        self._t0 = 0.0
        self._wall0 = 0.0

    def _on_training_start(self) -> None:
        self._t0 = time.perf_counter()
        wall = self.curve.get("wall_s") or [0.0]
        self._wall0 = float(wall[-1])  # a resumed training continues the clock

    def _on_step(self) -> bool:
        seen: set[int] = set()
        for info in self.locals.get("infos", ()):
            m = info.get("metrics")
            if m is not None and id(m) not in seen:  # one dict per copy, shared by its UAVs' sub-envs
                seen.add(id(m))
                self._returns.append(float(m["episode_return"]))
                self._coverage.append(float(m["coverage"]))
        return True

    def _on_rollout_end(self) -> None:
        c, n = self.curve, len(self._returns)
        last = c["timesteps"][-1] if c.get("timesteps") else 0
        if self.num_timesteps - last < self.every:
            return
        c.setdefault("timesteps", []).append(int(self.num_timesteps))
        c.setdefault("wall_s", []).append(round(self._wall0 + time.perf_counter() - self._t0, 4))
        c.setdefault("episodes", []).append(n)
        c.setdefault("episode_return", []).append(round(float(np.mean(self._returns)), 4) if n else None)
        c.setdefault("coverage", []).append(round(float(np.mean(self._coverage)), 5) if n else None)
        self._returns, self._coverage = [], []


def training_env(name: str, cfg: EnvConfig, params: dict[str, Any], seed: int, tag_agents: bool) -> Any:
    """The training VecEnv of planner ``name`` with settings ``params``: the task map (and ``train_maps``) with
    the training start rule, beside the copies that fly a new generated map every episode (``episode_maps``,
    ``episode_share``)."""
    from planners.rl.vec_env import (
        ConcatVecEnv,
        CoverageVecEnv,
        EpisodeMapsVecEnv,
        MultiMapVecEnv,
        parse_episode_maps,
    )

    kw: dict[str, Any] = {"tag_agents": tag_agents, "bootstrap_truncation": name != "pg",
          "reward_scale": float(params["reward_scale"]), "shield": bool(params["shield"])}
    n = int(params["n_copies"])
    em = params["episode_maps"]
    specs = parse_episode_maps([em] if isinstance(em, str) else list(em))
    share = params["episode_share"]
    if isinstance(share, bool) or not isinstance(share, int | float) or not 0 < share <= 1:
        raise ValueError(f"planner {name!r}: episode_share must be a number in (0, 1], got {share!r}")
    n_gen = min(n, max(1, round(float(share) * n))) if specs else 0
    if specs and share < 1 and n > 1:
        n_gen = min(n_gen, n - 1)  # a share below 1 keeps the task map in training
    maps = expand_train_maps(list(params["train_maps"]))
    envs: list[Any] = []
    if n - n_gen > 0:
        envs.append(MultiMapVecEnv([cfg] + [task_for_map(cfg, m) for m in maps], n - n_gen, seed=seed, **kw)
                    if maps else CoverageVecEnv(cfg, n - n_gen, seed=seed, **kw))
    if n_gen:
        # its own stream, so the fixed maps' starts are those of the same seed without episode maps
        gen_seed = int(np.random.SeedSequence((seed, 0x6D617073)).generate_state(1)[0])
        envs.append(EpisodeMapsVecEnv(cfg, specs, n_gen, seed=gen_seed, **kw))
    return envs[0] if len(envs) == 1 else ConcatVecEnv(envs)
