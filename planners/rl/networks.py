"""The feature extractor of the RL planners: a small CNN for the coverage image.

``CoverageCNN`` (the paper's Fig. 2, sized for 12x12 maps and ego windows): SB3's NatureCNN needs at least
36x36 inputs (8x8 stride-4 kernels); this one is three 3x3 convolutions, the last two with stride 2, then
one linear layer::

    (4, h, w) -> conv3x3/s1 16 -> conv3x3/s2 32 -> conv3x3/s3 32 -> flatten -> linear features_dim

(strides ``s1, s2, s3`` are settings: ``(1, 2, 2)`` for the 12x12 full view, ``(2, 2, 2)`` for the 23x23
ego window: 23 -> 12 -> 6 -> 3, about 4x cheaper than stride 1 first, and every cell is still seen).

Channel 0 of the observation holds 0/1/2 (free/no-fly/obstacle) and is fed as is (no /255 scaling).

The LSTM configurations of the paper's Fig. 3 are sb3-contrib's ``RecurrentActorCriticPolicy`` on top of
this CNN (``lstm="actor"``: LSTM feature extractor in the actor, feed-forward critic; ``lstm="both"``: an
LSTM in the critic as well); see :mod:`planners.rl.sb3_planners`. The policies around it:
:mod:`planners.rl.masking` (invalid-move masking, the destination head), :mod:`planners.rl.decentralized`
(one actor-critic per UAV) and :mod:`planners.rl.numpy_actor` (the actor exported to numpy).
"""

from __future__ import annotations

import math
from typing import cast

import gymnasium
import torch
import torch.nn as nn
import torch.nn.functional as F
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

from planners.rl.conv_grad import sequential
from planners.rl.masking import MaskedPolicyMixin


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
        # powers of two scale exactly: folded into the first convolution's weights (the same numbers, forward
        # and gradients), the observation batch is not multiplied
        self._fold_scale = input_scale is not None and all(v > 0 and math.frexp(v)[0] == 0.5 for v in input_scale)
        layers: list[nn.Module] = []
        for c_out, s in zip(channels, strides, strict=True):
            layers += [nn.Conv2d(c_in, c_out, 3, stride=s, padding=1), nn.ReLU()]
            c_in = c_out
        self.conv = nn.Sequential(*layers, nn.Flatten())
        with torch.no_grad():
            n = self.conv(torch.zeros(1, *observation_space.shape)).shape[1]
        n_patch = observation_space.shape[0] * (2 * patch + 1) ** 2 if patch else 0
        self.head = nn.Sequential(nn.Linear(n + n_patch, features_dim), nn.ReLU())
        # with a folded scale the patch enters unscaled: its columns of the linear layer carry the scale
        head_scale = None
        if self._fold_scale and patch and scale is not None:
            head_scale = torch.cat([torch.ones(n), scale.view(-1, 1).expand(-1, (2 * patch + 1) ** 2).reshape(-1)])
        self.register_buffer("_head_scale", head_scale, persistent=False)

    input_scale: torch.Tensor | None
    _head_scale: torch.Tensor | None

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        scale = self.input_scale
        if scale is not None and self._fold_scale:
            obs = obs.float()
            x = sequential(self.conv, obs, cast(nn.Conv2d, self.conv[0]).weight * scale.view(1, -1, 1, 1))
        else:
            if scale is not None:
                obs = obs * scale
            x = sequential(self.conv, obs)
            scale = None
        if self.patch:
            p, cy, cx = self.patch, obs.shape[2] // 2, obs.shape[3] // 2
            x = torch.cat([x, obs[:, :, cy - p:cy + p + 1, cx - p:cx + p + 1].flatten(1)], 1)
            if scale is not None and self._head_scale is not None:  # the folded scale
                lin = cast(nn.Linear, self.head[0])
                return self.head[1](F.linear(x, lin.weight * self._head_scale, lin.bias))
        return self.head(x)


# ---- invalid-move masking ---------------------------------------------------------------------------------
#: the logit given to a blocked move: finite, so softmax, log_prob and entropy stay finite (its probability


def policy_logits(policy: ActorCriticPolicy, obs: torch.Tensor) -> torch.Tensor:
    """Action logits of a feed-forward actor-critic policy: the raw network, no SB3 ``predict`` overhead
    (with the invalid-move mask added for a masked policy, as its distribution has it)."""
    feats = policy.pi_features_extractor(obs) if not policy.share_features_extractor else policy.features_extractor(obs)
    logits = policy.action_net(policy.mlp_extractor.forward_actor(feats))
    if isinstance(policy, MaskedPolicyMixin):
        logits = logits + policy.move_bias(obs)
    return logits
