"""``DecentralizedPolicy``: one independent actor-critic per UAV (no shared parameters).

The UAV index travels in the observation itself (the self channel holds ``u + 1`` at the UAV's cell, written
by :class:`planners.rl.vec_env.CoverageVecEnv` with ``tag_agents=True``), so every sample of a batch is
routed to its own UAV's network and UAV ``u``'s parameters get gradients only from UAV ``u``'s experience,
while all UAVs step the same environment in lock-step.
"""

from __future__ import annotations

from typing import Any, cast

import gymnasium
import torch
import torch.nn as nn
from stable_baselines3.common.policies import ActorCriticPolicy, BasePolicy

from planners.rl.masking import MaskedActorCriticPolicy
from planners.rl.networks import policy_logits


def split_agent_tag(obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(ids, clean_obs)`` from a tagged observation batch: ``ids`` = 0-based UAV index of each sample
    (the self channel's maximum minus one), ``clean_obs`` with the self channel back to 0/1."""
    self_ch = obs[:, 1]
    ids = self_ch.flatten(1).amax(1).long() - 1
    clean = obs.clone()
    clean[:, 1] = (self_ch > 0).to(obs.dtype)
    return ids, clean


class DecentralizedPolicy(BasePolicy):
    """``n_agents`` independent :class:`ActorCriticPolicy` networks; each sample goes to its UAV's one.

    Accepts the same keyword arguments as ``ActorCriticPolicy`` (passed to every per-UAV policy) plus
    ``n_agents`` and ``mask_view`` (None: no masking; else every per-UAV policy is a
    :class:`MaskedActorCriticPolicy` for that view, masking on the untagged observation). One optimizer holds
    all parameters; Adam's state is per parameter, so the per-UAV networks are updated independently (only
    gradient-norm clipping sees them together).
    """

    def __init__(self, observation_space: gymnasium.spaces.Space, action_space: gymnasium.spaces.Space,
                 lr_schedule: Any, n_agents: int = 3, mask_view: str | None = None, **kwargs: Any):
        optimizer_class = kwargs.get("optimizer_class", torch.optim.Adam)
        optimizer_kwargs = kwargs.get("optimizer_kwargs") or {}
        super().__init__(observation_space, action_space, normalize_images=False,
                         optimizer_class=optimizer_class, optimizer_kwargs=optimizer_kwargs)
        self.n_agents = n_agents
        self.mask_view = mask_view
        self._kwargs = kwargs
        agent_kw = dict(kwargs, mask_view=mask_view) if mask_view is not None else kwargs
        agent_cls = MaskedActorCriticPolicy if mask_view is not None else ActorCriticPolicy
        self.agents = nn.ModuleList(agent_cls(observation_space, action_space, lr_schedule, **agent_kw)
                                    for _ in range(n_agents))
        for a in self.policies:
            a.optimizer = None  # type: ignore[assignment]  # the one optimizer below holds them all
        self.optimizer = optimizer_class(self.parameters(), lr=lr_schedule(1), **optimizer_kwargs)

    @property
    def policies(self) -> list[ActorCriticPolicy]:
        """The per-UAV actor-critics (``agents`` typed as what they are)."""
        return cast(list[ActorCriticPolicy], list(self.agents))

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(self._kwargs, n_agents=self.n_agents, mask_view=self.mask_view)
        return data

    def _route(self, obs: torch.Tensor) -> tuple[torch.Tensor, list[torch.Tensor]]:
        ids, clean = split_agent_tag(obs.float())
        if ids.min() < 0 or ids.max() >= self.n_agents:
            raise ValueError(f"decentralized policy for {self.n_agents} UAVs got an observation tagged "
                             f"{int(ids.max()) + 1} (untagged or wrong UAV count)")
        return clean, [torch.nonzero(ids == u).squeeze(1) for u in range(self.n_agents)]

    def forward(self, obs: torch.Tensor, deterministic: bool = False
                ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        clean, groups = self._route(obs)
        n = obs.shape[0]
        actions = torch.zeros(n, dtype=torch.long, device=obs.device)
        values = torch.zeros(n, 1, device=obs.device)
        logp = torch.zeros(n, device=obs.device)
        for agent, idx in zip(self.policies, groups, strict=True):
            if len(idx):
                a, v, lp = agent(clean[idx], deterministic)
                actions[idx], values[idx], logp[idx] = a.long(), v, lp
        return actions, values, logp

    def evaluate_actions(self, obs: torch.Tensor, actions: torch.Tensor
                         ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        clean, groups = self._route(obs)
        n = obs.shape[0]
        values = torch.zeros(n, 1, device=obs.device)
        logp = torch.zeros(n, device=obs.device)
        ent = torch.zeros(n, device=obs.device)
        for agent, idx in zip(self.policies, groups, strict=True):
            if len(idx):
                v, lp, e = agent.evaluate_actions(clean[idx], actions[idx])
                values = values.index_put((idx,), v)
                logp = logp.index_put((idx,), lp)
                if e is not None:  # SB3 returns None for distributions without a closed-form entropy
                    ent = ent.index_put((idx,), e)
        return values, logp, ent

    def predict_values(self, obs: torch.Tensor) -> torch.Tensor:
        clean, groups = self._route(obs)
        values = torch.zeros(obs.shape[0], 1, device=obs.device)
        for agent, idx in zip(self.policies, groups, strict=True):
            if len(idx):
                values[idx] = agent.predict_values(clean[idx])
        return values

    def _predict(self, observation: torch.Tensor, deterministic: bool = False  # type: ignore[override]
                 ) -> torch.Tensor:
        return self.forward(observation, deterministic)[0]

    def action_logits(self, obs: torch.Tensor, agent_ids: torch.Tensor) -> torch.Tensor:
        """Action logits of untagged observations ``obs`` for UAVs ``agent_ids`` (used by ``act``)."""
        out = torch.empty(obs.shape[0], int(self.action_space.n), device=obs.device)  # type: ignore[attr-defined]
        for u, agent in enumerate(self.policies):
            idx = torch.nonzero(agent_ids == u).squeeze(1)
            if len(idx):
                out[idx] = policy_logits(agent, obs[idx])
        return out
