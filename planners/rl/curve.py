"""What a training records as it goes: the learning curve (an SB3 callback) and the learning-rate schedule."""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback


class LinearDecay:
    """A learning rate falling linearly to zero over each ``learn`` call (SB3 passes the progress remaining,
    1 -> 0), as rl-baselines3-zoo's ``lin_`` schedules; rebuilt from the settings when a model is loaded."""

    def __init__(self, initial: float):
        self.initial = initial

    def __call__(self, progress_remaining: float) -> float:
        return self.initial * max(0.0, float(progress_remaining))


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
