"""The timing loop every speed table shares: agent-steps per second of CPU time of a stepper, and the
simulator's random-step loop."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from envs.sim import CoverageSim


def rate(step: Any, n_agents: int, seconds: float) -> float:
    # the process's CPU time: the wall time on an idle core, and on a shared one it leaves out the time other
    # work held the core (the loop is single-threaded: numpy and the compiled kernels run on this thread)
    for _ in range(10):  # warm up: numba's cache load, allocator, branch predictors
        step()
    steps, t0 = 0, time.process_time()
    while True:
        step()
        steps += 1
        el = time.process_time() - t0
        if el >= seconds:
            return steps * n_agents / el


def random_steps(sim: CoverageSim, rng: np.random.Generator) -> Any:
    """``sim.step`` with random joint actions, then ``observe``, the ended copies reset."""
    shape, n_a = (sim.B, sim.U), sim.sc.n_actions

    def step() -> None:
        res = sim.step(rng.integers(0, n_a, shape))
        sim.observe()
        if res.done.any():
            sim.reset(mask=res.done)

    return step
