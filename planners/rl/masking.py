"""Invalid-move masking and the learned move biases of the RL policies.

Invalid-move masking (setting ``mask``): :class:`MaskedActorCriticPolicy` and
:class:`MaskedRecurrentActorCriticPolicy` add :data:`MASK_LOGIT` to the logit of every move whose destination
is off the map or an obstacle, in sampling, ``log_prob`` and entropy (``forward``, ``evaluate_actions``,
``get_distribution``), so every SB3 algorithm (PPO, A2C, REINFORCE, RecurrentPPO) trains the masked policy
with no change of its own. The mask is read from the observation itself (:func:`blocked_moves`: channel 0 is 2
exactly on obstacle and off-map cells; no-fly zones, 1, are penalised, never blocked, and stay allowed);
hover is never masked. The same classes carry the destination head (:class:`DestinationScore`, setting
``dest_head``) and the frontier-step bias (:func:`frontier_steps`, setting ``frontier_step``).
"""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Iterator
from typing import Any, cast

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
from sb3_contrib.common.recurrent.policies import RecurrentActorCriticPolicy
from stable_baselines3.common.distributions import CategoricalDistribution, Distribution
from stable_baselines3.common.policies import ActorCriticPolicy
from torch.distributions import Categorical

from envs.sim import ACTION_HEADINGS, HEADINGS
from planners.rl.conv_grad import sequential

#: the logit given to a blocked move: finite, so softmax, log_prob and entropy stay finite (its probability
#: underflows to exactly 0 in float32, so it is never sampled), yet far below any logit a network outputs
MASK_LOGIT = -1e8
MASK_VIEWS = ("ego", "full")


@functools.cache
def move_offsets(n_actions: int) -> tuple[np.ndarray, np.ndarray]:
    """``(offsets, moves)``: per action its (drow, dcol) and whether it is a move (hover: (0, 0), False);
    read-only (built once per action set: every policy forward reads them)."""
    heads = ACTION_HEADINGS[n_actions]
    off = np.array([HEADINGS[h] if h >= 0 else (0, 0) for h in heads], np.int64)
    moves = np.array([h >= 0 for h in heads])
    off.flags.writeable = moves.flags.writeable = False
    return off, moves


@functools.lru_cache(maxsize=64)
def _ego_cells(n_actions: int, h: int, w: int) -> tuple[np.ndarray, torch.Tensor, torch.Tensor, int]:
    """The flat indices of the move destinations in an ``h x w`` ego window (numpy and torch), the moves mask
    as a torch tensor, and the centre's flat index."""
    off, moves = move_offsets(n_actions)
    idx = (h // 2 + off[:, 0]) * w + (w // 2 + off[:, 1])
    idx.flags.writeable = False
    return idx, torch.from_numpy(idx.copy()), torch.from_numpy(moves.copy()), (h // 2) * w + w // 2


def blocked_moves(obs: Any, n_actions: int, view: str) -> Any:
    """(N, n_actions) bool: the moves of each observed UAV whose destination is off the map or an obstacle,
    read from a (N, C, h, w) observation batch (torch tensor or numpy array, any dtype): channel 0 holds 2
    there, in both views (the ego window pads off-map cells with 2). ``ego``: the UAV is the window centre;
    ``full``: the UAV is where the self channel is > 0 (1, or ``u + 1`` when tagged), and the map is padded
    with a ring of 2s for the off-map neighbours. A diagonal move checks its destination only, as the
    simulator does; hover is never blocked."""
    if view not in MASK_VIEWS:
        raise ValueError(f"invalid-move mask: view must be one of {', '.join(MASK_VIEWS)}, got {view!r}")
    is_torch = isinstance(obs, torch.Tensor)
    n, h, w = obs.shape[0], obs.shape[2], obs.shape[3]
    if view == "ego":
        idx, idx_t, moves_t, _ = _ego_cells(n_actions, int(h), int(w))
        ch0 = obs[:, 0].reshape(n, h * w)
        if is_torch:
            return (ch0[:, idx_t] == 2) & moves_t
        return (ch0[:, idx] == 2) & move_offsets(n_actions)[1]
    off, moves = move_offsets(n_actions)
    wp = w + 2
    rel = off[:, 0] * wp + off[:, 1]
    vals: Any
    if is_torch:
        ch0 = F.pad(obs[:, 0].float(), (1, 1, 1, 1), value=2.0).reshape(n, -1)
        pos = obs[:, 1].reshape(n, -1).argmax(1)
        at = (pos // w + 1) * wp + pos % w + 1
        vals = torch.gather(ch0, 1, at[:, None] + torch.as_tensor(rel)[None])
    else:
        ch0 = np.pad(obs[:, 0], ((0, 0), (1, 1), (1, 1)), constant_values=2).reshape(n, -1)
        pos = obs[:, 1].reshape(n, -1).argmax(1)
        at = (pos // w + 1) * wp + pos % w + 1
        vals = np.take_along_axis(ch0, at[:, None] + rel[None], 1)
    return (vals == 2) & (torch.tensor(moves) if is_torch else moves)


def frontier_steps(obs: Any, n_actions: int) -> Any:
    """(N, n_actions) int64 in {-1, 0, 1}: how each move changes the frontier distance (channel 4) of an ego
    batch (torch tensor or numpy array), read at the window centre and at the move destinations. Far from
    any uncovered cell the distances are large and a step of one is a small change in the scaled input,
    which a convolution reads poorly; this sign is what the frontier-step bias learns from. Hover is 0;
    off-map destinations read the cap (one further, or level)."""
    n, h, w = obs.shape[0], obs.shape[2], obs.shape[3]
    idx, idx_t, _, centre = _ego_cells(n_actions, int(h), int(w))
    ch = obs[:, 4].reshape(n, h * w)
    if isinstance(obs, torch.Tensor):
        d = ch[:, idx_t].long() - ch[:, centre:centre + 1].long()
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
        self.register_buffer("off", torch.tensor(off, dtype=torch.int64), persistent=False)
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
        grid = sequential(self.net, crop)[:, 0]  # (N, 3, 3): the centre and its 8 neighbours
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
        if not torch.is_grad_enabled() and not torch.is_inference_mode_enabled():
            # SB3's rollout (no_grad): inference mode skips autograd's bookkeeping; the same numbers
            with torch.inference_mode(), self._masking(obs):
                return super().forward(obs, *args, **kwargs)  # type: ignore[misc]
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
        dist = self.action_dist  # type: ignore[attr-defined]
        if type(dist) is CategoricalDistribution:
            # SB3's proba_distribution without torch's argument checks on every call (the logits are finite by
            # construction; a tenth of a 6-observation forward); the same distribution and numbers
            dist.distribution = Categorical(logits=logits, validate_args=False)
            return dist
        return dist.proba_distribution(action_logits=logits)  # type: ignore[no-any-return]


def _check_mask_view(mask_view: str) -> str:
    if mask_view not in MASK_VIEWS:
        raise ValueError(f"mask_view must be one of {', '.join(MASK_VIEWS)}, got {mask_view!r}")
    return mask_view


class MaskedActorCriticPolicy(MaskedPolicyMixin, ActorCriticPolicy):  # type: ignore[misc]  # *args wrappers
    """SB3's ``ActorCriticPolicy`` with invalid-move masking (``mask``) and/or a :class:`DestinationScore`
    head (``dest_layers`` > 0); ``mask_view`` is the observation's view."""


class MaskedRecurrentActorCriticPolicy(MaskedPolicyMixin, RecurrentActorCriticPolicy):  # type: ignore[misc]
    """sb3-contrib's ``RecurrentActorCriticPolicy`` with invalid-move masking and/or the destination head."""

    @staticmethod
    def _process_sequence(features: torch.Tensor, lstm_states: tuple[torch.Tensor, torch.Tensor],
                          episode_starts: torch.Tensor, lstm: nn.LSTM) -> tuple[torch.Tensor, Any]:
        """sb3-contrib's, with one LSTM call over the whole sequences where episodes start only at their first
        step (the update's sequences are split at episode starts): sb3-contrib then steps the LSTM one time
        step at a time to reset the states, here they are reset once before the call. The same outputs and
        states; the weight gradients sum the time steps in one product instead of step by step."""
        n_seq = lstm_states[0].shape[1]
        starts = episode_starts.reshape((n_seq, -1)).swapaxes(0, 1)
        if starts.shape[0] > 1 and not torch.any(starts[1:] != 0.0):
            seq = features.reshape((n_seq, -1, lstm.input_size)).swapaxes(0, 1)
            keep = (1.0 - starts[0]).view(1, n_seq, 1)
            out, states = lstm(seq, (keep * lstm_states[0], keep * lstm_states[1]))
            return torch.flatten(out.transpose(0, 1), start_dim=0, end_dim=1), states
        return RecurrentActorCriticPolicy._process_sequence(features, lstm_states, episode_starts, lstm)
