"""Networks of the RL planners: a small CNN for the 4-channel coverage image, and the decentralized policy.

``CoverageCNN`` (the paper's Fig. 2, sized for 12x12 maps and ego windows): SB3's NatureCNN needs at least
36x36 inputs (8x8 stride-4 kernels); this one is three 3x3 convolutions, the last two with stride 2, then
one linear layer::

    (4, h, w) -> conv3x3/s1 16 -> conv3x3/s2 32 -> conv3x3/s3 32 -> flatten -> linear features_dim

(strides ``s1, s2, s3`` are settings: ``(1, 2, 2)`` for the 12x12 full view, ``(2, 2, 2)`` for the 23x23
ego window: 23 -> 12 -> 6 -> 3, about 4x cheaper than stride 1 first, and every cell is still seen).

Channel 0 of the observation holds 0/1/2 (free/no-fly/obstacle) and is fed as is (no /255 scaling).

The LSTM configurations of the paper's Fig. 3 are sb3-contrib's ``RecurrentActorCriticPolicy`` on top of
this CNN (``lstm="actor"``: LSTM feature extractor in the actor, feed-forward critic; ``lstm="both"``: an
LSTM in the critic as well); see :mod:`planners.rl.sb3_planners`.

Invalid-move masking (setting ``mask``): :class:`MaskedActorCriticPolicy` and
:class:`MaskedRecurrentActorCriticPolicy` add :data:`MASK_LOGIT` to the logit of every move whose destination
is off the map or an obstacle, in sampling, ``log_prob`` and entropy (``forward``, ``evaluate_actions``,
``get_distribution``), so every SB3 algorithm (PPO, A2C, REINFORCE, RecurrentPPO) trains the masked policy
with no change of its own. The mask is read from the observation itself (:func:`blocked_moves`: channel 0 is 2
exactly on obstacle and off-map cells; no-fly zones, 1, are penalised, never blocked, and stay allowed);
hover is never masked.

``DecentralizedPolicy``: one independent actor-critic per UAV (no shared parameters). The UAV index
travels in the observation itself (the self channel holds ``u + 1`` at the UAV's cell, written by
:class:`planners.rl.vec_env.CoverageVecEnv` with ``tag_agents=True``), so every sample of a batch is
routed to its own UAV's network and UAV ``u``'s parameters get gradients only from UAV ``u``'s
experience, while all UAVs step the same environment in lock-step.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import Any, cast

import gymnasium
import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
from sb3_contrib.common.recurrent.policies import RecurrentActorCriticPolicy
from stable_baselines3.common.distributions import Distribution
from stable_baselines3.common.policies import ActorCriticPolicy, BasePolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

from envs.sim import ACTION_HEADINGS, HEADINGS


class CoverageCNN(BaseFeaturesExtractor):
    """Small CNN feature extractor for (C, h, w) coverage images (C = 4, or 5 with the frontier channel;
    any h, w >= 3).

    :param observation_space: the image space
    :param features_dim: size of the output feature vector
    :param channels: output channels of the three convolutions
    :param strides: their strides (``(2, 2, 1)`` for the 23x23 ego window: 23 -> 12 -> 6 -> 6)
    :param input_scale: per input channel, a factor applied before the first convolution (None: none);
        the ``frontier`` channel's distances (0-63) are scaled to the range of the 0/1/2 channels
    :param patch: radius of a local patch, the (2p+1) x (2p+1) cells round the image centre (the UAV, in
        an ego window), fed to the linear layer beside the convolutions' output (0: none). Strided
        convolutions blur which neighbour is a wall; the patch gives the exact neighbourhood
    """

    def __init__(self, observation_space: gymnasium.spaces.Box, features_dim: int = 128,
                 channels: tuple[int, int, int] = (16, 32, 32), strides: tuple[int, int, int] = (1, 2, 2),
                 input_scale: tuple[float, ...] | None = None, patch: int = 0):
        super().__init__(observation_space, features_dim)
        c_in, h, w = observation_space.shape
        if patch < 0 or 2 * patch + 1 > min(h, w):
            raise ValueError(f"patch radius {patch} does not fit a {h}x{w} image")
        self.patch = int(patch)
        if input_scale is not None and len(input_scale) != c_in:
            raise ValueError(f"input_scale has {len(input_scale)} factors for {c_in} input channels")
        # not persistent: a setting (rebuilt from the saved policy_kwargs), not a learned weight
        scale = None if input_scale is None else torch.tensor(input_scale, dtype=torch.float32).view(-1, 1, 1)
        self.register_buffer("input_scale", scale, persistent=False)
        layers: list[nn.Module] = []
        for c_out, s in zip(channels, strides, strict=True):
            layers += [nn.Conv2d(c_in, c_out, 3, stride=s, padding=1), nn.ReLU()]
            c_in = c_out
        self.conv = nn.Sequential(*layers, nn.Flatten())
        with torch.no_grad():
            n = self.conv(torch.zeros(1, *observation_space.shape)).shape[1]
        n_patch = observation_space.shape[0] * (2 * patch + 1) ** 2 if patch else 0
        self.head = nn.Sequential(nn.Linear(n + n_patch, features_dim), nn.ReLU())

    input_scale: torch.Tensor | None

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        if self.input_scale is not None:
            obs = obs * self.input_scale
        x = self.conv(obs)
        if self.patch:
            p, cy, cx = self.patch, obs.shape[2] // 2, obs.shape[3] // 2
            x = torch.cat([x, obs[:, :, cy - p:cy + p + 1, cx - p:cx + p + 1].flatten(1)], 1)
        return self.head(x)


# ---- invalid-move masking ---------------------------------------------------------------------------------
#: the logit given to a blocked move: finite, so softmax, log_prob and entropy stay finite (its probability
#: underflows to exactly 0 in float32, so it is never sampled), yet far below any logit a network outputs
MASK_LOGIT = -1e8
MASK_VIEWS = ("ego", "full")


def move_offsets(n_actions: int) -> tuple[np.ndarray, np.ndarray]:
    """``(offsets, moves)``: per action its (drow, dcol) and whether it is a move (hover: (0, 0), False)."""
    heads = ACTION_HEADINGS[n_actions]
    off = np.array([HEADINGS[h] if h >= 0 else (0, 0) for h in heads], np.int64)
    return off, np.array([h >= 0 for h in heads])


def blocked_moves(obs: Any, n_actions: int, view: str) -> Any:
    """(N, n_actions) bool: the moves of each observed UAV whose destination is off the map or an obstacle,
    read from a (N, C, h, w) observation batch (torch tensor or numpy array, any dtype): channel 0 holds 2
    there, in both views (the ego window pads off-map cells with 2). ``ego``: the UAV is the window centre;
    ``full``: the UAV is where the self channel is > 0 (1, or ``u + 1`` when tagged), and the map is padded
    with a ring of 2s for the off-map neighbours. A diagonal move checks its destination only, as the
    simulator does; hover is never blocked."""
    if view not in MASK_VIEWS:
        raise ValueError(f"invalid-move mask: view must be one of {', '.join(MASK_VIEWS)}, got {view!r}")
    off, moves = move_offsets(n_actions)
    is_torch = isinstance(obs, torch.Tensor)
    n, h, w = obs.shape[0], obs.shape[2], obs.shape[3]
    if view == "ego":
        ch0 = obs[:, 0].reshape(n, h * w)
        idx = (h // 2 + off[:, 0]) * w + (w // 2 + off[:, 1])
        vals = ch0[:, torch.from_numpy(idx)] if is_torch else ch0[:, idx]
    else:
        wp = w + 2
        rel = off[:, 0] * wp + off[:, 1]
        if is_torch:
            ch0 = F.pad(obs[:, 0].float(), (1, 1, 1, 1), value=2.0).reshape(n, -1)
            pos = obs[:, 1].reshape(n, -1).argmax(1)
            at = (pos // w + 1) * wp + pos % w + 1
            vals = torch.gather(ch0, 1, at[:, None] + torch.from_numpy(rel)[None])
        else:
            ch0 = np.pad(obs[:, 0], ((0, 0), (1, 1), (1, 1)), constant_values=2).reshape(n, -1)
            pos = obs[:, 1].reshape(n, -1).argmax(1)
            at = (pos // w + 1) * wp + pos % w + 1
            vals = np.take_along_axis(ch0, at[:, None] + rel[None], 1)
    return (vals == 2) & (torch.from_numpy(moves) if is_torch else moves)


def frontier_steps(obs: Any, n_actions: int) -> Any:
    """(N, n_actions) int64 in {-1, 0, 1}: how each move changes the frontier distance (channel 4) of an ego
    batch (torch tensor or numpy array), read at the window centre and at the move destinations. Far from
    any uncovered cell the distances are large and a step of one is a small change in the scaled input,
    which a convolution reads poorly; this sign is what the frontier-step bias learns from. Hover is 0;
    off-map destinations read the cap (one further, or level)."""
    off, _ = move_offsets(n_actions)
    n, h, w = obs.shape[0], obs.shape[2], obs.shape[3]
    ch = obs[:, 4].reshape(n, h * w)
    idx = (h // 2 + off[:, 0]) * w + (w // 2 + off[:, 1])
    centre = (h // 2) * w + w // 2
    if isinstance(obs, torch.Tensor):
        d = ch[:, torch.from_numpy(idx)].long() - ch[:, centre:centre + 1].long()
        return d.clamp(-1, 1)
    d = ch[:, idx].astype(np.int64) - ch[:, centre:centre + 1].astype(np.int64)
    return np.clip(d, -1, 1)


class DestinationScore(nn.Module):
    """A learned score of each move's destination cell, added to the move's logit: ``layers`` unpadded 3x3
    convolutions (shared by every direction) over the ego window's crop round the UAV, read at the
    destinations (the centre for hover). A move is judged by what lies round where it leads (uncovered
    cells, the frontier distance, other UAVs), with the same weights for every direction, so the rule
    learnt in one corridor holds in every other one, on any map size. Ego view only.

    :param c_in: observation channels
    :param n_actions: the action set (4, 5 or 8)
    :param layers: convolutions (receptive field ``2 * layers + 1`` cells round a destination)
    :param width: channels of the hidden convolutions
    :param input_scale: per-channel factors applied to the crop (the frontier channel's 0-63 distances)
    """

    def __init__(self, c_in: int, n_actions: int, layers: int = 2, width: int = 16,
                 input_scale: tuple[float, ...] | None = None):
        super().__init__()
        if layers < 1:
            raise ValueError(f"destination score: layers must be >= 1, got {layers}")
        off, _ = move_offsets(n_actions)
        self.register_buffer("off", torch.from_numpy(np.asarray(off, np.int64)), persistent=False)
        self.radius = 1 + int(layers)  # crop radius: the destinations' ring plus the receptive field
        mods: list[nn.Module] = []
        c = c_in
        for i in range(layers):
            last = i == layers - 1
            mods.append(nn.Conv2d(c, 1 if last else width, 3))
            if not last:
                mods.append(nn.ReLU())
            c = width
        self.net = nn.Sequential(*mods)
        scale = None if input_scale is None else torch.tensor(input_scale, dtype=torch.float32).view(1, -1, 1, 1)
        self.register_buffer("scale", scale, persistent=False)

    scale: torch.Tensor | None
    off: torch.Tensor

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """(N, n_actions) scores of a (N, C, h, w) ego batch."""
        h, w, r = obs.shape[2], obs.shape[3], self.radius
        if min(h, w) < 2 * r + 1:
            raise ValueError(f"destination score needs an ego window of at least {2 * r + 1} cells, got {h}x{w}")
        cy, cx = h // 2, w // 2
        crop = obs[:, :, cy - r:cy + r + 1, cx - r:cx + r + 1].float()
        if self.scale is not None:
            crop = crop * self.scale
        grid = self.net(crop)[:, 0]  # (N, 3, 3): the centre and its 8 neighbours
        return grid[:, 1 + self.off[:, 0], 1 + self.off[:, 1]]

    def numpy_weights(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per convolution, (weights as (9 * c_in, c_out) rows (ky, kx, c_in), bias) for :class:`NumpyActor`."""
        out = []
        for m in self.net:
            if isinstance(m, nn.Conv2d):
                wm = m.weight.detach().permute(2, 3, 1, 0).reshape(-1, m.out_channels).numpy().astype(np.float32)
                out.append((np.ascontiguousarray(wm), cast(torch.Tensor, m.bias).detach().numpy().astype(np.float32)))
        return out


class MaskedPolicyMixin:
    """Invalid-move masking for an SB3 actor-critic policy with a categorical action distribution: the
    public entry points that build a distribution (``forward``, ``evaluate_actions``, ``get_distribution``,
    with whatever extra arguments the policy class takes) compute the mask of their observation batch, and
    ``_get_action_dist_from_latent`` adds it to the logits. ``_get_action_dist_from_latent`` has no access
    to the observation, hence the mask set for the duration of the call (an unmasked call is an error)."""

    mask_view: str = "ego"
    use_mask: bool = True
    _move_bias: torch.Tensor | None = None

    def invalid_bias(self, obs: torch.Tensor) -> torch.Tensor:
        """(N, A) float32: :data:`MASK_LOGIT` at blocked moves, 0 elsewhere (added to the logits)."""
        blocked = blocked_moves(obs, int(self.action_space.n), self.mask_view)  # type: ignore[attr-defined]
        return torch.where(blocked, MASK_LOGIT, 0.0).to(torch.float32)

    def move_bias(self, obs: torch.Tensor) -> torch.Tensor:
        """What is added to the action net's logits: the invalid-move mask (when masking) and the learned
        destination scores (when the policy has a :class:`DestinationScore` head)."""
        n = int(self.action_space.n)  # type: ignore[attr-defined]
        bias = self.invalid_bias(obs) if self.use_mask else torch.zeros(obs.shape[0], n)
        dest = getattr(self, "dest", None)
        if dest is not None:
            bias = bias + dest(obs)
        step = getattr(self, "step_bias", None)
        if step is not None:
            bias = bias + step[frontier_steps(obs, n) + 1]
        return bias

    def _init_head(self, mask: bool, dest_layers: int, dest_width: int,
                   dest_scale: tuple[float, ...] | None, frontier_step: bool = False) -> None:
        # plain attributes only: nn.Module refuses a submodule before its __init__, so the head itself is
        # built in _build, before the optimizer takes the parameters
        self.use_mask = bool(mask)
        self.dest: DestinationScore | None = None  # not a class attribute: it would shadow the submodule
        self._dest_args = (int(dest_layers), int(dest_width), None if dest_scale is None else tuple(dest_scale))
        self._frontier_step = bool(frontier_step)

    def _make_dest(self) -> None:
        layers, width, scale = self._dest_args
        if (layers or self._frontier_step) and self.mask_view != "ego":
            raise ValueError("the destination-score head and the frontier-step bias need the ego view")
        if layers and self.dest is None:
            self.dest = DestinationScore(self.observation_space.shape[0], int(self.action_space.n),  # type: ignore[attr-defined]
                                         layers, width, scale)
        if self._frontier_step and getattr(self, "step_bias", None) is None:
            if self.observation_space.shape[0] < 5:  # type: ignore[attr-defined]
                raise ValueError("the frontier-step bias needs the frontier channel (frontier=true)")
            # one learned logit per step of the frontier distance (closer / level / further), every move
            self.step_bias = nn.Parameter(torch.zeros(3))

    def _head_parameters(self) -> dict[str, Any]:
        layers, width, scale = self._dest_args
        return {"mask": self.use_mask, "dest_layers": layers, "dest_width": width, "dest_scale": scale,
                "frontier_step": self._frontier_step}

    def __init__(self, *args: Any, mask_view: str = "ego", mask: bool = True, dest_layers: int = 0,
                 dest_width: int = 16, dest_scale: tuple[float, ...] | None = None, frontier_step: bool = False,
                 **kwargs: Any):
        self.mask_view = _check_mask_view(mask_view)
        self._init_head(mask, dest_layers, dest_width, dest_scale, frontier_step)
        super().__init__(*args, **kwargs)

    def _build(self, lr_schedule: Any) -> None:
        self._make_dest()
        super()._build(lr_schedule)  # type: ignore[misc]

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return {**super()._get_constructor_parameters(), "mask_view": self.mask_view,  # type: ignore[misc]
                **self._head_parameters()}

    @contextlib.contextmanager
    def _masking(self, obs: torch.Tensor) -> Iterator[None]:
        self._move_bias = self.move_bias(obs)
        try:
            yield
        finally:
            self._move_bias = None

    def forward(self, obs: torch.Tensor, *args: Any, **kwargs: Any) -> Any:
        with self._masking(obs):
            return super().forward(obs, *args, **kwargs)  # type: ignore[misc]

    def evaluate_actions(self, obs: torch.Tensor, *args: Any, **kwargs: Any) -> Any:
        with self._masking(obs):
            return super().evaluate_actions(obs, *args, **kwargs)  # type: ignore[misc]

    def get_distribution(self, obs: torch.Tensor, *args: Any, **kwargs: Any) -> Any:
        with self._masking(obs):
            return super().get_distribution(obs, *args, **kwargs)  # type: ignore[misc]

    def _get_action_dist_from_latent(self, latent_pi: torch.Tensor) -> Distribution:
        if self._move_bias is None:
            raise RuntimeError("masked policy: a distribution was asked for outside forward, evaluate_actions "
                               "and get_distribution (no observation to mask)")
        logits = self.action_net(latent_pi) + self._move_bias  # type: ignore[attr-defined]
        return self.action_dist.proba_distribution(action_logits=logits)  # type: ignore[attr-defined]


def _check_mask_view(mask_view: str) -> str:
    if mask_view not in MASK_VIEWS:
        raise ValueError(f"mask_view must be one of {', '.join(MASK_VIEWS)}, got {mask_view!r}")
    return mask_view


class MaskedActorCriticPolicy(MaskedPolicyMixin, ActorCriticPolicy):  # type: ignore[misc]  # *args wrappers
    """SB3's ``ActorCriticPolicy`` with invalid-move masking (``mask``) and/or a :class:`DestinationScore`
    head (``dest_layers`` > 0); ``mask_view`` is the observation's view."""


class MaskedRecurrentActorCriticPolicy(MaskedPolicyMixin, RecurrentActorCriticPolicy):  # type: ignore[misc]
    """sb3-contrib's ``RecurrentActorCriticPolicy`` with invalid-move masking and/or the destination head."""


# ---- decentralized: one actor-critic per UAV ---------------------------------------------------------------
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


def policy_logits(policy: ActorCriticPolicy, obs: torch.Tensor) -> torch.Tensor:
    """Action logits of a feed-forward actor-critic policy: the raw network, no SB3 ``predict`` overhead
    (with the invalid-move mask added for a masked policy, as its distribution has it)."""
    feats = policy.pi_features_extractor(obs) if not policy.share_features_extractor else policy.features_extractor(obs)
    logits = policy.action_net(policy.mlp_extractor.forward_actor(feats))
    if isinstance(policy, MaskedPolicyMixin):
        logits = logits + policy.move_bias(obs)
    return logits


# ---- inference without torch: the actor exported to numpy ------------------------------------------------
class NumpyActor:
    """The actor of a feed-forward :class:`ActorCriticPolicy` with a :class:`CoverageCNN`, as numpy
    float32 arithmetic, for low-latency decisions on small batches (torch's per-op overhead dominates a
    3-sample forward). The result equals the torch logits to float32 rounding (tested).

    Each convolution is one gather (im2col) and one matmul on a flat activation buffer of the whole batch:
    out-of-image taps point at a zero kept at the end of the buffer, and a one beside it carries the bias
    (an extra weight row), so there is no padding copy and no bias add; the matmul writes straight into the
    next layer's buffer. The numpy call count, not the arithmetic, is what a 3-UAV decision costs. A masked
    policy's invalid-move mask is added as its distribution adds it (:func:`blocked_moves`).

    :param policy: a trained policy; its weights are copied (re-export after further training)
    :param obs_shape: (C, H, W) of the observations it will see
    """

    def __init__(self, policy: ActorCriticPolicy, obs_shape: tuple[int, int, int]):
        fe = policy.pi_features_extractor if not policy.share_features_extractor else policy.features_extractor
        if not isinstance(fe, CoverageCNN):
            raise ValueError("NumpyActor needs a CoverageCNN feature extractor")
        c, h, w = obs_shape
        scale = fe.input_scale.reshape(-1).numpy() if fe.input_scale is not None else None
        channel_first = True  # the observation is (C, H, W); every activation after it is (H, W, C)
        #: per convolution: (tap index per (out cell, ky, kx, c_in) + bias column, in size, weights, out size)
        self.convs: list[tuple[np.ndarray, int, np.ndarray, int]] = []
        for m in fe.conv:
            if isinstance(m, nn.Conv2d):
                s = m.stride[0]
                ho, wo = (h + 2 - 3) // s + 1, (w + 2 - 3) // s + 1
                oy, ox = np.meshgrid(np.arange(ho) * s - 1, np.arange(wo) * s - 1, indexing="ij")
                ky, kx, kc = np.meshgrid(np.arange(3), np.arange(3), np.arange(c), indexing="ij")
                y = oy.reshape(-1, 1) + ky.reshape(1, -1)
                x = ox.reshape(-1, 1) + kx.reshape(1, -1)
                k = kc.reshape(1, -1)
                idx = (k * h * w + y * w + x) if channel_first else ((y * w + x) * c + k)
                size = c * h * w
                idx = np.where((y >= 0) & (y < h) & (x >= 0) & (x < w), idx, -1)  # -1: the zero, fixed below
                idx = np.concatenate([idx, np.full((idx.shape[0], 1), -2)], axis=1)  # -2: the one (bias)
                if m.bias is None:
                    raise ValueError(f"NumpyActor needs convolutions with a bias, got {m}")
                wmat = m.weight.detach().permute(2, 3, 1, 0).reshape(9 * c, -1).numpy()
                if channel_first and scale is not None:  # rows are (ky, kx, c_in): fold the input scale in
                    wmat = wmat * np.tile(scale, 9)[:, None]
                wmat = np.concatenate([wmat, m.bias.detach().numpy()[None]]).astype(np.float32)
                self.convs.append((idx.astype(np.intp), size, wmat, ho * wo * m.out_channels))
                c, h, w = m.out_channels, ho, wo
                channel_first = False
            elif not isinstance(m, nn.ReLU | nn.Flatten):
                raise ValueError(f"NumpyActor cannot export layer {m}")
        # torch flattens (C, H, W); our activations are (H, W, C): permute the first linear layer's columns
        lin = cast(nn.Linear, fe.head[0])
        n_conv = c * h * w
        perm = np.arange(n_conv).reshape(c, h, w).transpose(1, 2, 0).reshape(-1)
        w_lin = lin.weight.detach().numpy()
        self.layers: list[tuple[np.ndarray, np.ndarray, str]] = [
            (w_lin[:, perm].T.copy(), lin.bias.detach().numpy().copy(), "relu")]
        #: the local patch's columns of the first linear layer, rows (channel, dy, dx), input scale folded in
        self.patch = fe.patch
        self._w_patch: np.ndarray | None = None
        if self.patch:
            side = 2 * self.patch + 1
            wp = w_lin[:, n_conv:].T.copy()
            if scale is not None:
                wp *= np.repeat(scale, side * side)[:, None]
            self._w_patch = np.ascontiguousarray(wp, np.float32)
        act_name = {nn.Tanh: "tanh", nn.ReLU: "relu"}
        mods = list(policy.mlp_extractor.policy_net)
        for i, m in enumerate(mods):
            if isinstance(m, nn.Linear):
                nxt = mods[i + 1] if i + 1 < len(mods) else None
                kind = act_name.get(type(nxt), "none") if nxt is not None else "none"
                self.layers.append((m.weight.detach().numpy().T.copy(), m.bias.detach().numpy().copy(), kind))
        an = cast(nn.Linear, policy.action_net)
        self.layers.append((an.weight.detach().numpy().T.copy(), an.bias.detach().numpy().copy(), "none"))
        self.obs_shape = obs_shape
        self._plans: dict[int, list[tuple[np.ndarray, np.ndarray]]] = {}
        self._canvas_taps: dict[tuple[int, ...], np.ndarray] = {}
        conv1 = next(m for m in fe.conv if isinstance(m, nn.Conv2d))
        self._stride1 = conv1.stride[0]
        masked = isinstance(policy, MaskedPolicyMixin)
        self.mask_view: str | None = None
        if isinstance(policy, MaskedPolicyMixin) and policy.use_mask:
            self.mask_view = str(policy.mask_view)
        self.n_actions = int(policy.action_space.n)  # type: ignore[attr-defined]
        dest = getattr(policy, "dest", None) if masked else None
        #: the destination-score head as gathers and matmuls: (crop radius, per layer (tap indices into the
        #: layer's flat input + a one for the bias, weights with the bias row, relu?)); the last layer is
        #: evaluated at the move destinations only
        self._dest: tuple[int, list[tuple[np.ndarray, np.ndarray, np.ndarray, bool]]] | None = None
        if dest is not None:
            scale = None if dest.scale is None else dest.scale.reshape(-1).numpy()
            self._dest = (dest.radius, self._dest_plan(dest.numpy_weights(), obs_shape[0], dest.radius, scale))
        step = getattr(policy, "step_bias", None) if masked else None
        #: the frontier-step bias: logit added per step of the frontier distance (-1, 0, 1 -> index 0, 1, 2)
        self._step: np.ndarray | None = None if step is None else step.detach().numpy().astype(np.float32)
        from planners.rl.compiled_actor import HAVE_NUMBA

        #: from_canvas runs as one compiled call (numba) when available; False: the numpy arithmetic
        self.compiled = HAVE_NUMBA
        self._compiled: dict[tuple[int, ...], Any] = {}

    def _dest_plan(self, convs: list[tuple[np.ndarray, np.ndarray]], c: int, radius: int,
                   scale: np.ndarray | None) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, bool]]:
        off, _ = move_offsets(self.n_actions)
        side = 2 * radius + 1
        plan = []
        ky, kx = np.meshgrid(np.arange(3), np.arange(3), indexing="ij")
        for i, (wm, b) in enumerate(convs):
            last = i == len(convs) - 1
            out_side = side - 2
            if last:  # the destinations: the centre of the 3x3 output is the UAV's cell
                oy, ox = 1 + off[:, 0], 1 + off[:, 1]
            else:
                oy, ox = (g.reshape(-1) for g in np.meshgrid(np.arange(out_side), np.arange(out_side), indexing="ij"))
            y = oy[:, None, None] + ky.reshape(1, -1, 1)
            x = ox[:, None, None] + kx.reshape(1, -1, 1)
            k = np.arange(c).reshape(1, 1, -1)
            # layer 0 reads the crop in (channel, y, x) order; later layers their (cell, channel) activations
            idx = (k * side * side + y * side + x) if i == 0 else ((y * side + x) * c + k)
            idx = idx.reshape(len(oy), -1)
            w = wm.copy()
            if i == 0 and scale is not None:  # rows are (ky, kx, c_in): fold the input scale in
                w *= np.tile(scale, 9)[:, None]
            plan.append((idx.astype(np.intp), np.ascontiguousarray(w, np.float32), b.astype(np.float32), not last))
            c, side = wm.shape[1], out_side
        return plan

    def _dest_scores(self, crop: np.ndarray | None = None, first: np.ndarray | None = None) -> np.ndarray:
        """(N, n_actions) destination scores of a (N, C * S * S) crop, (channel, y, x) order, or of the first
        layer's taps already gathered (``first``: (N, out cells, 9 C), read straight from the canvas)."""
        assert self._dest is not None
        x = first
        for i, (idx, w, b, relu) in enumerate(self._dest[1]):
            if i or x is None:
                x = (crop if i == 0 else x.reshape(x.shape[0], -1))[:, idx]  # type: ignore[union-attr,index]
            x = x @ w  # (N, out cells, c_out)
            x += b
            if relu:
                np.maximum(x, 0, out=x)
        return x.reshape(x.shape[0], -1)  # type: ignore[union-attr]

    def _mask(self, logits: np.ndarray, blocked: np.ndarray) -> np.ndarray:
        # added, not set, so the float32 result is the torch policy's to the bit for equal logits
        logits += np.where(blocked, np.float32(MASK_LOGIT), np.float32(0.0))
        return logits

    def _plan(self, n: int) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per convolution, for a batch of ``n``: its input buffer (n x in size, then the zero and the one)
        and the batch's tap indices into it; built once per batch size and reused."""
        plan = []
        for idx, size, _, _ in self.convs:
            buf = np.zeros(n * size + 2, np.float32)
            buf[-1] = 1.0
            zero, one = n * size, n * size + 1
            offs = (np.arange(n, dtype=np.intp) * size)[:, None, None]
            full = np.where(idx == -1, zero, np.where(idx == -2, one, idx + offs))
            plan.append((buf, full.reshape(-1, idx.shape[1])))
        return plan

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Logits (N, n_actions) of a (N, C, H, W) observation batch (any numeric dtype)."""
        n = obs.shape[0]
        plan = self._plans.get(n)
        if plan is None:
            plan = self._plans[n] = self._plan(n)
        plan[0][0][:-2] = obs.reshape(-1)
        patch = None
        if self.patch:
            p, cy, cx = self.patch, obs.shape[2] // 2, obs.shape[3] // 2
            patch = obs[:, :, cy - p:cy + p + 1, cx - p:cx + p + 1].reshape(n, -1).astype(np.float32)
        out = self._forward(np.take(plan[0][0], plan[0][1]), plan, n, patch)
        if self.mask_view is not None:
            out = self._mask(out, blocked_moves(obs, self.n_actions, self.mask_view))
        if self._dest is not None:
            r, cy, cx = self._dest[0], obs.shape[2] // 2, obs.shape[3] // 2
            out += self._dest_scores(obs[:, :, cy - r:cy + r + 1, cx - r:cx + r + 1].reshape(n, -1))
        if self._step is not None:
            out += self._step[frontier_steps(obs, self.n_actions) + 1]
        return out

    def from_canvas(self, canvas: np.ndarray, origin: np.ndarray) -> np.ndarray:
        """Logits (B * U, n_actions) of every UAV's ego window, read straight from the simulator's canvas
        (:meth:`envs.sim.CoverageSim.ego_canvas`, float32) without building the windows: the first
        convolution's taps index the canvas at each window's origin. Equal to ``self(sim.observe("ego"))``.
        With numba, one compiled call (:mod:`planners.rl.compiled_actor`; ``compiled=False``: the numpy
        arithmetic, the reference)."""
        if self.compiled:
            prog = self._compiled.get(canvas.shape)
            if prog is None:
                prog = self._compiled[canvas.shape] = self._compile(canvas.shape)
            return prog(canvas, origin)
        taps = self._canvas_taps.get(canvas.shape)
        if taps is None:
            taps = self._canvas_taps[canvas.shape] = self._taps_on_canvas(canvas.shape)
        n = origin.size
        plan = self._plans.get(n)
        if plan is None:
            plan = self._plans[n] = self._plan(n)
        idx = origin.reshape(-1, 1, 1) + taps  # (n, out cells, taps)
        patch = None
        if self.patch:
            ptaps = self._canvas_taps.get((-1, *canvas.shape))
            if ptaps is None:
                ptaps = self._canvas_taps[(-1, *canvas.shape)] = self._patch_on_canvas(canvas.shape)
            patch = np.take(canvas, origin.reshape(-1, 1) + ptaps)
        out = self._forward(np.take(canvas, idx.reshape(-1, taps.shape[1])), plan, n, patch)
        if self.mask_view == "full":
            raise ValueError("from_canvas reads ego windows; this policy masks full-map observations")
        if self.mask_view is not None:  # channel 0 of the canvas round each window's centre
            nb, _ = self._move_offsets_on_canvas(canvas.shape)
            out = self._mask(out, (np.take(canvas, origin.reshape(-1, 1) + nb) == 2) & move_offsets(self.n_actions)[1])
        if self._dest is not None:
            key = (-2, *canvas.shape)
            dtaps = self._canvas_taps.get(key)
            if dtaps is None:
                crop_taps = self._patch_on_canvas(canvas.shape, self._dest[0])
                dtaps = self._canvas_taps[key] = crop_taps[self._dest[1][0][0]]  # the first layer's taps
            out += self._dest_scores(first=np.take(canvas, origin.reshape(-1, 1, 1) + dtaps))
        if self._step is not None:  # the frontier channel (4) at each window's centre and move destinations
            _, at = self._move_offsets_on_canvas(canvas.shape)
            d = np.take(canvas, origin.reshape(-1, 1) + at)
            out += self._step[np.clip(d[:, 1:] - d[:, :1], -1, 1).astype(np.intp) + 1]
        return out

    def _compile(self, shape: tuple[int, ...]) -> Any:
        """The compiled actor's arrays for canvases of ``shape``: the tap offsets of ``from_canvas``."""
        from planners.rl.compiled_actor import CompiledActor

        nb, step_at = self._move_offsets_on_canvas(shape)
        moves = move_offsets(self.n_actions)[1]
        if self.mask_view == "full":
            raise ValueError("from_canvas reads ego windows; this policy masks full-map observations")
        dest = None
        if self._dest is not None:
            crop_taps = self._patch_on_canvas(shape, self._dest[0])
            plan = self._dest[1]
            dest = (crop_taps[plan[0][0]], [(idx, w, b) for idx, w, b, _ in plan])
        return CompiledActor(self._taps_on_canvas(shape), self.convs[0][2], [(i, w) for i, _, w, _ in self.convs[1:]],
                             self.layers, self._patch_on_canvas(shape) if self.patch else None, self._w_patch,
                             nb if self.mask_view is not None else None, moves, MASK_LOGIT, dest,
                             step_at if self._step is not None else None, self._step, self.n_actions)

    def _move_offsets_on_canvas(self, shape: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
        """Flat canvas offsets from a window's origin: of each move's destination in channel 0 (the mask),
        and of the window centre then each destination in channel 4 (the frontier-step bias)."""
        _, _, Hp, Wp = shape
        r = self.obs_shape[1] // 2
        off, _ = move_offsets(self.n_actions)
        nb = (r + off[:, 0]) * Wp + (r + off[:, 1])
        return nb, 4 * Hp * Wp + np.concatenate([[r * Wp + r], nb])

    def _canvas_offsets(self, y: np.ndarray, x: np.ndarray, k: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
        """Flat canvas offsets, from a window's origin, of window cells (y, x) in observation channel k: off
        the window reads the zeros channel, the centre reads the ones channel for "this UAV" and the zeros
        channel for "the others", every other cell reads its channel."""
        _, ch, Hp, Wp = shape
        c, side, _ = self.obs_shape
        if ch != c + 1:
            raise ValueError(f"from_canvas needs a canvas of the {c} observation channels and a ones channel, "
                             f"got {shape}")
        r = side // 2
        k = np.broadcast_to(k, y.shape).copy()
        self_ch = k == 1
        off = (y < 0) | (y >= side) | (x < 0) | (x >= side)
        centre = (y == r) & (x == r)
        k[off | (self_ch & ~centre) | ((k == 2) & centre)] = 1  # the zeros channel
        k[self_ch & centre & ~off] = c  # this UAV: a one
        y, x = np.where(off, 0, y), np.where(off, 0, x)
        return (k * (Hp * Wp) + y * Wp + x).astype(np.intp)

    def _patch_on_canvas(self, shape: tuple[int, ...], radius: int | None = None) -> np.ndarray:
        """The local patch's cells (or those within ``radius`` of the centre), (channel, dy, dx) order, as
        flat canvas offsets from a window's origin."""
        c, side, _ = self.obs_shape
        r, p = side // 2, self.patch if radius is None else radius
        kc, dy, dx = np.meshgrid(np.arange(c), np.arange(-p, p + 1), np.arange(-p, p + 1), indexing="ij")
        return self._canvas_offsets((r + dy).reshape(-1), (r + dx).reshape(-1), kc.reshape(-1), shape)

    def _taps_on_canvas(self, shape: tuple[int, ...]) -> np.ndarray:
        """The first convolution's taps, (out cells, taps + 1), as flat canvas offsets from a window's origin:
        a tap off the window reads the zeros channel, the window centre reads the ones channel for "this UAV"
        and the zeros channel for "the others", every other tap reads its channel; the last tap (the bias)
        reads a one."""
        _, ch, Hp, Wp = shape
        c, side, _ = self.obs_shape
        s = self._stride1
        ho = (side + 2 - 3) // s + 1
        oy, ox = np.meshgrid(np.arange(ho) * s - 1, np.arange(ho) * s - 1, indexing="ij")
        ky, kx, kc = np.meshgrid(np.arange(3), np.arange(3), np.arange(c), indexing="ij")
        y = oy.reshape(-1, 1) + ky.reshape(1, -1)
        x = ox.reshape(-1, 1) + kx.reshape(1, -1)
        taps = self._canvas_offsets(y, x, kc.reshape(1, -1), shape)
        return np.concatenate([taps, np.full((taps.shape[0], 1), c * Hp * Wp)], axis=1).astype(np.intp)

    def _forward(self, cols: np.ndarray, plan: list[tuple[np.ndarray, np.ndarray]], n: int,
                 patch: np.ndarray | None = None) -> np.ndarray:
        for i, (_, _, wmat, _) in enumerate(self.convs):
            if i > 0:
                cols = np.take(plan[i][0], plan[i][1])
            if i + 1 < len(plan):
                y = plan[i + 1][0][:-2].reshape(-1, wmat.shape[1])
                np.matmul(cols, wmat, out=y)
            else:
                y = cols @ wmat
            np.maximum(y, 0, out=y)
        x = y.reshape(n, -1)
        for i, (wt, b, kind) in enumerate(self.layers):
            x = x @ wt
            if i == 0 and patch is not None and self._w_patch is not None:
                x += patch @ self._w_patch
            x += b
            if kind == "relu":
                np.maximum(x, 0, out=x)
            elif kind == "tanh":
                np.tanh(x, out=x)
        return x
