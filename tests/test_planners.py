"""Every registered planner, through the one interface: a tiny-budget episode, transfer, same seed."""

import numpy as np
import pytest

from bench.evaluate import evaluate
from envs import EnvConfig
from planners import PLANNERS, make_planner

TINY_BUDGET = 64  # agent-steps for learners; the planner's own unit (e.g. generations) otherwise
TIMING_KEYS = {"decision_ms", "warmup_ms", "plan_s", "fit_s"}


def tiny(name, cfg, seed=0):
    return make_planner(name, cfg, seed=seed).fit(TINY_BUDGET)


@pytest.mark.parametrize("name", list(PLANNERS))
def test_planner_runs_an_episode_and_transfers(name):
    cls = PLANNERS[name]
    assert cls.name == name and cls.label
    p = tiny(name, EnvConfig(map="E1", n_uavs=3))
    res = evaluate(p, episodes=1, seed=0)
    m = res.episodes[0]
    assert 0 < m.coverage <= 1 and m.steps >= 1
    assert res.decision_ms > 0
    if cls.offline:
        assert res.plan_s > 0
    q = p.transfer(EnvConfig(map="E2", n_uavs=3))
    assert evaluate(q, episodes=1, seed=0).episodes[0].coverage > 0


@pytest.mark.parametrize("name", list(PLANNERS))
def test_planner_same_seed_same_result(name):
    cfg = EnvConfig(map="E2", n_uavs=3, starts="random")
    a = evaluate(tiny(name, cfg, seed=3), episodes=2, seed=1).summary()
    b = evaluate(tiny(name, cfg, seed=3), episodes=2, seed=1).summary()
    for k in set(a) - TIMING_KEYS:
        if isinstance(a[k], float):
            assert a[k] == pytest.approx(b[k], rel=0, abs=0), k
        elif not isinstance(a[k], dict):
            assert a[k] == b[k], k


def test_unknown_setting_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown setting"):
        make_planner("greedy", EnvConfig(), colour="blue")
    with pytest.raises(KeyError, match="unknown planner"):
        PLANNERS["nope"]


def test_a_switch_setting_must_be_true_or_false():
    with pytest.raises(ValueError, match="frontier must be true or false, got 'maybe'"):
        make_planner("ppo", EnvConfig(), frontier="maybe")
    make_planner("ppo", EnvConfig(), frontier=True)


@pytest.mark.parametrize("map_name", ["E1", "E2", "E3"])
@pytest.mark.parametrize("actions", [4, 5, 8])
def test_greedy_full_coverage_without_uav_collisions(map_name, actions):
    res = evaluate(make_planner("greedy", EnvConfig(map=map_name, n_uavs=3, actions=actions)), episodes=1)
    m = res.episodes[0]
    assert m.coverage == 1.0 and m.full_coverage and m.collisions_uav == 0


@pytest.mark.parametrize("uavs", [3, 5, 8])
def test_greedy_random_starts_and_more_uavs(uavs):
    cfg = EnvConfig(map="E2", n_uavs=uavs, starts="random")
    res = evaluate(make_planner("greedy", cfg), episodes=3, seed=0)
    assert all(m.coverage == 1.0 and m.collisions_uav == 0 for m in res.episodes)


def test_random_planner_is_seeded():
    from envs import CoverageSim

    cfg = EnvConfig(map="E1")
    sim = CoverageSim(cfg, 4)
    x, _ = make_planner("random", cfg, seed=1).act(sim)
    y, _ = make_planner("random", cfg, seed=1).act(sim)
    z, _ = make_planner("random", cfg, seed=2).act(sim)
    assert np.array_equal(x, y) and not np.array_equal(x, z)
