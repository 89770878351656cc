"""``evaluate``: the one-off cost of a planner's first decision stays out of ``decision_ms``."""

import time

import numpy as np

from bench.evaluate import evaluate
from envs.config import EnvConfig
from planners import make_planner
from planners.base import Planner


class _SlowStart(Planner):
    """Random moves; the first decision costs 50 ms (as a compilation or a lazily built actor would)."""

    name = "slow_start"

    def _act(self, sim, state):
        if not getattr(self, "_warm", False):
            time.sleep(0.05)
            self._warm = True
        return self.rng.integers(0, self.scenario.n_actions, size=(sim.B, sim.U)), state


def test_the_first_decision_is_reported_apart():
    res = evaluate(_SlowStart(EnvConfig(map="E1")), episodes=2, seed=0)
    assert res.warmup_ms >= 50 and res.decision_ms < 5
    assert res.summary()["warmup_ms"] == res.warmup_ms
    cold = evaluate(_SlowStart(EnvConfig(map="E1")), episodes=2, seed=0, warmup=False)
    assert cold.decision_ms > res.decision_ms and cold.warmup_ms == 0


def test_the_warm_up_does_not_change_the_episodes():
    for name in ("random", "greedy", "ga"):
        runs = []
        for warm in (False, True):
            p = make_planner(name, EnvConfig(map="E3"), seed=1)
            p.fit(None)
            res = evaluate(p, episodes=3, seed=5, warmup=warm)
            runs.append(np.array([(e.coverage, e.steps, e.energy) for e in res.episodes]))
        assert np.array_equal(runs[0], runs[1]), name
