"""The destination-score head (``dest_head``): one learned score per move's destination, shared by every
direction, added to the logits; the numpy actor and the torch policy agree; it saves and loads."""

import numpy as np
import pytest
import torch

from bench.evaluate import evaluate
from envs.config import EnvConfig
from envs.sim import CoverageSim
from planners import make_planner
from planners.rl.masking import DestinationScore, move_offsets


def _tiny(name, actions=4, **kw):
    p = make_planner(name, EnvConfig(map="E3", actions=actions), seed=0, n_copies=2, n_steps=8, dest_head=2,
                     frontier=True, patch=2, deterministic=True, **kw)
    p.fit(96)
    return p


def _assert_numpy_and_canvas_equal_torch(p, sim):
    obs = sim.observe()
    flat = obs.reshape(-1, *obs.shape[2:])
    lt = p.logits(flat)[0].detach().numpy()
    na = p._numpy_actor()
    np.testing.assert_allclose(na(flat), lt, atol=1e-5)
    np.testing.assert_allclose(na.from_canvas(*sim.ego_canvas(p.config.ego_radius, np.float32)), lt, atol=1e-5)


def test_the_score_is_one_convolution_read_at_every_destination():
    torch.manual_seed(0)
    head = DestinationScore(5, 8, layers=1)
    obs = torch.rand(2, 5, 9, 9)
    got = head(obs)
    full = head.net(obs[:, :, 2:7, 2:7])[:, 0]  # the 3x3 score grid round the centre (4, 4)
    off, _ = move_offsets(8)
    want = torch.stack([full[:, 1 + dy, 1 + dx] for dy, dx in off], 1)
    assert torch.allclose(got, want)
    # the same weights judge every direction: a marker on the north destination scores north as the same
    # marker on the east destination scores east
    x, y = torch.zeros(1, 5, 9, 9), torch.zeros(1, 5, 9, 9)
    x[0, 3, 3, 4] = 1
    y[0, 3, 4, 5] = 1
    assert off[0].tolist() == [-1, 0] and off[1].tolist() == [0, 1]
    assert torch.allclose(head(x)[0, 0], head(y)[0, 1])
    assert not torch.allclose(head(x)[0, 0], head(torch.zeros(1, 5, 9, 9))[0, 0])


@pytest.mark.parametrize("name, actions", [("ppo", 4), ("a2c", 8), ("pg", 4)])
@pytest.mark.parametrize("mask", [True, False])
def test_numpy_and_canvas_logits_equal_torch(name, actions, mask):
    p = _tiny(name, actions, mask=mask)
    assert p.model.policy.dest is not None
    assert any(n.startswith("dest.") for n, _ in p.model.policy.named_parameters())
    sim = CoverageSim(p.config, 4, seed=1)
    sim.reset()
    _assert_numpy_and_canvas_equal_torch(p, sim)


def test_the_head_is_trained_and_reloads(tmp_path):
    p = make_planner("ppo", EnvConfig(map="E1"), seed=0, n_copies=2, n_steps=8, dest_head=2, mask=True)
    before = {k: v.clone() for k, v in p.build().policy.state_dict().items() if k.startswith("dest.")}
    p.learn(96)
    after = p.model.policy.state_dict()
    assert before and any(not torch.equal(before[k], after[k]) for k in before)
    q = make_planner("ppo", EnvConfig(map="E1")).load(p.save(tmp_path / "m.zip"))
    assert q.settings.dest_head == 2 and all(torch.equal(after[k], q.model.policy.state_dict()[k]) for k in after)
    r = make_planner("recurrent_ppo", EnvConfig(map="E1"), seed=0, n_copies=2, n_steps=8, dest_head=1, mask=True)
    r.fit(96)
    r2 = make_planner("recurrent_ppo", EnvConfig(map="E1")).load(r.save(tmp_path / "r.zip"))
    sim = CoverageSim(r2.config, 2, seed=0)
    sim.reset()
    obs = sim.observe().reshape(-1, *sim.observe().shape[2:])
    assert torch.allclose(r.logits(obs)[0], r2.logits(obs)[0])


def test_the_head_needs_the_ego_view():
    with pytest.raises(ValueError, match="dest_head"):
        make_planner("ppo", EnvConfig(map="E1"), dest_head=2, view="full")


def test_decentralized_mode_takes_the_recipe_heads(tmp_path):
    # one network per UAV, each with the mask, the destination head and the frontier-step bias
    # (study_modes trains the recipe in both modes): trains, never takes a blocked move, reloads the same
    kw = dict(mode="decentralized", mask=True, frontier_step=True, dest_head=2, frontier=True, patch=1,
              ego_radius=5, channels=[4, 8, 8], features_dim=16, n_copies=2, n_steps=8)
    p = make_planner("ppo", EnvConfig(map="E3"), seed=0, **kw)
    p.fit(96)
    agents = p.model.policy.agents
    assert len(agents) == 3 and all(a.dest is not None and a.step_bias is not None for a in agents)
    assert evaluate(p, episodes=1, seed=0).episodes[0].collisions_obstacle == 0
    q = make_planner("ppo", EnvConfig(map="E3"), **kw).load(p.save(tmp_path / "d.zip"))
    sim = CoverageSim(q.config, 1, seed=0)
    sim.reset()
    obs = sim.observe().reshape(-1, *sim.observe().shape[2:])
    assert torch.allclose(p.logits(obs)[0], q.logits(obs)[0])


def test_lr_decay_falls_to_zero_over_a_fit_and_survives_a_reload(tmp_path):
    p = make_planner("ppo", EnvConfig(map="E1"), seed=0, n_copies=2, n_steps=8, lr_decay=True,
                     learning_rate=1e-3)
    p.fit(96)
    sched = p.model.lr_schedule
    assert sched(1.0) == pytest.approx(1e-3) and sched(0.25) == pytest.approx(2.5e-4) and sched(0.0) == 0.0
    assert p.model.policy.optimizer.param_groups[0]["lr"] < 1e-3  # the last update used a decayed rate
    q = make_planner("ppo", EnvConfig(map="E1")).load(p.save(tmp_path / "m.zip"))
    assert q.settings.lr_decay and q.model.lr_schedule(0.5) == pytest.approx(5e-4)


def test_frontier_steps_read_the_sign_of_each_moves_distance_change():
    from planners.rl.masking import frontier_steps

    obs = np.zeros((1, 5, 5, 5), np.uint8)
    obs[0, 4] = 9
    obs[0, 4, 1, 2], obs[0, 4, 2, 3], obs[0, 4, 3, 2] = 8, 12, 9  # north closer, east further, south level
    want = [[-1, 1, 0, 0]]  # N, E, S, W
    assert frontier_steps(obs, 4).tolist() == want
    assert frontier_steps(torch.from_numpy(obs), 4).tolist() == want
    assert frontier_steps(obs, 5)[0, 4] == 0  # hover


@pytest.mark.parametrize("dest_head", [0, 2])
def test_frontier_step_bias_is_learnt_equal_in_numpy_and_reloads(tmp_path, dest_head):
    p = make_planner("ppo", EnvConfig(map="E3"), seed=0, n_copies=2, n_steps=8, frontier=True, patch=2,
                     mask=True, dest_head=dest_head, frontier_step=True, learning_rate=1e-2)
    p.fit(192)
    step = p.model.policy.step_bias
    assert step.shape == (3,) and step.abs().sum() > 0  # trained from zeros
    sim = CoverageSim(p.config, 4, seed=1)
    sim.reset()
    for _ in range(3):  # some covered cells, so the distances vary round the UAVs
        sim.step(np.random.default_rng(0).integers(0, 4, (4, 3)))
    _assert_numpy_and_canvas_equal_torch(p, sim)
    q = make_planner("ppo", EnvConfig(map="E3")).load(p.save(tmp_path / "m.zip"))
    assert q.settings.frontier_step and torch.equal(q.model.policy.step_bias, step)


def test_frontier_step_needs_the_frontier_channel():
    with pytest.raises(ValueError, match="frontier_step"):
        make_planner("ppo", EnvConfig(map="E1"), frontier_step=True)


def test_temperature_sharpens_sampling_and_is_an_acting_setting(tmp_path):
    p = make_planner("ppo", EnvConfig(map="E1"), seed=0, n_copies=2, n_steps=8, mask=True)
    p.fit(96)
    path = p.save(tmp_path / "m.zip")
    cold = make_planner("ppo", EnvConfig(map="E1"), temperature=0.01).load(path)
    assert cold.settings.temperature == 0.01
    sim = CoverageSim(cold.config, 1, seed=0)
    sim.reset()
    greedy = cold.logits(sim.observe().reshape(3, *sim.observe().shape[2:]))[0].argmax(1).numpy()
    for _ in range(5):
        assert (cold.act(sim)[0][0] == greedy).all()  # near-argmax at a low temperature
    with pytest.raises(ValueError, match="temperature"):
        make_planner("ppo", EnvConfig(map="E1"), temperature=0)


@pytest.mark.parametrize("name", ["a2c", "pg", "recurrent_ppo"])
def test_every_learner_takes_the_frontier_step_bias(name):
    p = make_planner(name, EnvConfig(map="E1"), seed=0, n_copies=2, n_steps=8, frontier=True, mask=True,
                     frontier_step=True)
    p.fit(48)
    assert p.model.policy.step_bias.shape == (3,)
    sim = CoverageSim(p.config, 1, seed=0)
    sim.reset(seed=0)
    a, _ = p.act(sim, p.reset(sim))
    assert a.shape == (1, 3)
