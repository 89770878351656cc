"""Learners on unknown maps: they train and act on the team's belief (unknown cells in channel 0)."""

import numpy as np

from envs.config import UNKNOWN, EnvConfig
from envs.sim import CoverageSim
from planners import PLANNERS, make_planner


def test_learners_declare_unknown_maps():
    for name in ("ppo", "a2c", "pg", "recurrent_ppo"):
        assert PLANNERS[name].supports_sensing(1) and PLANNERS[name].supports_sensing("known")


def test_a_policy_trained_on_beliefs_sees_unknown_cells_and_acts(tmp_path):
    cfg = EnvConfig(map="E2", sensing=1)
    p = make_planner("ppo", cfg, seed=0, n_copies=2, n_steps=8, mask=True, frontier=True, frontier_step=True,
                     dest_head=2, ego_radius=5, channels=[4, 8, 8], features_dim=16)
    p.fit(96)
    q = make_planner("ppo", cfg).load(p.save(tmp_path / "m.zip"))
    assert q.trained_on["sensing"] == 1
    sim = CoverageSim(q.config, 1, seed=0)
    sim.reset(seed=0)
    obs = sim.observe()
    assert (obs[:, :, 0] == UNKNOWN).any()  # the policy's input holds unseen cells
    na = q._numpy_actor()
    flat = obs.reshape(-1, *obs.shape[2:])
    np.testing.assert_allclose(na.from_canvas(*sim.ego_canvas(q.config.ego_radius, np.float32)),
                               q.logits(flat)[0].detach().numpy(), rtol=1e-5, atol=2e-5)
    a, _ = q.act(sim)
    assert a.shape == (1, 3)


def test_the_shipped_default_on_an_unknown_map_is_the_belief_model():
    from planners.rl.paths import MODEL_DIR

    known = make_planner("ppo", EnvConfig(map="E1")).default_model_path()
    unknown = make_planner("ppo", EnvConfig(map="E1", sensing=2)).default_model_path()
    assert known.name == "ppo_E1_3uav.zip"
    want = "ppo_E1_3uav_sensing1.zip" if (MODEL_DIR / "ppo_E1_3uav_sensing1.zip").exists() else "ppo_E1_3uav.zip"
    assert unknown.name == want


def test_a_known_map_model_is_refused_on_an_unknown_map_in_one_line(tmp_path):
    import pytest

    p = make_planner("ppo", EnvConfig(map="E1"), seed=0, n_copies=2, n_steps=8, ego_radius=5,
                     channels=[4, 8, 8], features_dim=16)
    p.fit(48)
    path = p.save(tmp_path / "known.zip")
    with pytest.raises(ValueError, match="trained on known maps and cannot play an unknown map") as exc:
        make_planner("ppo", EnvConfig(map="E1", sensing=2)).load(path)
    assert "\n" not in str(exc.value)
    make_planner("ppo", EnvConfig(map="E1")).load(path)  # the known map still loads it


def test_a_belief_model_plays_the_known_map_too(tmp_path):
    p = make_planner("ppo", EnvConfig(map="E1", sensing=1), seed=0, n_copies=2, n_steps=8, ego_radius=5,
                     channels=[4, 8, 8], features_dim=16)
    p.fit(48)
    q = make_planner("ppo", EnvConfig(map="E1")).load(p.save(tmp_path / "belief.zip"))
    assert q.trained_on["sensing"] == 1
