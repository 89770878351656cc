"""Inference without torch: the actor of a feed-forward policy exported to numpy (:class:`NumpyActor`)."""

from __future__ import annotations

from typing import Any, cast

import numpy as np
import torch.nn as nn
from stable_baselines3.common.policies import ActorCriticPolicy

from planners.rl.masking import MASK_LOGIT, MaskedPolicyMixin, blocked_moves, frontier_steps, move_offsets
from planners.rl.networks import CoverageCNN


class NumpyActor:
    """The actor of an :class:`ActorCriticPolicy` with a :class:`CoverageCNN` (feed-forward, or sb3-contrib's
    recurrent policy with its one-layer LSTM between the CNN and the policy net), as numpy float32
    arithmetic, for low-latency decisions on small batches (torch's per-op overhead dominates a 3-sample
    forward). The result equals the torch logits to float32 rounding (tested). A recurrent actor takes its
    LSTM state as ``(h, c)``, two (N, hidden) float32 arrays (:meth:`initial_state`), updated in place.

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
        scale = fe.input_scale.reshape(-1).numpy() if fe.input_scale is not None else None
        #: per convolution: (tap index per (out cell, ky, kx, c_in) + bias column, in size, weights, out size)
        self.convs, out_shape = _export_convs(fe, obs_shape, scale)
        self._export_head(policy, fe, out_shape, scale)
        #: the recurrent policy's actor LSTM as (W_ih^T, W_hh^T, b_ih + b_hh), gates in torch's order i, f, g, o
        self.lstm: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        lstm = getattr(policy, "lstm_actor", None)
        if lstm is not None:
            if lstm.num_layers != 1:
                raise ValueError(f"NumpyActor exports a one-layer LSTM, got {lstm.num_layers} layers")
            w = {k: v.detach().numpy().astype(np.float32) for k, v in lstm.named_parameters()}
            self.lstm = (np.ascontiguousarray(w["weight_ih_l0"].T), np.ascontiguousarray(w["weight_hh_l0"].T),
                         w["bias_ih_l0"] + w["bias_hh_l0"])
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

    def _export_head(self, policy: ActorCriticPolicy, fe: CoverageCNN, out_shape: tuple[int, int, int],
                     scale: np.ndarray | None) -> None:
        """The linear layers (the CNN's head with the local patch's columns, the policy net, the action net)."""
        c, h, w = out_shape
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

    def initial_state(self, n: int) -> tuple[np.ndarray, np.ndarray] | None:
        """A recurrent actor's zero LSTM state for ``n`` UAVs (None for a feed-forward one)."""
        if self.lstm is None:
            return None
        h = self.lstm[1].shape[0]
        return np.zeros((n, h), np.float32), np.zeros((n, h), np.float32)

    def _check_state(self, state: tuple[np.ndarray, np.ndarray] | None, n: int) -> None:
        if self.lstm is not None and (state is None or state[0].shape != (n, self.lstm[1].shape[0])):
            raise ValueError(f"a recurrent actor needs its LSTM state for {n} UAVs (initial_state({n}))")

    def _lstm_step(self, x: np.ndarray, state: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
        assert self.lstm is not None
        w_ih, w_hh, b = self.lstm
        h, c = state
        H = h.shape[1]
        g = x @ w_ih + h @ w_hh + b
        sig = np.float32(1.0) / (np.float32(1.0) + np.exp(-g))  # the i, f and o gates; g's block is a tanh
        c *= sig[:, H:2 * H]
        c += sig[:, :H] * np.tanh(g[:, 2 * H:3 * H])
        h[:] = sig[:, 3 * H:] * np.tanh(c)
        return h.copy()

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

    def __call__(self, obs: np.ndarray, state: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """Logits (N, n_actions) of a (N, C, H, W) observation batch (any numeric dtype); a recurrent actor's
        ``state`` is advanced in place."""
        n = obs.shape[0]
        self._check_state(state, n)
        plan = self._plans.get(n)
        if plan is None:
            plan = self._plans[n] = self._plan(n)
        plan[0][0][:-2] = obs.reshape(-1)
        patch = None
        if self.patch:
            p, cy, cx = self.patch, obs.shape[2] // 2, obs.shape[3] // 2
            patch = obs[:, :, cy - p:cy + p + 1, cx - p:cx + p + 1].reshape(n, -1).astype(np.float32)
        out = self._forward(np.take(plan[0][0], plan[0][1]), plan, n, patch, state)
        if self.mask_view is not None:
            out = self._mask(out, blocked_moves(obs, self.n_actions, self.mask_view))
        if self._dest is not None:
            r, cy, cx = self._dest[0], obs.shape[2] // 2, obs.shape[3] // 2
            out += self._dest_scores(obs[:, :, cy - r:cy + r + 1, cx - r:cx + r + 1].reshape(n, -1))
        if self._step is not None:
            out += self._step[frontier_steps(obs, self.n_actions) + 1]
        return out

    def from_canvas(self, canvas: np.ndarray, origin: np.ndarray,
                    state: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """Logits (B * U, n_actions) of every UAV's ego window, read straight from the simulator's canvas
        (:meth:`envs.sim.CoverageSim.ego_canvas`, float32) without building the windows: the first
        convolution's taps index the canvas at each window's origin. Equal to ``self(sim.observe("ego"))``.
        With numba, one compiled call (:mod:`planners.rl.compiled_actor`; ``compiled=False``: the numpy
        arithmetic, the reference). A recurrent actor's ``state`` is advanced in place."""
        n = origin.size
        self._check_state(state, n)
        if self.compiled:
            prog = self._compiled.get(canvas.shape)
            if prog is None:
                prog = self._compiled[canvas.shape] = self._compile(canvas.shape)
            return prog(canvas, origin, state)
        taps = self._canvas_taps.get(canvas.shape)
        if taps is None:
            taps = self._canvas_taps[canvas.shape] = self._taps_on_canvas(canvas.shape)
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
        out = self._forward(np.take(canvas, idx.reshape(-1, taps.shape[1])), plan, n, patch, state)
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
                             step_at if self._step is not None else None, self._step, self.n_actions, self.lstm)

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
                 patch: np.ndarray | None = None, state: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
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
            if i == 0 and state is not None:  # the CNN's features, then the LSTM, then the policy net
                x = self._lstm_step(x, state)
        return x


def _export_convs(fe: CoverageCNN, obs_shape: tuple[int, int, int], scale: np.ndarray | None
                  ) -> tuple[list[tuple[np.ndarray, int, np.ndarray, int]], tuple[int, int, int]]:
    """The convolutions as (tap index per (out cell, ky, kx, c_in) + bias column, in size, weights with the
    bias row, out size), and the shape (C, H, W) of the last one's output."""
    c, h, w = obs_shape
    channel_first = True  # the observation is (C, H, W); every activation after it is (H, W, C)
    convs: list[tuple[np.ndarray, int, np.ndarray, int]] = []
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
            convs.append((idx.astype(np.intp), size, wmat, ho * wo * m.out_channels))
            c, h, w = m.out_channels, ho, wo
            channel_first = False
        elif not isinstance(m, nn.ReLU | nn.Flatten):
            raise ValueError(f"NumpyActor cannot export layer {m}")
    return convs, (c, h, w)
