"""A new generated map every episode (settings ``episode_maps``, ``episode_share``): seeded (same seed, same
maps), a copy swaps its map exactly when its episode ends, sizes and kinds come from the specs, bad specs are
one line, and the learners train on it; the rooms generator."""

import json

import numpy as np
import pytest

from bench.cli import main
from envs import EnvConfig
from envs.graph import reachable_from
from envs.maps import GENERATORS, MapError, load_map, rooms_map
from planners import make_planner
from planners.rl.vec_env import EpisodeMapSampler, EpisodeMapsVecEnv, parse_episode_maps

SPECS = ["random:8-12", "maze:9-13", "rooms:10-14"]
TINY = {"n_copies": 4, "n_steps": 16, "threads": 1}


def roll(env, steps, seed=0):
    """Step ``env`` with seeded random actions; the maps every copy flew, in order, and every observation."""
    rng = np.random.default_rng(seed)
    seen = [list(env.maps())]
    obs = [env.reset()]
    for _ in range(steps):
        env.step_async(rng.integers(0, env.action_space.n, env.num_envs))
        o, _, done, _ = env.step_wait()
        obs.append(o)
        if done.any():
            seen.append(list(env.maps()))
    return seen, obs


def gen_part(env):
    return env if isinstance(env, EpisodeMapsVecEnv) else next(e for e in env.envs if isinstance(e, EpisodeMapsVecEnv))


def test_same_seed_same_maps_and_another_seed_other_maps():
    cfg = EnvConfig(map="E1", i_max=6)
    make = lambda seed: make_planner("ppo", cfg, seed=seed, episode_maps=SPECS, episode_share=1.0, **TINY)  # noqa: E731
    a, b, c = (gen_part(make(s).make_env()) for s in (3, 3, 4))
    ma, oa = roll(a, 40)
    mb, ob = roll(b, 40)
    assert ma == mb and all(np.array_equal(x, y) for x, y in zip(oa, ob, strict=True))
    assert len({m for row in ma for m in row}) > 4 * 3  # many maps, not one per copy
    assert roll(c, 40)[0] != ma


def test_a_copy_flies_a_new_map_exactly_when_its_episode_ends():
    cfg = EnvConfig(map="E1", n_uavs=2, frontier=True, view="ego", ego_radius=11, starts="random")
    env = EpisodeMapsVecEnv(cfg, parse_episode_maps(SPECS), n_copies=3, seed=0)
    env.reset()
    rng = np.random.default_rng(1)
    before = env.maps()
    ended = 0
    for _ in range(400):
        env.step_async(rng.integers(0, 4, env.num_envs))
        obs, _, done, infos = env.step_wait()
        assert obs.shape == (6, 5, 23, 23)  # the ego view: one shape on every map size
        now = env.maps()
        for i in range(3):
            d = done[2 * i]
            assert d == done[2 * i + 1] and (now[i] != before[i]) == d
            if d:
                ended += 1
                assert infos[2 * i]["metrics"]["steps"] > 0 and "terminal_observation" in infos[2 * i]
                assert np.array_equal(obs[2 * i:2 * i + 2], env.envs[i]._flat_obs())
        before = now
    assert ended >= 3


def test_sizes_and_kinds_come_from_the_specs():
    specs = parse_episode_maps(["maze:9-11", "rooms:16"])
    s = EpisodeMapSampler(specs, 8, np.random.default_rng(0))
    kinds = set()
    for _ in range(40):
        grid, _ = s.draw()
        kind, h, w, seed = grid.name.split(":")
        kinds.add(kind)
        lo, hi = (9, 11) if kind == "maze" else (16, 16)
        assert grid.shape == (int(h), int(w)) and lo <= int(h) <= hi and lo <= int(w) <= hi
        assert np.array_equal(GENERATORS[kind](int(h), int(w), int(seed)).obstacle, grid.obstacle)
    assert kinds == {"maze", "rooms"}


@pytest.mark.parametrize("spec", ["cave:8-12", "maze:12-8", "random:2-9", "maze:x", "rooms:8-300", "maze"])
def test_a_bad_spec_is_one_line_and_leaves_no_folder(spec, tmp_path, capsys):
    with pytest.raises(ValueError, match="expected KIND:MIN-MAX"):
        parse_episode_maps([spec])
    out = tmp_path / "run"
    assert main(["train", "--planner", "ppo", "--map", "E1", "--no-progress", "--timesteps", "48", "--out", str(out),
                 "--set", f'episode_maps=["{spec}"]']) == 2
    assert capsys.readouterr().err.count("\n") == 1 and not out.exists()


def test_the_full_view_and_a_bad_share_are_refused():
    with pytest.raises(ValueError, match="ego view"):
        make_planner("ppo", EnvConfig(map="E1"), view="full", episode_maps=SPECS, **TINY).make_env()
    for share in (0, 1.5, "half", True):
        with pytest.raises(ValueError, match="episode_share"):
            make_planner("ppo", EnvConfig(map="E1"), episode_maps=SPECS, episode_share=share, **TINY).make_env()


@pytest.mark.parametrize("share,fixed", [(0.5, 2), (0.75, 1), (0.99, 1), (1.0, 0)])
def test_the_share_splits_the_copies(share, fixed):
    env = make_planner("ppo", EnvConfig(map="E1"), episode_maps=SPECS, episode_share=share, **TINY).make_env()
    assert env.num_envs == 4 * 3
    assert len(gen_part(env).envs) == 4 - fixed
    if fixed:
        assert env.envs[0].scenario.map.name == "E1" and env.envs[0].n_copies == fixed


@pytest.mark.parametrize("name", ["ppo", "a2c", "pg", "recurrent_ppo"])
def test_every_learner_trains_on_a_new_map_every_episode(name, tmp_path):
    params = {**TINY, "episode_maps": SPECS, "mask": True}
    if hasattr(make_planner(name, EnvConfig()).settings, "batch_size"):
        params["batch_size"] = 64
    p = make_planner(name, EnvConfig(map="E1", i_max=10), seed=0, **params).fit(480)
    assert p.num_timesteps >= 480 and len(set(gen_part(p.model.env).maps())) >= 2
    q = make_planner(name, EnvConfig(map="E1"), seed=0).load(p.save(tmp_path / "m.zip"))
    assert q.settings.episode_maps == SPECS and q.settings.episode_share == 0.75


def test_train_and_evaluate_with_episode_maps_from_the_cli(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "--planner", "ppo", "--map", "E1", "--no-progress", "--timesteps", "192", "--out", str(out),
                 "--set", "n_copies=4", "--set", "n_steps=16", "--set", "batch_size=64",
                 "--set", 'episode_maps=["random:12-16","rooms:12-16"]', "--set", "mask=true"]) == 0
    capsys.readouterr()
    assert main(["evaluate", "--planner", "ppo", "--map", "rooms:16:16:9001", "--episodes", "1", "--json",
                 "--model", str(out / "model.zip")]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["coverage"] > 0 and s["collisions_obstacle"] == 0


@pytest.mark.parametrize("h,w", [(4, 4), (12, 12), (16, 23), (32, 32), (64, 40)])
def test_rooms_maps_are_connected_rooms_and_seeded(h, w):
    for seed in range(5):
        m = rooms_map(h, w, seed)
        assert m.shape == (h, w) and np.array_equal(m.obstacle, rooms_map(h, w, seed).obstacle)
        assert (reachable_from(m.passable, [m.starts[0]]) | ~m.coverable).all()
        if min(h, w) >= 12:
            assert m.obstacle.mean() > 0.05  # walls, not an open field
    assert np.array_equal(load_map("rooms:16:16:3").obstacle, rooms_map(16, 16, 3).obstacle)
    with pytest.raises(MapError):
        load_map("rooms:16:x:3")
