"""RL planners: tiny-budget runs through the registry, both training modes, save/load, transfer, the
determinism contract, REINFORCE's Monte-Carlo returns, the decentralized routing, and the model check."""

import numpy as np
import pytest
import torch

from bench.evaluate import evaluate
from envs import EnvConfig
from planners import PLANNERS, make_planner

RL = [n for n in PLANNERS if PLANNERS[n].learns]
TINY = {"n_copies": 2, "n_steps": 16, "threads": 1}
BUDGET = 96


def tiny(name, cfg=None, seed=0, **kw):
    params = {**TINY, **kw}
    if hasattr(PLANNERS[name].Settings, "batch_size"):
        params.setdefault("batch_size", 48)
    return make_planner(name, cfg or EnvConfig(map="E1"), seed=seed, **params).fit(BUDGET)


def test_the_four_rl_planners_are_registered():
    assert {"ppo", "a2c", "recurrent_ppo", "pg"} <= set(RL)
    assert PLANNERS["a2c"].label == "A2C (sync. A3C)"
    assert PLANNERS["recurrent_ppo"].recurrent and not PLANNERS["ppo"].recurrent


@pytest.mark.parametrize("mode", ["centralized", "decentralized"])
@pytest.mark.parametrize("name", RL)
def test_tiny_fit_evaluate_save_load(name, mode, tmp_path):
    if mode == "decentralized" and PLANNERS[name].recurrent:
        with pytest.raises(ValueError, match="decentralized"):
            make_planner(name, EnvConfig(), mode=mode)
        return
    p = tiny(name, mode=mode)
    assert p.num_timesteps >= BUDGET
    res = evaluate(p, episodes=1, seed=0)
    assert 0 < res.episodes[0].coverage <= 1 and res.decision_ms > 0
    path = p.save(tmp_path / "m.zip")
    q = make_planner(name, EnvConfig(map="E1"), seed=0).load(path)
    assert q.settings.mode == mode and q.num_timesteps == p.num_timesteps
    for a, b in zip(p.model.policy.state_dict().values(), q.model.policy.state_dict().values(), strict=True):
        assert torch.equal(a, b)
    p.settings = p.settings.updated(deterministic=True)  # p's sampling generator has moved on
    q.settings = q.settings.updated(deterministic=True)
    ra, rb = evaluate(p, episodes=1, seed=5).summary(), evaluate(q, episodes=1, seed=5).summary()
    assert ra["coverage"] == rb["coverage"] and ra["episode_return"] == rb["episode_return"]


@pytest.mark.parametrize("actions", [5, 8])
@pytest.mark.parametrize("reward", ["T1", "T2", "T3"])
def test_action_sets_and_rewards_are_options(actions, reward):
    cfg = EnvConfig(map="E1", actions=actions).replace(reward=reward)
    p = tiny("ppo", cfg)
    assert p.model.action_space.n == actions
    assert p.model.env.scenario.config.reward.kind == reward
    assert evaluate(p, episodes=1).episodes[0].steps > 0


@pytest.mark.parametrize("name", ["ppo", "pg", "recurrent_ppo"])
def test_same_seed_identical_parameters_and_metrics(name):
    before = torch.get_rng_state().clone(), np.random.get_state()[1].copy()  # noqa: NPY002
    cfg = EnvConfig(map="E2", starts="random")
    a, b = tiny(name, cfg, seed=7), tiny(name, cfg, seed=7)
    for x, y in zip(a.model.policy.state_dict().values(), b.model.policy.state_dict().values(), strict=True):
        assert torch.equal(x, y)
    ra, rb = evaluate(a, episodes=2, seed=3).summary(), evaluate(b, episodes=2, seed=3).summary()
    for k in ("coverage", "steps", "episode_return", "collisions_obstacle", "energy"):
        assert ra[k] == rb[k], k
    c = tiny(name, cfg, seed=8)
    assert any(not torch.equal(x, y) for x, y in zip(a.model.policy.state_dict().values(),
                                                      c.model.policy.state_dict().values(), strict=True))
    # the process' global generators are left as they were
    assert torch.equal(torch.get_rng_state(), before[0])
    assert np.array_equal(np.random.get_state()[1], before[1])  # noqa: NPY002


def test_transfer_ego_policy_to_other_maps_and_uav_counts():
    from envs.maps import random_map
    from planners.rl.train_env import task_for_map

    p = tiny("ppo")
    for cfg in (EnvConfig(map="E3", n_uavs=6), EnvConfig(map="E2", n_uavs=8)):
        q = p.transfer(cfg)
        assert q.model is p.model and q.config.n_uavs == cfg.n_uavs
        assert evaluate(q, episodes=1).episodes[0].coverage > 0
    sc = task_for_map(EnvConfig(n_uavs=4, view="ego", ego_radius=11), "random:20:20:3")
    assert sc.H == 20 and random_map(20, 20, 3).shape == (20, 20)


def test_transfer_refuses_what_the_architecture_cannot_run():
    full = tiny("ppo", view="full")
    assert full.transfer(EnvConfig(map="E2")).model is full.model  # same 12x12 size: fine
    from envs.maps import random_map

    path = "/tmp/_uavbench_test_16.txt"
    with open(path, "w") as fh:
        fh.write(random_map(16, 16, 1).to_text())
    with pytest.raises(ValueError, match="full-map view of a 12x12 map"):
        full.transfer(EnvConfig(map=path))
    dec = tiny("a2c", mode="decentralized")
    with pytest.raises(ValueError, match="one network per UAV"):
        dec.transfer(EnvConfig(map="E1", n_uavs=4))


def test_reinforce_monte_carlo_returns():
    alg = make_planner("pg", EnvConfig(map="E1"), **{**TINY, "n_steps": 40}).fit(240).model
    buf = alg.rollout_buffer
    n, e = buf.rewards.shape
    buf.rewards[:] = 1.0
    buf.episode_starts[:] = 0.0
    buf.episode_starts[10] = 1.0  # an episode ends at step 9, the next one at step 29
    buf.episode_starts[30] = 1.0
    alg._last_episode_starts = np.zeros(e, bool)
    g, valid = alg.mc_returns()
    gamma = alg.gamma
    assert g[9, 0] == pytest.approx(1.0) and g[0, 0] == pytest.approx((1 - gamma**10) / (1 - gamma))
    assert g[29, 0] == pytest.approx(1.0) and g[10, 0] == pytest.approx((1 - gamma**20) / (1 - gamma))
    assert valid[:30].all() and not valid[30:].any()  # the unfinished episode waits for its end


def test_reinforce_minibatch_steps_take_one_step_per_minibatch_and_are_seeded():
    kw = {**TINY, "n_steps": 160}  # > E1's step limit: every rollout holds ended episodes
    one = make_planner("pg", EnvConfig(map="E1"), seed=3, **kw).fit(960).model
    many = [make_planner("pg", EnvConfig(map="E1"), seed=3, minibatch_steps=True, batch_size=96, **kw).fit(960)
            for _ in range(2)]
    assert one._n_updates == 1
    assert many[0].model._n_updates > one._n_updates  # several steps per rollout, not one
    for a, b in zip(many[0].model.policy.state_dict().values(), many[1].model.policy.state_dict().values(),
                    strict=True):
        assert torch.equal(a, b)  # same seed, same minibatch order, same weights


def test_decentralized_networks_learn_only_from_their_own_uav():
    from planners.rl.decentralized import split_agent_tag

    p = tiny("ppo", mode="decentralized")
    pol = p.model.policy
    obs = torch.as_tensor(p.model.env.reset(), dtype=torch.float32)
    ids, clean = split_agent_tag(obs)
    assert ids.tolist() == [i % 3 for i in range(obs.shape[0])] and clean[:, 1].max() == 1
    pol.zero_grad()
    mine = obs[ids == 1]
    _, logp, _ = pol.evaluate_actions(mine, torch.zeros(len(mine), dtype=torch.long))
    logp.sum().backward()
    grads = [[q.grad is not None and q.grad.abs().sum() > 0 for q in a.parameters()] for a in pol.agents]
    assert any(grads[1]) and not any(grads[0]) and not any(grads[2])


def test_evaluate_cli_refuses_a_mismatching_model(tmp_path, capsys):
    from bench.cli import main

    path = tiny("ppo").save(tmp_path / "m.zip")
    assert main(["evaluate", "--planner", "ppo", "--map", "E2", "--model", str(path), "--episodes", "1",
                 "--json"]) == 0
    capsys.readouterr()
    assert main(["evaluate", "--planner", "ppo", "--map", "E2", "--actions", "8", "--model", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "trained with 4 actions" in err[0]
    assert main(["evaluate", "--planner", "a2c", "--model", str(path)]) == 2
    assert "trained by planner 'ppo'" in capsys.readouterr().err


def test_model_records_its_config(tmp_path):
    from planners.rl.sb3_planners import read_meta

    meta = read_meta(tiny("pg", seed=4).save(tmp_path / "m"))
    assert meta["planner"] == "pg" and meta["seed"] == 4 and meta["num_timesteps"] >= BUDGET
    cfg = meta["config"]
    assert (cfg["map"], cfg["n_uavs"], cfg["actions"], cfg["reward"]["kind"], cfg["view"]) == ("E1", 3, 4, "shaped",
                                                                                                 "ego")
    assert {"torch", "stable-baselines3", "sb3-contrib", "numpy"} <= set(meta["versions"])


@pytest.mark.parametrize("view,frontier,patch", [("ego", False, 0), ("full", False, 0), ("ego", True, 2),
                                                 ("full", True, 0), ("ego", False, 11)])
def test_numpy_actor_gives_the_torch_logits(view, frontier, patch):
    from envs import CoverageSim
    from planners.rl.networks import policy_logits
    from planners.rl.numpy_actor import NumpyActor

    p = tiny("ppo", view=view, frontier=frontier, patch=patch)
    sim = CoverageSim(p.scenario, 2, seed=1)
    obs = sim.observe()
    flat = obs.reshape(-1, *obs.shape[2:])
    with torch.inference_mode():
        ref = policy_logits(p.model.policy, torch.from_numpy(flat).float()).numpy()
    got = NumpyActor(p.model.policy, flat.shape[1:])(flat)
    assert np.allclose(got, ref, atol=1e-5)
    p.settings = p.settings.updated(deterministic=True)
    assert np.array_equal(p.act(sim)[0], ref.argmax(1).reshape(2, 3))


def test_training_records_its_learning_curve(tmp_path):
    """Every rollout in which episodes ended adds one point: the mean team return and coverage of those
    episodes, at the agent-step counter; the curve survives save/load (so --resume continues it)."""
    p = tiny("ppo", seed=0, curve_every=0)
    p.fit(960)  # one episode of E1 is 126 joint steps: 2 copies x 3 UAVs x 126 = 756 agent-steps
    c = p.info["curve"]
    assert c["timesteps"] == sorted(c["timesteps"]) and c["timesteps"][-1] == p.num_timesteps
    assert len(c["timesteps"]) == p.num_timesteps // 96  # one entry per rollout (2 copies x 3 UAVs x 16)
    assert c["wall_s"] == sorted(c["wall_s"]) and c["wall_s"][-1] > 0
    assert sum(c["episodes"]) >= 2 and len(c["episodes"]) == len(c["episode_return"]) == len(c["coverage"])
    assert all((v is None) == (n == 0) for v, n in zip(c["coverage"], c["episodes"], strict=True))
    assert all(0 < v <= 1 for v in c["coverage"] if v is not None)
    q = make_planner("ppo", EnvConfig(map="E1"), seed=0).load(p.save(tmp_path / "m.zip"))
    assert q.info["curve"] == c
    # with curve_every, short rollouts are pooled: points at least that many agent-steps apart, same episodes
    r = tiny("ppo", seed=0, curve_every=300).fit(960)
    t = r.info["curve"]["timesteps"]
    assert len(t) < len(c["timesteps"]) and all(b - a >= 300 for a, b in zip([0, *t], t, strict=False))
    assert sum(r.info["curve"]["episodes"]) <= sum(c["episodes"])


@pytest.mark.parametrize("map_name,uavs,copies,frontier,patch", [
    ("E1", 3, 1, False, 0), ("E3", 5, 3, False, 0), ("random", 8, 2, False, 0), ("E3", 3, 2, True, 2),
    ("random", 4, 1, True, 3)])
def test_numpy_actor_reads_the_ego_windows_from_the_canvas(map_name, uavs, copies, frontier, patch):
    """The act path reads the first convolution's taps (and the local patch) from the simulator's canvas;
    its logits equal the actor's on ``observe("ego")`` on any map size, UAV count and copy count, along
    random trajectories."""
    from envs.maps import random_map
    from envs.sim import CoverageSim, Scenario
    from planners.rl.numpy_actor import NumpyActor

    p = tiny("ppo", EnvConfig(map="E1", view="ego"), frontier=frontier, patch=patch)
    with torch.no_grad():  # a tiny training leaves the patch weights near their start: make them count
        p.model.policy.features_extractor.head[0].weight.mul_(10)
    cfg = EnvConfig(map="E1" if map_name == "random" else map_name, n_uavs=uavs, view="ego", starts="random",
                    ego_radius=p.config.ego_radius, frontier=frontier)
    sc = Scenario(cfg, grid=random_map(20, 20, 3)) if map_name == "random" else Scenario(cfg)
    sim = CoverageSim(sc, copies, seed=1)
    na = NumpyActor(p.model.policy, p.scenario_obs_shape())
    rng = np.random.default_rng(0)
    for _ in range(25):
        obs = sim.observe()
        want = na(obs.reshape(-1, *obs.shape[2:]))
        got = na.from_canvas(*sim.ego_canvas(cfg.ego_radius, np.float32))
        np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-4)
        sim.step(rng.integers(0, 4, (copies, uavs)))


def test_patch_needs_the_ego_view_and_a_window_that_holds_it():
    with pytest.raises(ValueError, match="needs view='ego'"):
        make_planner("ppo", EnvConfig(map="E1"), view="full", patch=2)
    with pytest.raises(ValueError, match="does not fit"):
        tiny("ppo", ego_radius=2, patch=3)


def test_train_map_seed_ranges_expand():
    from planners.rl.train_env import expand_train_maps

    assert expand_train_maps(["E1", "maze:12:12:3-5", "random:8:8:2-2"]) == [
        "E1", "maze:12:12:3", "maze:12:12:4", "maze:12:12:5", "random:8:8:2"]
    with pytest.raises(ValueError, match="last seed is below"):
        expand_train_maps(["maze:12:12:5-3"])
    with pytest.raises(ValueError, match="FIRST-LAST"):
        expand_train_maps(["maze:12:12:a-b"])


@pytest.mark.parametrize("name", sorted(RL))
def test_shipped_model_loads_and_flies_every_map(name):
    """``uavbench evaluate --planner NAME`` works on a fresh clone: the shipped model loads and flies E1-E3."""
    p = make_planner(name, EnvConfig(map="E1", n_uavs=3)).load_default()
    for m in ("E1", "E2", "E3"):
        res = evaluate(p.transfer(EnvConfig(map=m, n_uavs=3)), episodes=1, seed=0)
        assert 0 < res.episodes[0].coverage <= 1


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(RL))
def test_shipped_models_evaluate_at_the_reported_figures(name):
    """The coverage figures in results/models/eval.json (docs/rl.md) come back from the shipped models:
    20 seeded episodes per map; sampling is seeded, so only float rounding may move them."""
    import json
    from pathlib import Path

    rec = json.loads((Path(__file__).parents[1] / "results/models/eval.json").read_text())["eval"]["models"][name]
    p = make_planner(name, EnvConfig(map="E1", n_uavs=3)).load_default()
    for m in ("E1", "E2", "E3"):
        res = evaluate(p.transfer(EnvConfig(map=m, n_uavs=3)), episodes=20, seed=0)
        assert np.mean([e.coverage for e in res.episodes]) == pytest.approx(rec[m]["coverage"], abs=0.02)
