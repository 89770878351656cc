"""The timing loop every speed table shares: agent-steps per second of CPU time of a stepper, and the
simulator's random-step loop."""

from __future__ import annotations

from typing import Any

import numpy as np

from bench.speed.peers._protocol import rate
from envs.sim import CoverageSim

__all__ = ["random_steps", "rate"]


def random_steps(sim: CoverageSim, rng: np.random.Generator) -> Any:
    """``sim.step`` with random joint actions, then ``observe``, the ended copies reset."""
    shape, n_a = (sim.B, sim.U), sim.sc.n_actions

    def step() -> None:
        res = sim.step(rng.integers(0, n_a, shape))
        sim.observe()
        if res.done.any():
            sim.reset(mask=res.done)

    return step
