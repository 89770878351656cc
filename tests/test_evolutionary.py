"""The tour planners (ga, moead, boustrophedon) and their shared module planners.tours, at tiny budgets."""

import numpy as np
import pytest

from bench.evaluate import evaluate
from envs import EnvConfig
from envs.maps import random_map
from envs.rollout import rollout
from envs.sim import IDLE, Scenario
from planners import PLANNERS, make_planner
from planners.tours import TourModel, cx_ordered, first_idle_ok, mutate_batch, schedule

TOUR_PLANNERS = ("ga", "moead", "boustrophedon")
#: budgets small enough for the default test run
TINY = {"ga": {"generations": 4, "population": 8, "offspring": 8},
        "moead": {"generations": 3, "n_partitions": 3, "n_neighbors": 4},
        "boustrophedon": {}}


def tiny(name, cfg, seed=0):
    return make_planner(name, cfg, seed=seed, **TINY[name])


def plan_of(p):
    return p.plan(p.scenario.fixed_starts if p.scenario.fixed_starts is not None
                  else p.scenario.sample_starts(np.random.default_rng(0), 1)[0])


@pytest.fixture(scope="module")
def map24(tmp_path_factory):
    path = tmp_path_factory.mktemp("maps") / "r24.txt"
    path.write_text(random_map(24, 24, seed=5).text)
    return str(path)


def test_registered():
    for name in TOUR_PLANNERS:
        assert name in PLANNERS and PLANNERS[name].offline


# ---- every planner, every action set: full coverage, no UAV collision, IDLE only at the end ----------------
@pytest.mark.parametrize("name", TOUR_PLANNERS)
@pytest.mark.parametrize("actions", [4, 5, 8])
def test_full_coverage_no_uav_collisions(name, actions):
    p = tiny(name, EnvConfig(map="E1", n_uavs=3, actions=actions))
    m = evaluate(p, episodes=1).episodes[0]
    assert m.full_coverage and m.collisions_uav == 0
    plan = plan_of(p)
    assert first_idle_ok(plan)
    if actions in (4, 8):  # no hover in these sets: a UAV never waits by a hover (there is none)
        assert not Scenario(p.config).action_hover[plan[plan >= 0]].any()
    assert p.info["n_evals"] >= 0 and p.timings.plan_s > 0


@pytest.mark.parametrize("name", TOUR_PLANNERS)
def test_idle_only_after_the_plan_ends(name):
    for map_name in ("E2", "E3"):
        plan = plan_of(tiny(name, EnvConfig(map=map_name, n_uavs=5)))
        for row in plan:
            idle = np.flatnonzero(row == IDLE)
            assert len(idle) == 0 or (row[idle[0]:] == IDLE).all()


# ---- determinism ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", TOUR_PLANNERS)
def test_same_seed_same_plan(name):
    cfg = EnvConfig(map="E2", n_uavs=3)
    a, b = plan_of(tiny(name, cfg, seed=7)), plan_of(tiny(name, cfg, seed=7))
    assert np.array_equal(a, b)


def test_no_global_random_state_used():
    import random

    cfg = EnvConfig(map="E1", n_uavs=3)
    random.seed(1)
    np.random.seed(1)  # noqa: NPY002 - the legacy global state must not matter
    a = plan_of(tiny("ga", cfg, seed=2))
    random.seed(99)
    np.random.seed(99)  # noqa: NPY002
    b = plan_of(tiny("ga", cfg, seed=2))
    assert np.array_equal(a, b)


# ---- the flown plan's metrics are the simulator's ---------------------------------------------------------
@pytest.mark.parametrize("name", ["ga", "moead"])
def test_flown_metrics_equal_the_simulators(name):
    cfg = EnvConfig(map="E3", n_uavs=3)
    p = tiny(name, cfg)
    m = evaluate(p, episodes=1).episodes[0]
    plan = plan_of(p)
    r = rollout(cfg, plan, p.scenario.fixed_starts)
    assert r.to_dict() == m.to_dict()
    assert r.full_coverage_step == p.info["scheduled_makespan"]  # the scheduler predicts the simulator


# ---- 3 to 8 UAVs, a 24x24 map ------------------------------------------------------------------------------
@pytest.mark.parametrize("name", TOUR_PLANNERS)
def test_eight_uavs_on_24x24(name, map24):
    cfg = EnvConfig(map=map24, n_uavs=8, actions=4)
    m = evaluate(tiny(name, cfg), episodes=1).episodes[0]
    assert m.full_coverage and m.collisions_uav == 0


def test_random_starts_and_five_action_set():
    cfg = EnvConfig(map="E2", n_uavs=4, actions=5, starts="random")
    res = evaluate(tiny("ga", cfg), episodes=2, seed=3)
    assert all(m.full_coverage and m.collisions_uav == 0 for m in res.episodes)


# ---- settings -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name,bad", [
    ("ga", {"population": 2}), ("ga", {"cx_prob": 1.5}), ("ga", {"generations": -1}), ("ga", {"w_time": -1}),
    ("ga", {"tournament": 100}), ("moead", {"n_neighbors": 1}), ("moead", {"hv_ref": (1.0, 2.0)}),
    ("moead", {"n_partitions": 0}), ("moead", {"generations": 1.5}), ("boustrophedon", {"colour": 1}),
])
def test_bad_settings_are_value_errors(name, bad):
    with pytest.raises(ValueError, match=name):
        make_planner(name, EnvConfig(), **bad)


def test_fit_budget_sets_generations():
    p = make_planner("ga", EnvConfig(), **TINY["ga"]).fit(2)
    plan_of(p)
    assert p.info["generations"] == 2 and p.info["n_evals"] > 0


def test_moead_front_and_hypervolume():
    p = tiny("moead", EnvConfig(map="E1"))
    plan_of(p)
    F = p.front["F"]
    assert len(F) == p.info["front_size"] >= 1
    for i in range(len(F)):  # nobody in the front dominates anybody else
        dom = (F <= F[i]).all(1) & (F < F[i]).any(1)
        assert not dom.any()
    assert p.info["hypervolume"] > 0 and p.info["n_evals"] > 0


# ---- planners.tours -----------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def model():
    sc = Scenario(EnvConfig(map="E2", n_uavs=3))
    return TourModel(sc, sc.fixed_starts)


def _slow_conflicts(tm, g):
    paths = []
    for u, order in enumerate(tm.decode(g)):
        p = [int(tm.starts[u])]
        for t in order:
            while p[-1] != t:
                p.append(int(tm.hop[p[-1], t]))
        paths.append(p)
    T = max(len(p) for p in paths)
    paths = [p + [p[-1]] * (T - len(p)) for p in paths]
    n = 0
    for u in range(len(paths)):
        for v in range(u + 1, len(paths)):
            for t in range(1, T):
                a, b = paths[u], paths[v]
                n += a[t] == b[t] or (a[t] == b[t - 1] and b[t] == a[t - 1])
    return n


def test_batched_objectives_match_a_slow_reference(model):
    rng = np.random.default_rng(0)
    G = mutate_batch(np.repeat(model.seed_genomes(rng, 4), 4, 0), rng, 3, nbr=model.nbr, guided=0.5)
    ev = model.evaluate(G)
    for i, g in enumerate(G):
        orders = model.decode(g)
        lengths = []
        for u, order in enumerate(orders):
            cells = [int(model.starts[u])] + order
            lengths.append(sum(int(model.D[a, b]) for a, b in zip(cells[:-1], cells[1:], strict=True)))
        assert list(ev["lengths"][i]) == lengths and ev["makespan"][i] == max(lengths)
        assert ev["conflicts"][i] == _slow_conflicts(model, g)


def test_operators_keep_permutations(model):
    rng = np.random.default_rng(1)
    G = np.repeat(model.seed_genomes(rng, 2), 50, 0)
    for M in (mutate_batch(G, rng, 3), mutate_batch(G, rng, 3, nbr=model.nbr, guided=1.0)):
        assert (np.sort(M, 1) == np.arange(model.L)).all()
    c = cx_ordered(G[0], G[-1], rng)
    assert (np.sort(c) == np.arange(model.L)).all()


def test_encode_decode_normalise(model):
    rng = np.random.default_rng(2)
    g = mutate_batch(model.seed_genomes(rng, 1), rng, 3)[0]
    assert np.array_equal(model.encode(model.decode(g)), g)
    n = model.normalise(g)
    assert (np.sort(n) == np.arange(model.L)).all()
    assert model.evaluate(n[None])["lengths"].sum() <= model.evaluate(g[None])["lengths"].sum()


def test_greedy_genome_is_a_full_plan(model):
    g = model.greedy_genome()
    assert (np.sort(g) == np.arange(model.L)).all()
    sch = schedule(model, model.decode(g))
    assert sch.full_step is not None and first_idle_ok(sch.actions)


def test_schedule_agrees_with_rollout_on_every_action_set():
    for actions in (4, 5, 8):
        sc = Scenario(EnvConfig(map="E1", n_uavs=6, actions=actions))
        tm = TourModel(sc, sc.fixed_starts)
        sch = schedule(tm, tm.decode(tm.seed_genomes(np.random.default_rng(0), 1)[0]))
        r = rollout(sc, sch.actions, sc.fixed_starts)
        assert r.full_coverage_step == sch.full_step and r.collisions_uav == 0
