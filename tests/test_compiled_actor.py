"""The compiled actor (numba): the same logits as the numpy arithmetic and the torch policy, for every head."""

import numpy as np
import pytest

from envs.config import EnvConfig
from envs.sim import CoverageSim
from planners import make_planner
from planners.rl.compiled_actor import HAVE_NUMBA

pytestmark = pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed")


@pytest.mark.parametrize("kw", [
    {},  # the paper's four channels, no mask
    {"frontier": True, "patch": 2, "mask": True},
    {"frontier": True, "patch": 2, "mask": True, "dest_head": 2, "frontier_step": True},
    {"frontier": True, "mask": False, "dest_head": 1, "net_arch": [32, 16]},
])
@pytest.mark.parametrize("actions", [4, 8])
def test_compiled_logits_equal_numpy_and_torch(kw, actions):
    p = make_planner("ppo", EnvConfig(map="E3", actions=actions), seed=0, n_copies=2, n_steps=8, ego_radius=5,
                     channels=[4, 8, 8], features_dim=16, **kw)
    p.fit(48)
    sim = CoverageSim(p.config, 3, seed=2)
    sim.reset()
    rng = np.random.default_rng(0)
    for _ in range(4):
        sim.step(rng.integers(0, actions, (3, 3)))
    canvas = sim.ego_canvas(p.config.ego_radius, np.float32)
    na = p._numpy_actor()
    assert na.compiled
    got = na.from_canvas(*canvas)
    na.compiled = False
    ref = na.from_canvas(*canvas)
    obs = sim.observe()
    lt = p.logits(obs.reshape(-1, *obs.shape[2:]))[0].detach().numpy()
    np.testing.assert_allclose(got, ref, rtol=1e-5, atol=2e-5)
    np.testing.assert_allclose(got, lt, rtol=1e-5, atol=2e-5)


def test_a_planner_acts_the_same_compiled_or_not():
    p = make_planner("ppo", EnvConfig(map="E1"), seed=0, n_copies=2, n_steps=8, frontier=True, mask=True,
                     dest_head=2, frontier_step=True)
    p.fit(48)
    runs = []
    for compiled in (True, False):
        q = make_planner("ppo", EnvConfig(map="E1"), seed=3, n_copies=2, n_steps=8, frontier=True, mask=True,
                         dest_head=2, frontier_step=True)
        q.model = p.model
        q._numpy_actor().compiled = compiled
        sim = CoverageSim(q.scenario, 1, seed=0)
        sim.reset(seed=0)
        acts = []
        for _ in range(20):
            a, _ = q.act(sim)
            acts.append(a.copy())
            sim.step(a)
        runs.append(np.stack(acts))
    assert np.array_equal(*runs)


@pytest.mark.parametrize("kw", [{}, {"frontier": True, "patch": 2, "mask": True, "dest_head": 2,
                                     "frontier_step": True}])
def test_recurrent_actor_equals_torch_over_steps(kw):
    # the LSTM's state carried over 5 decisions: compiled, numpy and sb3-contrib's torch policy agree
    import torch

    p = make_planner("recurrent_ppo", EnvConfig(map="E3"), seed=0, n_copies=2, n_steps=8, ego_radius=5,
                     channels=[4, 8, 8], features_dim=16, lstm_hidden_size=8, **kw)
    p.fit(48)
    na = p._numpy_actor()
    assert na is not None and na.lstm is not None and na.compiled
    sim = CoverageSim(p.config, 2, seed=2)
    sim.reset()
    rng = np.random.default_rng(0)
    states = {"compiled": na.initial_state(6), "numpy": na.initial_state(6)}
    ts = (torch.zeros(1, 6, 8), torch.zeros(1, 6, 8))
    for _ in range(5):
        canvas = sim.ego_canvas(p.config.ego_radius, np.float32)
        na.compiled = True
        got = na.from_canvas(*canvas, states["compiled"])
        na.compiled = False
        ref = na.from_canvas(*canvas, states["numpy"])
        obs = sim.observe()
        with torch.inference_mode():
            lt, ts = p.logits(obs.reshape(-1, *obs.shape[2:]), ts)
        np.testing.assert_allclose(got, ref, rtol=1e-5, atol=2e-5)
        np.testing.assert_allclose(got, lt.numpy(), rtol=1e-5, atol=2e-5)
        np.testing.assert_allclose(states["compiled"][0], ts[0][0].numpy(), rtol=1e-5, atol=2e-5)
        sim.step(rng.integers(0, 4, (2, 3)))
    with pytest.raises(ValueError, match="needs its LSTM state"):
        na.from_canvas(*sim.ego_canvas(p.config.ego_radius, np.float32))
