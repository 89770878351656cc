"""Learning from demonstrations (planners.rl.demonstrations): the expert's flights become samples, the cloned
policy imitates them, and a demonstrations recipe is reproducible (same seed, same model)."""

import numpy as np
import pytest
import torch

from envs import EnvConfig
from planners import make_planner
from planners.rl.demonstrations import fly_demonstrations
from planners.rl.vec_env import parse_episode_maps

SMALL = dict(mask=True, frontier=True, ego_radius=5, channels=[4, 8, 8], features_dim=16, net_arch=[16], n_copies=2,
             n_steps=16, batch_size=96, episode_maps=["random:8-10", "maze:8-10"], episode_share=1.0,
             demonstrations="greedy", demo_maps=4,
             demo_epochs=12)


def _params(p) -> list[np.ndarray]:
    return [t.detach().numpy().copy() for t in p.model.policy.parameters()]


def test_the_samples_are_the_experts_moves_in_the_learners_observation():
    cfg = EnvConfig(map="E1", n_uavs=3, actions=4, view="ego", ego_radius=5, frontier=True)
    d = fly_demonstrations("greedy", cfg, parse_episode_maps(["random:8-10"]), 3, seed=0, gamma=0.99,
                           reward_scale=0.1)
    assert d.obs.shape[1:] == (5, 11, 11) and d.obs.dtype == np.uint8
    assert len(d.obs) == len(d.actions) == len(d.returns) > 0
    assert ((d.actions >= 0) & (d.actions < 4)).all()  # holds and finished UAVs are no policy action
    assert len(d.maps) == 3 and all(m.startswith("random:") for m in d.maps)


def test_same_seed_same_model_and_the_clone_imitates():
    cfg = EnvConfig(map="E1", n_uavs=3, actions=4)
    a = make_planner("ppo", cfg, seed=3, **SMALL).fit(96)
    b = make_planner("ppo", cfg, seed=3, **SMALL).fit(96)
    for x, y in zip(_params(a), _params(b), strict=True):
        np.testing.assert_array_equal(x, y)
    info = a.info["demonstrations"]
    assert info["expert"] == "greedy" and info["maps"] == 4 and info["samples"] > 0
    # the clone agrees with the expert more often than the same network untrained does
    untrained = make_planner("ppo", cfg, seed=3, **{**SMALL, "demonstrations": ""})
    untrained.build()
    d = fly_demonstrations("greedy", a.train_config(), parse_episode_maps(SMALL["episode_maps"]), 4, seed=3,
                           gamma=0.99, reward_scale=0.1)
    with torch.no_grad():
        probs = untrained.model.policy.get_distribution(torch.from_numpy(d.obs).float()).distribution.probs
    assert info["accuracy"] > float((probs.argmax(1).numpy() == d.actions).mean()) + 0.1
    c = make_planner("ppo", cfg, seed=4, **SMALL).fit(96)
    assert any(not np.array_equal(x, y) for x, y in zip(_params(a), _params(c), strict=True))


def test_the_global_random_state_is_untouched():
    torch.manual_seed(123)
    np.random.seed(123)  # noqa: NPY002 - the global state is what this test checks
    make_planner("ppo", EnvConfig(map="E1", n_uavs=3), seed=0, **SMALL).fit(96)
    after = (torch.rand(1).item(), np.random.random())  # noqa: NPY002
    torch.manual_seed(123)
    np.random.seed(123)  # noqa: NPY002 - the global state is what this test checks
    assert after == (torch.rand(1).item(), np.random.random())  # noqa: NPY002


DAGGER = dict(SMALL, demo_maps=3, demo_epochs=2, dagger_rounds=2, dagger_maps=2, dagger_epochs=1, shield=True,
              dagger_maps_from=["random:8-9"])


def test_dagger_labels_the_clones_own_flights_and_is_reproducible():
    """Each DAgger round adds samples from the clone's own flights (its states, the expert's labels), and the
    whole procedure is seeded: same seed, same model."""
    cfg = EnvConfig(map="E1", n_uavs=3, actions=4)
    a = make_planner("ppo", cfg, seed=3, **DAGGER).fit(0)
    b = make_planner("ppo", cfg, seed=3, **DAGGER).fit(0)
    for x, y in zip(_params(a), _params(b), strict=True):
        np.testing.assert_array_equal(x, y)
    info = a.info["demonstrations"]
    assert len(info["dagger"]) == 2 and info["maps"] == 3 + 2 * 2
    assert all(r["maps"] == 2 and r["samples"] > 0 for r in info["dagger"])
    plain = make_planner("ppo", cfg, seed=3, **{**DAGGER, "dagger_rounds": 0}).fit(0)
    assert "dagger" not in plain.info["demonstrations"]
    assert info["samples"] == plain.info["demonstrations"]["samples"] + sum(r["samples"] for r in info["dagger"])


def test_dagger_labels_are_the_online_experts_moves():
    """On the clone's flight the labels are what the expert's receding-horizon form plays from the same state."""
    from envs.sim import CoverageSim, Scenario
    from planners.rl.demonstrations import _fly

    cfg = EnvConfig(map="E1", n_uavs=3, actions=4, view="ego", ego_radius=5, frontier=True)
    learner = make_planner("ppo", cfg, seed=0, **{**SMALL, "demonstrations": ""})
    learner.build()
    sim = CoverageSim(Scenario(cfg), 1, seed=5)
    sim.reset()
    _, labels, _ = _fly(learner, sim, make_planner("greedy", cfg, seed=0))
    sim2, probe = CoverageSim(Scenario(cfg), 1, seed=5), make_planner("greedy", cfg, seed=0)
    sim2.reset()
    learner2 = make_planner("ppo", cfg, seed=0, **{**SMALL, "demonstrations": ""})
    learner2.build()
    learner2.model.policy.load_state_dict(learner.model.policy.state_dict())
    ls, ps = learner2.reset(sim2), probe.reset(sim2)
    for t in range(len(labels)):
        want, ps = probe.act(sim2, ps)
        np.testing.assert_array_equal(labels[t], want[0])
        a, ls = learner2.act(sim2, ls)
        sim2.step(a)


@pytest.mark.parametrize("bad", [dict(demonstrations="ppo"), dict(demonstrations="greedy", mode="decentralized"),
                                 dict(demonstrations="darp", dagger_rounds=1)])
def test_refused_with_one_line(bad):
    with pytest.raises(ValueError, match="demonstrations"):
        make_planner("ppo", EnvConfig(map="E1", n_uavs=3), **bad)


def test_refused_for_the_lstm():
    with pytest.raises(ValueError, match="LSTM"):
        make_planner("recurrent_ppo", EnvConfig(map="E1", n_uavs=3), demonstrations="greedy")


def test_train_zero_agent_steps_keeps_the_clone(tmp_path, capsys):
    """`uavbench train --timesteps 0` with demonstrations: the cloned policy alone, scored on the validation maps
    (a candidate like any checkpoint), its cost in the curve and train.json; without demonstrations, exit 2."""
    import json

    from bench.cli import main

    out = tmp_path / "bc"
    argv = ["train", "--planner", "ppo", "--map", "E1", "--timesteps", "0", "--set", "demonstrations=greedy",
            "--set", "demo_maps=2", "--set", "demo_epochs=1", "--set", "mask=true", "--set",
            'episode_maps=["random:8-10"]', "--val-maps", "random:8:8:9001", "--val-episodes", "1", "--out", str(out),
            "--no-progress"]
    assert main(argv) == 0
    assert (out / "model.zip").is_file() and (out / "best.zip").is_file()
    points = json.loads((out / "validation.json").read_text())["points"]
    assert [p["timesteps"] for p in points] == [0]
    train = json.loads((out / "train.json").read_text())
    assert train["num_timesteps"] == 0 and train["demonstrations"]["maps"] == 2
    p = make_planner("ppo", EnvConfig(map="E1", n_uavs=3)).load(out / "model.zip")
    assert p.info["curve"]["wall_s"][0] > 0  # what the flights and the cloning cost
    capsys.readouterr()
    assert main(["train", "--planner", "ppo", "--map", "E1", "--timesteps", "0", "--out", str(tmp_path / "x")]) == 2
    assert "0 only with demonstrations" in capsys.readouterr().err


def test_the_task_map_gets_its_share_of_the_flights():
    cfg = EnvConfig(map="E1", n_uavs=3, actions=4, view="ego", ego_radius=5, frontier=True)
    d = fly_demonstrations("greedy", cfg, parse_episode_maps(["random:8-10"]), 8, seed=1, gamma=0.99,
                           reward_scale=0.1, share=0.5)
    kinds = {m.split(":")[0] for m in d.maps}
    assert "random" in kinds and len(kinds) == 2  # generated maps and E1's own
