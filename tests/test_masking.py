"""Invalid-move masking (setting ``mask``): the mask read from the observation is the simulator's blocked-move
table, a masked policy never picks a blocked move (sampled or argmax, torch or numpy actor, any learner), its
logits agree on every path, it trains on every learner without an obstacle collision, and it reloads masked."""

import numpy as np
import pytest
import torch

from bench.evaluate import evaluate
from envs import CoverageSim, EnvConfig
from envs.maps import maze_map, random_map
from envs.sim import Scenario
from planners import PLANNERS, make_planner
from planners.rl.masking import MASK_LOGIT, MaskedActorCriticPolicy, MaskedRecurrentActorCriticPolicy, blocked_moves
from planners.rl.networks import policy_logits
from planners.rl.numpy_actor import NumpyActor

RL = sorted(n for n in PLANNERS if PLANNERS[n].learns)
TINY = {"n_copies": 2, "n_steps": 16, "threads": 1}


def tiny(name, cfg=None, seed=0, budget=96, **kw):
    params = {**TINY, **kw}
    if hasattr(PLANNERS[name].Settings, "batch_size"):
        params.setdefault("batch_size", 48)
    return make_planner(name, cfg or EnvConfig(map="E1"), seed=seed, **params).fit(budget)


def scenario(map_name, cfg):
    if map_name == "random":
        return Scenario(cfg, grid=random_map(17, 13, 4, obstacle_density=0.3))
    if map_name == "maze":
        return Scenario(cfg, grid=maze_map(15, 19, 2))
    return Scenario(cfg.replace(map=map_name))


@pytest.mark.parametrize("view", ["ego", "full"])
@pytest.mark.parametrize("actions", [4, 5, 8])
@pytest.mark.parametrize("map_name", ["E1", "E2", "E3", "random", "maze"])
def test_the_mask_read_from_the_observation_is_the_simulators_blocked_table(map_name, actions, view):
    """Channel 0 tells exactly which moves are blocked (off the map or into an obstacle), in both views and
    for numpy and torch batches; no-fly cells (E2, E3) and hover stay allowed; a diagonal checks its
    destination only."""
    sc = scenario(map_name, EnvConfig(map="E1", n_uavs=4, actions=actions, view=view, ego_radius=3,
                                      starts="random"))
    sim = CoverageSim(sc, 3, seed=0)
    rng = np.random.default_rng(1)
    for _ in range(40):
        obs = sim.observe()
        flat = obs.reshape(-1, *obs.shape[2:])
        want = sc.blocked[sim.pos.reshape(-1), :actions]
        assert np.array_equal(blocked_moves(flat, actions, view), want)
        assert np.array_equal(blocked_moves(torch.from_numpy(flat).float(), actions, view).numpy(), want)
        sim.step(rng.integers(0, actions, (3, 4)))
        done = sim.t >= sc.i_max
        if done.any():
            sim.reset(mask=done)
    if actions == 5:
        assert not blocked_moves(flat, actions, view)[:, 4].any()


@pytest.fixture(scope="module")
def masked_ppo():
    """One tiny masked PPO per action set (trained on E1; flown anywhere through the ego view)."""
    return {a: tiny("ppo", EnvConfig(map="E1", actions=a), mask=True) for a in (4, 8)}


@pytest.mark.parametrize("inference", ["numpy", "torch"])
@pytest.mark.parametrize("deterministic", [False, True])
@pytest.mark.parametrize("actions", [4, 8])
@pytest.mark.parametrize("map_name", ["E1", "E3", "random", "maze"])
def test_a_masked_policy_never_picks_a_blocked_move(masked_ppo, map_name, actions, deterministic, inference):
    base = masked_ppo[actions]
    cfg = EnvConfig(map="E1", n_uavs=5, actions=actions, starts="random")
    sc = scenario(map_name, cfg)
    acting = base.settings.updated(deterministic=deterministic, inference=inference)
    p = make_planner("ppo", cfg, seed=3, **acting.to_dict())
    p.model, p.scenario = base.model, Scenario(p.config, grid=sc.map)
    sim = CoverageSim(p.scenario, 4, seed=2)
    state = p.reset(sim)
    for _ in range(60):
        a, state = p.act(sim, state)
        assert not p.scenario.blocked[sim.pos, a].any()
        sim.step(a)
        done = sim.t >= p.scenario.i_max
        if done.any():
            sim.reset(mask=done)
    assert int(sim.c_obstacle.sum()) == 0


@pytest.mark.parametrize("name", RL)
def test_every_learner_trains_masked_without_an_obstacle_collision(name):
    """Sampling in the rollouts never draws a blocked move (the training simulator counts none); the loss
    terms stay finite (log-prob and entropy of a -1e8 logit); the trained policy acts masked too."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Collisions(BaseCallback):
        def __init__(self):
            super().__init__()
            self.ended = []

        def _on_step(self):
            self.ended += [i["metrics"]["collisions_obstacle"] for i in self.locals["infos"] if "metrics" in i]
            return True

    p = tiny(name, EnvConfig(map="E3", actions=8, i_max=20), mask=True)
    cb = Collisions()
    p.learn(480, callback=cb)
    cls = MaskedRecurrentActorCriticPolicy if PLANNERS[name].recurrent else MaskedActorCriticPolicy
    assert isinstance(p.model.policy, cls)
    sim = p.model.env.sim
    assert len(cb.ended) >= 6 and set(cb.ended) == {0} and int(sim.c_obstacle.sum()) == 0
    pol = p.model.policy
    obs = torch.from_numpy(sim.observe().reshape(-1, *p.scenario.observation_shape())).float()
    blocked = blocked_moves(obs, 8, "ego")
    assert blocked.any()
    acts = torch.arange(8).repeat(obs.shape[0] // 8 + 1)[: obs.shape[0]]
    if PLANNERS[name].recurrent:
        n = pol.lstm_actor.hidden_size
        z = (torch.zeros(1, obs.shape[0], n), torch.zeros(1, obs.shape[0], n))
        from sb3_contrib.common.recurrent.type_aliases import RNNStates

        _, logp, ent = pol.evaluate_actions(obs, acts, RNNStates(z, z), torch.zeros(obs.shape[0]))
    else:
        _, logp, ent = pol.evaluate_actions(obs, acts)
    assert torch.isfinite(logp).all() and torch.isfinite(ent).all()
    hit = blocked[torch.arange(obs.shape[0]), acts]
    assert (logp[hit] < -1e7).all() and (logp[~hit] > -50).all()
    res = evaluate(p.transfer(EnvConfig(map="E3", actions=8)), episodes=2, seed=0)
    assert all(e.collisions_obstacle == 0 for e in res.episodes)


@pytest.mark.parametrize("view,patch", [("ego", 0), ("ego", 2), ("full", 0)])
def test_torch_and_numpy_actor_logits_agree_with_the_mask(view, patch):
    p = tiny("ppo", EnvConfig(map="E3"), view=view, patch=patch, mask=True, frontier=True)
    sim = CoverageSim(p.scenario, 3, seed=1)
    na = NumpyActor(p.model.policy, p.scenario_obs_shape())
    rng = np.random.default_rng(0)
    for _ in range(20):
        obs = sim.observe()
        flat = obs.reshape(-1, *obs.shape[2:])
        blocked = p.scenario.blocked[sim.pos.reshape(-1), :4]
        with torch.inference_mode():
            ref = policy_logits(p.model.policy, torch.from_numpy(flat).float()).numpy()
        outs = [na(flat)] + ([na.from_canvas(*sim.ego_canvas(p.config.ego_radius, np.float32))] if view == "ego"
                             else [])
        for got in [ref, *outs]:
            assert np.array_equal(got < MASK_LOGIT / 2, blocked)
            np.testing.assert_allclose(got[~blocked], ref[~blocked], rtol=1e-4, atol=1e-4)
        sim.step(rng.integers(0, 4, (3, 3)))


@pytest.mark.parametrize("name,mode", [("ppo", "centralized"), ("a2c", "decentralized"), ("pg", "centralized"),
                                       ("recurrent_ppo", "centralized")])
def test_a_saved_masked_model_reloads_with_the_mask_on(name, mode, tmp_path):
    p = tiny(name, mode=mode, mask=True)
    q = make_planner(name, EnvConfig(map="E1"), seed=0).load(p.save(tmp_path / "m.zip"))
    assert q.settings.mask is True
    pols = q.model.policy.policies if mode == "decentralized" else [q.model.policy]
    cls = MaskedRecurrentActorCriticPolicy if PLANNERS[name].recurrent else MaskedActorCriticPolicy
    assert all(isinstance(x, cls) for x in pols)
    res = evaluate(q.transfer(EnvConfig(map="E3")), episodes=2, seed=0)
    assert all(e.collisions_obstacle == 0 for e in res.episodes)


def test_masking_is_off_by_default_and_the_paper_policy_is_unchanged():
    from stable_baselines3.common.policies import ActorCriticPolicy

    p = tiny("ppo")
    assert p.settings.mask is False and type(p.model.policy) is ActorCriticPolicy
    with pytest.raises(ValueError, match="true or false"):
        make_planner("ppo", EnvConfig(map="E1"), mask="yes")


def test_train_and_evaluate_masked_from_the_cli(tmp_path, capsys):
    import json

    from bench.cli import main

    out = tmp_path / "run"
    assert main(["train", "--planner", "ppo", "--map", "E3", "--uavs", "3", "--no-progress", "--threads", "1",
                 "--timesteps", "96", "--out", str(out), "--set", "mask=true", "--set", "n_copies=2",
                 "--set", "n_steps=16", "--set", "batch_size=48"]) == 0
    capsys.readouterr()
    assert main(["evaluate", "--planner", "ppo", "--map", "E2", "--uavs", "3", "--episodes", "2", "--json",
                 "--model", str(out / "model.zip")]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["collisions_obstacle"] == 0 and summary["coverage"] > 0
