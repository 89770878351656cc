"""REINFORCE (vanilla policy gradient) as a small on-policy algorithm on SB3's classes.

SB3 has no plain policy gradient; A2C is not one (it bootstraps n-step returns from a learned critic).
This is Williams' REINFORCE:

1. collect ``n_steps`` per sub-env with the current policy (SB3's ``collect_rollouts``; the VecEnv must
   not ask for time-limit bootstrapping, see ``CoverageVecEnv(bootstrap_truncation=False)``);
2. Monte-Carlo reward-to-go ``G_t = sum_k gamma^k r_{t+k}`` to the end of each episode, never a learned
   value. Steps whose episode has not ended within the rollout have no complete return yet and are left
   out of this update (the episode's later steps, which do end, are used in the next one);
3. one gradient step on ``-mean(log pi(a_t|s_t) * A_t) - ent_coef * H``, with ``A_t = G_t`` or, with
   ``baseline=True``, ``A_t = G_t - V(s_t)`` where ``V`` is regressed on ``G_t`` (a baseline only: it
   never enters a return). The gradient is accumulated over minibatches and applied once; with
   ``minibatch_steps=True`` one step is taken per minibatch instead (one pass over the rollout in a random
   order from the generator the planner seeds, as SB3 shuffles): many small steps from one large, cheaply
   simulated rollout; every step after the first is slightly off-policy, as in one epoch of minibatch SGD.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.policies import ActorCriticPolicy


class REINFORCE(OnPolicyAlgorithm):
    """Monte-Carlo policy gradient with an optional learned baseline.

    :param baseline: subtract a learned state value ``V(s)`` (trained on the Monte-Carlo returns)
    :param normalize_advantage: standardise ``A_t`` over the batch
    :param batch_size: minibatch size for gradient accumulation (memory only; one optimizer step)
    """

    def __init__(self, policy: Any, env: Any, learning_rate: float = 1e-3, n_steps: int = 512,
                 gamma: float = 0.99, ent_coef: float = 0.01, vf_coef: float = 0.5, max_grad_norm: float = 0.5,
                 baseline: bool = True, normalize_advantage: bool = True, batch_size: int = 4096,
                 minibatch_steps: bool = False, **kwargs: Any):
        super().__init__(policy, env, learning_rate=learning_rate, n_steps=n_steps, gamma=gamma, gae_lambda=1.0,
                         ent_coef=ent_coef, vf_coef=vf_coef, max_grad_norm=max_grad_norm, use_sde=False,
                         sde_sample_freq=-1, supported_action_spaces=None, **kwargs)
        self.baseline = baseline
        self.normalize_advantage = normalize_advantage
        self.batch_size = batch_size
        self.minibatch_steps = minibatch_steps

    # ---- Monte-Carlo returns ------------------------------------------------------------------------------
    def mc_returns(self) -> tuple[np.ndarray, np.ndarray]:
        """``(returns, valid)`` of shape (n_steps, n_envs) from the current rollout buffer."""
        buf = self.rollout_buffer
        rewards, starts = buf.rewards, buf.episode_starts
        n = rewards.shape[0]
        ends = np.zeros_like(starts, dtype=bool)
        ends[:-1] = starts[1:] > 0
        ends[-1] = np.asarray(self._last_episode_starts, bool)
        g = np.zeros(rewards.shape[1], np.float64)
        seen = np.zeros(rewards.shape[1], bool)
        returns = np.zeros_like(rewards)
        valid = np.zeros_like(starts, dtype=bool)
        for t in range(n - 1, -1, -1):
            g = rewards[t] + self.gamma * g * ~ends[t]
            seen |= ends[t]
            returns[t] = g
            valid[t] = seen
        return returns, valid

    # ---- one REINFORCE update -----------------------------------------------------------------------------
    def train(self) -> None:
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        returns, valid = self.mc_returns()
        buf = self.rollout_buffer
        idx = np.flatnonzero(valid.reshape(-1))
        n_valid = len(idx)
        if n_valid == 0:
            self.logger.record("train/valid_fraction", 0.0)
            return
        obs = buf.observations.reshape(-1, *buf.obs_shape)
        actions = buf.actions.reshape(-1)
        g_all = returns.reshape(-1)[idx]
        # baseline values of the whole valid set first, so advantages are normalised over the batch
        with torch.no_grad():
            values = np.concatenate([
                self.policy.predict_values(torch.as_tensor(obs[idx[i:i + self.batch_size]], device=self.device))
                .cpu().numpy().reshape(-1) for i in range(0, n_valid, self.batch_size)]) if self.baseline \
                else np.zeros(n_valid)
        adv = g_all - values
        if self.normalize_advantage and n_valid > 1:
            adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        # torch's generator, as SB3's own minibatch shuffles: the planner swaps its private state into it
        order = torch.randperm(n_valid).numpy() if self.minibatch_steps else np.arange(n_valid)
        self.policy.optimizer.zero_grad()
        pg_sum = v_sum = ent_sum = 0.0
        for i in range(0, n_valid, self.batch_size):
            k = order[i:i + self.batch_size]
            j = idx[k]
            o = torch.as_tensor(obs[j], device=self.device)
            a = torch.as_tensor(actions[j], device=self.device).long()
            v, logp, ent = self.policy.evaluate_actions(o, a)
            w = 1.0 if self.minibatch_steps else len(j) / n_valid
            a_t = torch.as_tensor(adv[k], device=self.device, dtype=torch.float32)
            pg_loss = -(logp * a_t).mean()
            ent_loss = -ent.mean() if ent is not None else -(-logp).mean()
            loss = pg_loss + self.ent_coef * ent_loss
            if self.baseline:
                g_t = torch.as_tensor(g_all[k], device=self.device, dtype=torch.float32)
                v_loss = F.mse_loss(v.flatten(), g_t)
                loss = loss + self.vf_coef * v_loss
                v_sum += float(v_loss.detach()) * len(j) / n_valid
            (loss * w).backward()
            share = len(j) / n_valid
            pg_sum += float(pg_loss.detach()) * share
            ent_sum += float(ent_loss.detach()) * share
            if self.minibatch_steps:
                self._step()
        if not self.minibatch_steps:
            self._step()
        self.logger.record("train/policy_gradient_loss", pg_sum)
        self.logger.record("train/entropy_loss", ent_sum)
        if self.baseline:
            self.logger.record("train/value_loss", v_sum)
        self.logger.record("train/valid_fraction", n_valid / valid.size)
        self.logger.record("train/n_updates", self._n_updates)

    def _step(self) -> None:
        torch.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
        self.policy.optimizer.step()
        self.policy.optimizer.zero_grad()
        self._n_updates += 1

    def learn(self, total_timesteps: int, callback: Any = None, log_interval: int = 1, tb_log_name: str = "PG",
              reset_num_timesteps: bool = True, progress_bar: bool = False) -> REINFORCE:
        return super().learn(total_timesteps=total_timesteps, callback=callback, log_interval=log_interval,
                             tb_log_name=tb_log_name, reset_num_timesteps=reset_num_timesteps,
                             progress_bar=progress_bar)


__all__ = ["REINFORCE", "ActorCriticPolicy"]
