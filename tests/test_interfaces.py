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
    assert infos["uav_0"]["metric_steps"] == 5.0 and "metrics" not in infos["uav_0"]  # numbers only by default
    env = parallel_env(map="E1", n_uavs=3, i_max=5, metrics_info=True)  # the whole dict, opt-in
    env.reset(seed=0)
    for _ in range(5):
        obs, rew, term, trunc, infos = env.step({a: 1 for a in env.agents})
    m = infos["uav_0"]["metrics"]
    assert m["steps"] == 5 and infos["uav_1"]["metric_coverage"] == m["coverage"]
    assert infos["uav_0"]["metric_full_coverage_step"] == -1.0 and m["full_coverage_step"] is None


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


def test_torchrl_collector_on_the_defaults_through_episode_ends():
    """TorchRL's wrapper and collector on the env's defaults (uint8 images, no option): the flattened metrics
    reach the batch at each episode's last step; then docs/env.md's flatten for an MLP policy."""
    pytest.importorskip("torchrl")
    import torch
    from tensordict.nn import TensorDictModule
    from torchrl.collectors import Collector
    from torchrl.envs import FlattenObservation, TransformedEnv
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper
    from torchrl.envs.utils import check_env_specs
    from torchrl.modules import MultiAgentMLP

    env = PettingZooWrapper(parallel_env(map="E1", n_uavs=3, i_max=10), categorical_actions=True)
    check_env_specs(env)
    col = Collector(env, None, frames_per_batch=25, total_frames=25)
    td = next(iter(col))
    col.shutdown()
    done = td["next", "uav", "done"][..., 0, 0]
    steps = td["next", "uav", "info", "metric_steps"][:, 0]
    assert int(done.sum()) == 2 and torch.equal(steps[done], torch.tensor([10.0, 10.0])) and not steps[~done].any()
    # docs/env.md's lines: float images, flattened for an MLP
    env = TransformedEnv(PettingZooWrapper(parallel_env(map="E1", n_uavs=3, i_max=10, obs_dtype="float32"),
                                           categorical_actions=True),
                         FlattenObservation(-3, -1, in_keys=[("uav", "observation")]))
    n_obs = env.observation_spec["uav", "observation"].shape[-1]
    mlp = MultiAgentMLP(n_obs, env.full_action_spec["uav", "action"].space.n, n_agents=3, centralised=False,
                        share_params=True, depth=2, num_cells=64)
    policy = TensorDictModule(lambda obs: mlp(obs).argmax(-1), in_keys=[("uav", "observation")],
                              out_keys=[("uav", "action")])
    td = env.rollout(12, policy, break_when_any_done=False)
    assert td["uav", "observation"].shape == (12, 3, 4 * 12 * 12)
    assert float(td["next", "uav", "info", "metric_steps"].max()) == 10.0
