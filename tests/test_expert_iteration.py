"""Expert iteration (``demonstrations='policy'``): a trained model, searched over its own sampled flights, is the
expert a fresh network is cloned from; reproducible, on the maps the other experts fly, refused when incomplete."""

import numpy as np
import pytest

from envs import EnvConfig
from planners import make_planner
from planners.rl.demonstrations import fly_demonstrations, fly_searched
from planners.rl.vec_env import parse_episode_maps

SMALL = dict(mask=True, shield=True, frontier=True, ego_radius=5, channels=[4, 8, 8], features_dim=16, net_arch=[16],
             n_copies=2, n_steps=16, batch_size=96, episode_maps=["random:8-10", "maze:8-10"], episode_share=1.0,
             demonstrations="greedy", demo_maps=4, demo_epochs=6, temperature=0.5)
CFG = EnvConfig(map="E1", n_uavs=3, actions=4)


@pytest.fixture(scope="module")
def teacher(tmp_path_factory):
    path = tmp_path_factory.mktemp("teacher") / "teacher.zip"
    make_planner("ppo", CFG, seed=1, **SMALL).fit(96).save(path)
    return str(path)


def _student(teacher: str, seed: int = 3, **extra):
    return make_planner("ppo", CFG, seed=seed, **{**SMALL, "demonstrations": "policy", "demo_policy": teacher,
                                                   "demo_samples": 4, "demo_maps": 3, **extra})


def _params(p) -> list[np.ndarray]:
    return [t.detach().numpy().copy() for t in p.model.policy.parameters()]


def test_same_seed_same_model(teacher):
    a, b = _student(teacher).fit(96), _student(teacher).fit(96)
    for x, y in zip(_params(a), _params(b), strict=True):
        np.testing.assert_array_equal(x, y)
    info = a.info["demonstrations"]
    assert info["expert"] == "policy" and info["maps"] == 3 and info["samples"] > 0


def test_the_searched_policy_flies_the_maps_the_other_experts_fly(teacher):
    s = _student(teacher)
    d = fly_searched(s, parse_episode_maps(SMALL["episode_maps"]), 3)
    g = fly_demonstrations("greedy", s.train_config(), parse_episode_maps(SMALL["episode_maps"]), 3, seed=3,
                           gamma=0.99, reward_scale=0.1)
    assert d.maps == g.maps and d.obs.shape[1:] == g.obs.shape[1:]
    assert ((d.actions >= 0) & (d.actions < 4)).all()
    assert all(t > 0 for t in d.steps)


@pytest.mark.parametrize("bad", [dict(demo_policy=""), dict(demo_policy="no/such/model.zip")])
def test_refused_with_one_line(teacher, bad):
    with pytest.raises(ValueError, match="demo_policy"):
        _student(teacher, **bad)


def test_a_model_without_policy_demonstrations_refused(teacher):
    with pytest.raises(ValueError, match="demo_policy"):
        make_planner("ppo", CFG, demo_policy=teacher)
