"""The batched multi-agent API (envs.batched): same seed, same flights as one-copy simulators and the PettingZoo
env (a view of it); auto-reset; shapes."""

import numpy as np
import pytest

from envs import BatchedCoverageEnv, EnvConfig, batched_env, parallel_env
from envs.batched import metric_arrays
from envs.pz import flat_metrics
from envs.sim import CoverageSim, Scenario

#: a small map that random flights cover fully now and then, so episodes end at different steps
SMALL = dict(map="random:6:7:3", n_uavs=3, starts="random")


def _config(kw):
    kw = dict(kw)
    kind = kw.pop("reward", None)
    cfg = EnvConfig(**kw)
    return cfg.replace(reward=kind) if kind else cfg


class OneCopy:
    """The task flown on a one-copy simulator directly, reset and read by hand: what every copy of the batched
    env must equal (the batched env's own code is not used)."""

    def __init__(self, cfg):
        self.sim = CoverageSim(Scenario(cfg), 1)

    def reset(self, seed=None):
        self.sim.reset(seed=seed)
        return self.sim.observe()[0]

    def step(self, a):
        s = self.sim
        res = s.step(a[None])
        info = {"coverage": s.n_covered[0] / s.sc.n_coverable, "collisions": s.c_obstacle[0] + s.c_uav[0],
                "nfz_entries": s.c_nfz[0].copy(), **flat_metrics(s.episode_metrics(0) if res.done[0] else None)}
        return s.observe()[0], res.reward[0], bool(res.terminated[0]), bool(res.truncated[0]), info


def _check_against_single(kw, seeds, steps, batch_seed, rng_seed=0):
    """Fly B copies and B one-copy references with the same random actions; every output must agree."""
    B = len(seeds)
    env = batched_env(n_copies=B, **kw)
    obs, info = env.reset(seed=batch_seed)
    refs = [OneCopy(_config(kw)) for _ in range(B)]
    assert all((r.reset(seed=s) == obs[i]).all() for i, (r, s) in enumerate(zip(refs, seeds, strict=True)))
    rng = np.random.default_rng(rng_seed)
    ends = 0
    for _ in range(steps):
        a = rng.integers(0, env.n_actions, (B, env.U))
        obs, rew, term, trunc, info = env.step(a)
        for i, ref in enumerate(refs):
            o, r, te, tr, inf = ref.step(a[i])
            done = te or tr
            assert info["_final_obs"][i] == done and term[i] == te and trunc[i] == tr
            assert (r == rew[i]).all() and (o == (info["final_obs"] if done else obs)[i]).all()
            for k, v in inf.items():
                assert np.array_equal(v, info[k][i]), k
            if done:  # the batch reset this copy in the same step: its next episode is the reference's next reset
                ends += 1
                assert (ref.reset() == obs[i]).all()
    return ends


def test_same_seed_same_flights_as_one_copy_sims():
    ends = _check_against_single(SMALL, [5, 6, 7, 8], 120, batch_seed=5)
    assert ends > 8  # episodes ended, some by full coverage, at different steps


def test_list_of_seeds_per_copy():
    _check_against_single(SMALL, [11, 3, 11], 40, batch_seed=[11, 3, 11])


@pytest.mark.parametrize("kw", [dict(map="E2", n_uavs=4, view="ego", ego_radius=3, frontier=True, i_max=30),
                                dict(map="E3", n_uavs=2, sensing=1, actions=8, i_max=25, starts="mixed"),
                                dict(map="E1", n_uavs=3, actions=5, reward="T2", i_max=20)])
def test_same_flights_other_settings(kw):
    assert _check_against_single(kw, [0, 1], 45, batch_seed=0) >= 2


def test_copy_does_not_depend_on_the_others():
    a = BatchedCoverageEnv(EnvConfig(**SMALL), 3)
    b = BatchedCoverageEnv(EnvConfig(**SMALL), 1)
    oa, _ = a.reset(seed=[1, 2, 3])
    ob, _ = b.reset(seed=2)
    rng = np.random.default_rng(4)
    for _ in range(60):
        act = rng.integers(0, 4, (3, 3))
        oa, ra, *_ = a.step(act)
        ob, rb, *_ = b.step(act[1:2])
        assert (oa[1] == ob[0]).all() and (ra[1] == rb[0]).all()


def test_episode_maps_copies_equal_one_copy_envs():
    cfg = EnvConfig(n_uavs=3, view="ego", ego_radius=3)
    specs = ["random:5-7", "maze:7"]
    env = BatchedCoverageEnv(cfg, 3, episode_maps=specs)
    singles = [BatchedCoverageEnv(cfg, 1, episode_maps=specs) for _ in range(3)]
    obs, _ = env.reset(seed=20)
    one = [s.reset(seed=20 + i)[0] for i, s in enumerate(singles)]
    assert all((obs[i] == one[i][0]).all() for i in range(3))
    maps0 = env.maps()
    rng = np.random.default_rng(1)
    for _ in range(80):
        a = rng.integers(0, 4, (3, 3))
        obs, rew, term, trunc, info = env.step(a)
        for i, s in enumerate(singles):
            o1, r1, t1, tr1, i1 = s.step(a[i:i + 1])
            assert (o1[0] == obs[i]).all() and (r1[0] == rew[i]).all() and t1[0] == term[i] and tr1[0] == trunc[i]
            assert (i1["final_obs"][0] == info["final_obs"][i]).all()
            assert all(np.array_equal(i1[k][0], info[k][i]) for k in i1)
    assert env.maps() != maps0 and len(set(env.maps())) == 3  # new maps after the episodes ended


def test_autoreset_final_obs_and_metrics():
    env = BatchedCoverageEnv(EnvConfig(map="E1", n_uavs=3, i_max=4), 2)
    obs0, info = env.reset(seed=0)
    assert not info["_final_obs"].any() and (info["metric_steps"] == 0).all()
    for _t in range(4):
        obs, rew, term, trunc, info = env.step(np.full((2, 3), 2))  # south
    assert trunc.all() and not term.any() and info["_final_obs"].all()
    assert (obs == obs0).all()  # map starts: the new episode starts where the first did
    assert not (info["final_obs"] == obs).all()  # the ended episode's last observation
    assert (info["metric_steps"] == 4).all() and (info["metric_full_coverage_step"] == -1).all()
    assert (info["metric_coverage"] == info["coverage"]).all() and (info["coverage"] > 0).all()
    _, _, _, _, info = env.step(np.full((2, 3), 2))
    assert (info["metric_steps"] == 0).all() and not info["_final_obs"].any()
    assert info["collisions"].sum() == 0  # the new episode's counts (south again is free from row 1)


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_metric_arrays_equal_episode_metrics(backend):
    sim = CoverageSim(EnvConfig(map="E2", n_uavs=8, actions=8, starts="random", i_max=50), 6, seed=3,
                      backend=backend)
    rng = np.random.default_rng(0)
    for _ in range(30):
        sim.step(rng.integers(0, 8, (6, 8)))
    idx = np.array([0, 2, 5])
    got = metric_arrays(sim, idx)
    for j, b in enumerate(idx):
        want = flat_metrics(sim.episode_metrics(int(b)))
        assert {k: got[k][j] for k in want} == want


@pytest.mark.parametrize("kw", [dict(view="full"), dict(view="ego", ego_radius=4), dict(frontier=True),
                                dict(view="ego", frontier=True, sensing=2), dict(sensing=1)])
@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_observe_some_copies_equals_their_rows(kw, backend):
    sim = CoverageSim(EnvConfig(map="E3", n_uavs=3, starts="random", **kw), 5, seed=1, backend=backend)
    rng = np.random.default_rng(2)
    for _ in range(7):
        sim.step(rng.integers(0, 4, (5, 3)))
    for idx in (np.array([3]), np.array([0, 4]), np.arange(5)):
        assert np.array_equal(sim.observe(copies=idx), sim.observe()[idx])
    assert np.array_equal(sim.frontier_distance(copies=np.array([1, 2])), sim.frontier_distance()[[1, 2]])


def test_shapes_dtypes_spaces_and_masks():
    env = BatchedCoverageEnv(EnvConfig(map="E3", n_uavs=3, view="ego", ego_radius=2, i_max=40), 4, action_mask=True)
    obs, info = env.reset(seed=0)
    assert obs.shape == (4, 3, 4, 5, 5) and obs.dtype == np.uint8 and env.observation_space.contains(obs)
    assert env.single_observation_space.shape == (4, 5, 5) and env.action_space.shape == (4, 3)
    keys = set(info)
    rng = np.random.default_rng(0)
    n_ended = 0
    for _ in range(200):
        mask = info["action_mask"]
        assert mask.shape == (4, 3, 4) and mask.dtype == bool and mask.any(-1).all()
        a = np.array([[rng.choice(np.flatnonzero(mask[b, u])) for u in range(3)] for b in range(4)])
        obs, rew, term, trunc, info = env.step(a)
        assert set(info) == keys and rew.shape == (4, 3) and rew.dtype == np.float32
        assert term.shape == trunc.shape == (4,) and term.dtype == bool
        assert info["coverage"].dtype == np.float64 and info["collisions"].dtype == np.int64
        # a move the mask allows is never blocked: no obstacle collision in any ended episode
        ended = term | trunc
        assert (info["metric_collisions_obstacle"][ended] == 0).all()
        n_ended += ended.sum()
    assert n_ended >= 16


def test_bad_input_one_line():
    env = BatchedCoverageEnv(EnvConfig(map="E1", n_uavs=3), 2)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros((2, 3), np.int64))
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"\(2, 3\)"):
        env.step(np.zeros((3, 2), np.int64))
    for bad in (np.full((2, 3), 4), np.full((2, 3), -1), np.full((2, 3), 200, np.uint8)):
        with pytest.raises(ValueError, match="0..3"):
            env.step(bad)
    env.step(np.ones((2, 3), np.int32))  # any integer type
    with pytest.raises(ValueError, match="3 seeds for 2 copies"):
        env.reset(seed=[1, 2, 3])
    with pytest.raises(ValueError, match="an integer or a list"):
        env.reset(seed=True)
    with pytest.raises(ValueError, match="ego view"):
        BatchedCoverageEnv(EnvConfig(map="E1"), 2, episode_maps=["random:6-8"])
    with pytest.raises(ValueError, match="n_copies"):
        BatchedCoverageEnv(EnvConfig(map="E1"), 0)


def test_pettingzoo_env_is_a_view_with_the_same_flights():
    kw = dict(SMALL, actions=5)
    pz = parallel_env(**kw)
    ref = OneCopy(_config(kw))
    rng = np.random.default_rng(3)
    for ep in range(4):
        obs, infos = pz.reset(seed=ep if ep % 2 == 0 else None)
        assert (np.stack([obs[f"uav_{u}"] for u in range(3)]) == ref.reset(seed=ep if ep % 2 == 0 else None)).all()
        while pz.agents:
            a = rng.integers(0, 5, 3)
            obs, rew, term, trunc, infos = pz.step({f"uav_{u}": int(a[u]) for u in range(3)})
            o, r, te, tr, inf = ref.step(a)
            assert (np.stack([obs[f"uav_{u}"] for u in range(3)]) == o).all() and list(rew.values()) == r.tolist()
            assert term["uav_1"] == te and trunc["uav_2"] == tr
            for u in range(3):
                assert infos[f"uav_{u}"] == {"coverage": inf["coverage"], "collisions": int(inf["collisions"][u]),
                                            "nfz_entries": int(inf["nfz_entries"][u]),
                                            **{k: v for k, v in inf.items() if k.startswith("metric_")}}
    with pytest.raises(RuntimeError, match="finished episode"):
        pz.step({f"uav_{u}": 0 for u in range(3)})
    pz.reset(seed=0)
    with pytest.raises(ValueError, match="0..4"):
        pz.step({f"uav_{u}": 7 for u in range(3)})


def test_without_autoreset_an_ended_copy_waits_for_reset():
    env = BatchedCoverageEnv(EnvConfig(map="E1", n_uavs=3, i_max=3), 2, autoreset=False)
    env.reset(seed=0)
    for _ in range(3):
        obs, rew, term, trunc, info = env.step(np.zeros((2, 3), np.int64))
    assert trunc.all() and info["final_obs"] is obs and (info["metric_steps"] == 3).all()
    with pytest.raises(RuntimeError, match="call reset"):
        env.step(np.zeros((2, 3), np.int64))
    env.reset()
    env.step(np.zeros((2, 3), np.int64))
