"""Best of K sampled flights (``samples=K``, planners.sampled): the flight flown is the best of the K the policy
sampled, exactly; it is a function of the seed and the starts; it is planning time; refused on unknown maps."""

import numpy as np
import pytest

from bench.evaluate import evaluate
from envs import EnvConfig
from envs.sim import CoverageSim
from planners import make_planner
from planners.sampled import flight_key, sample_flights

CFG = EnvConfig(map="E2", n_uavs=3)


def _planner(name: str = "ppo", cfg: EnvConfig = CFG, **params):
    return make_planner(name, cfg, seed=3, **{"shield": True, "temperature": 0.5, **params}).load(
        f"results/models/{name}_E1_3uav.zip")


def _fly(planner, starts):
    sim = CoverageSim(planner.scenario, 1)
    sim.reset(starts=starts)
    state = planner.reset(sim)
    while True:
        a, state = planner.act(sim, state)
        if sim.step(a).done[0]:
            return sim.episode_metrics(0)


def test_the_flown_flight_is_the_best_sampled_one():
    p = _planner(samples=12)
    starts = p.scenario.sample_starts(np.random.default_rng(0), 1)[0]
    m = _fly(p, starts)
    # the same K flights, sampled again from the same generator, scored by their own simulator
    plain = _planner()
    plain.rng = np.random.default_rng([3, *map(int, starts)])
    sim = CoverageSim(plain.scenario, 12)
    sim.reset(starts=starts)
    state = plain._search_reset(sim)
    while not (sim.full_step >= 0).all() and sim.t[0] < sim.sc.i_max:
        a, state = plain._search_act(sim, state)
        sim.step(np.where((sim.full_step >= 0)[:, None], -1, a))
    best = min(range(12), key=lambda b: flight_key(sim, b))
    assert m.full_coverage and m.full_coverage_step == int(sim.full_step[best])
    assert m.full_coverage_step == int(sim.full_step[sim.full_step >= 0].min())
    assert m.collisions_uav == 0 and m.collisions_obstacle == 0
    assert p.info["chosen_steps"] == m.full_coverage_step and p.info["samples"] == 12
    assert p.timings.n_plans == 1 and p.timings.plan_s > 0


def test_the_chosen_flight_is_no_longer_than_the_sampled_mean():
    p = _planner(samples=16)
    m = _fly(p, p.scenario.sample_starts(np.random.default_rng(4), 1)[0])
    assert m.full_coverage_step == p.info["chosen_steps"] <= p.info["mean_steps"]
    assert p.info["full_share"] > 0


def test_same_seed_same_flight_whatever_the_episode_order():
    p, q = _planner(samples=8), _planner(samples=8)
    r = evaluate(p, episodes=3, seed=1)
    # q first flies other episodes: the plans are per starts, so episode 1's flight is unchanged
    evaluate(q, episodes=2, seed=7)
    r2 = evaluate(q, episodes=3, seed=1)
    assert [m.full_coverage_step for m in r.episodes] == [m.full_coverage_step for m in r2.episodes]
    assert [m.energy for m in r.episodes] == [m.energy for m in r2.episodes]


def test_recurrent_policy_samples_with_its_state():
    p = _planner("recurrent_ppo", samples=4)
    m = _fly(p, p.scenario.sample_starts(np.random.default_rng(2), 1)[0])
    assert p.info["chosen_steps"] == (m.full_coverage_step if m.full_coverage else m.steps)


def test_refused_on_unknown_maps():
    with pytest.raises(ValueError, match="samples .*unknown map"):
        make_planner("ppo", EnvConfig(map="E1", n_uavs=3, sensing=1), samples=4)


def test_sample_flights_stops_each_copy_at_its_end():
    sc = _planner().scenario
    calls = []

    def act(sim, state):  # a policy that only hovers or waits: no flight ends before the step limit
        calls.append(sim.B)
        return np.full((sim.B, sim.U), -2), state

    actions, summary = sample_flights(sc, sc.sample_starts(np.random.default_rng(0), 1)[0], 3, lambda s: None, act)
    assert actions.shape == (3, sc.i_max) and len(calls) == sc.i_max
    assert summary["full_share"] == 0.0


def test_onnx_policy_samples_too():
    p = make_planner("onnx", CFG, seed=3, deterministic=False, shield=True, samples=8)
    m = _fly(p, p.scenario.sample_starts(np.random.default_rng(0), 1)[0])
    assert p.info["samples"] == 8 and m.full_coverage_step == p.info["chosen_steps"] <= p.info["mean_steps"]
    with pytest.raises(ValueError, match="unknown map"):
        make_planner("onnx", EnvConfig(map="E1", n_uavs=3, sensing=2), samples=2)
