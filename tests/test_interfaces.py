"""The PettingZoo ParallelEnv, the Gymnasium view (SB3's check_env) and the SB3 VecEnv bridge."""

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

from envs import EnvConfig, parallel_env


@pytest.mark.parametrize("actions", [4, 5, 8])
def test_pettingzoo_parallel_api(actions):
    parallel_api_test(parallel_env(map="E1", n_uavs=3, actions=actions), num_cycles=300)


@pytest.mark.parametrize("frontier", [False, True])
def test_pettingzoo_parallel_api_ego_random_starts(frontier):
    parallel_api_test(parallel_env(map="E3", n_uavs=4, view="ego", starts="random", reward="T1", frontier=frontier),
                      num_cycles=200)


def test_pettingzoo_seed_test():
    parallel_seed_test(lambda: parallel_env(map="E2", n_uavs=3, starts="random"))


def test_pettingzoo_episode_end_reports_metrics():
    env = parallel_env(map="E1", n_uavs=3, i_max=5)
    env.reset(seed=0)
    for _ in range(5):
        obs, rew, term, trunc, infos = env.step({a: 1 for a in env.agents})
    assert all(trunc.values()) and env.agents == []
    assert infos["uav_0"]["metrics"]["steps"] == 5


def test_sb3_check_env_on_gymnasium_view():
    from stable_baselines3.common.env_checker import check_env

    from envs.gym_env import CoverageEnv

    check_env(CoverageEnv(EnvConfig(map="E1", n_uavs=3)), warn=True)
    check_env(CoverageEnv(EnvConfig(map="E3", n_uavs=2, frontier=True)), warn=True)  # the 5-channel image


def test_vecenv_bridge_autoreset_and_infos():
    from stable_baselines3.common.vec_env import VecEnv

    from planners.rl.vec_env import CoverageVecEnv

    env = CoverageVecEnv(EnvConfig(map="E1", n_uavs=3, i_max=4), n_copies=2, seed=0)
    assert isinstance(env, VecEnv) and env.num_envs == 6
    obs = env.reset()
    assert obs.shape == (6, 4, 12, 12) and obs.dtype == np.uint8
    for _t in range(4):
        obs, rew, dones, infos = env.step(np.full(6, 2))  # south
    assert dones.all() and rew.shape == (6,)
    for _i, info in enumerate(infos):
        assert info["TimeLimit.truncated"] is True
        assert info["terminal_observation"].shape == (4, 12, 12)
        assert info["metrics"]["steps"] == 4 and "l" in info["episode"]
    # reset copies start again: covered channel back to the start cells only
    assert obs[0, 3].sum() == 3 and not np.array_equal(obs[0, 3], infos[0]["terminal_observation"][3])


def test_vecenv_trains_sb3_ppo_briefly():
    import torch
    from stable_baselines3 import PPO

    from planners.rl.vec_env import CoverageVecEnv

    torch.set_num_threads(1)
    env = CoverageVecEnv(EnvConfig(map="E1", n_uavs=3), n_copies=2, seed=0)
    model = PPO("MlpPolicy", env, n_steps=16, batch_size=48, n_epochs=1, seed=0, device="cpu")
    model.learn(96)
    assert model.num_timesteps >= 96
