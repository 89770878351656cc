"""The convolutions of the RL networks with a faster input gradient on one CPU core.

oneDNN's gradient with respect to the input of a small convolution (8-16 channels, 2x2 to 8x8 outputs) runs
5-10x slower than the forward of the same size: for stride 2 it is a transposed convolution on a generic
path. :func:`conv2d` computes the same forward (``F.conv2d``) and the same weight and bias gradients (aten's
``convolution_backward``), and the input gradient as one forward convolution, which oneDNN runs on its
fast path:

- stride 1: the full correlation of the output gradient with the flipped, transposed kernel;
- stride 2, 3x3 kernel, padding 1, even input sides: the four phases of the input (even/odd row and column)
  as one 2x2 convolution of the output gradient with ``4 x c_in`` output channels (each phase's taps of the
  kernel, zeros where a phase has none), then a depth-to-space shuffle.

The weight gradient of a stride-1 convolution on one thread runs on channels-last copies of the input and
the output gradient, 1.5x faster in oneDNN with the copies and bit for bit the same where the output channels
are a multiple of 8 (tested). The input gradient equals aten's to float32 rounding (the sums run in another
order; tested), so a training run's parameters differ in the last bits from one through aten's gradient.
Other shapes, and a call without gradients (acting, export), use ``F.conv2d`` itself, except a batch of at
most :data:`SMALL_BATCH` without gradients, through aten's im2col convolution (the same to float32 rounding).
"""

from __future__ import annotations

from typing import Any

import torch
import torch.nn as nn
import torch.nn.functional as F

# per phase (even, odd) of an input coordinate, the kernel tap read at window offset 0 and 1 (3: none)
_PHASE_TAPS = torch.tensor([[1, 3], [2, 0]])


def _phase_weight(w: torch.Tensor) -> torch.Tensor:
    """(4 * c_in, c_out, 2, 2): the stride-2 3x3 kernel ``w`` (c_out, c_in, 3, 3) as the four phases' 2x2
    kernels over the output gradient (channel ``c * 4 + py * 2 + px`` for ``pixel_shuffle``)."""
    co, ci = w.shape[0], w.shape[1]
    wp = F.pad(w, (0, 1, 0, 1))  # tap 3 reads 0
    ky = _PHASE_TAPS[:, None, :, None]
    kx = _PHASE_TAPS[None, :, None, :]
    w6 = wp[:, :, ky, kx]  # (co, ci, py, px, ty, tx)
    return w6.permute(1, 2, 3, 0, 4, 5).reshape(ci * 4, co, 2, 2)


def input_grad(go: torch.Tensor, w: torch.Tensor, shape: tuple[int, ...], stride: int,
               padding: int) -> torch.Tensor | None:
    """The gradient of a conv2d's input of ``shape`` given its output's gradient ``go``, or None where the
    shape has no fast form here."""
    k, h, wd = w.shape[2], shape[2], shape[3]
    if w.shape[3] != k:
        return None
    if stride == 1 and padding <= k - 1:
        q = k - 1 - padding
        return F.conv2d(F.pad(go, (q, q, q, q)), w.flip(2, 3).transpose(0, 1))
    if stride == 2 and k == 3 and padding == 1 and h == 2 * go.shape[2] and wd == 2 * go.shape[3]:
        return F.pixel_shuffle(F.conv2d(F.pad(go, (0, 1, 0, 1)), _phase_weight(w)), 2)
    return None


class _Conv2d(torch.autograd.Function):
    @staticmethod
    def forward(ctx: Any, x: torch.Tensor, w: torch.Tensor, b: torch.Tensor | None, stride: int,
                padding: int) -> torch.Tensor:
        ctx.save_for_backward(x, w)
        ctx.conf = (stride, padding, b is not None)
        return F.conv2d(x, w, b, stride, padding)

    @staticmethod
    def backward(ctx: Any, go: torch.Tensor) -> tuple[torch.Tensor | None, ...]:
        x, w = ctx.saved_tensors
        stride, padding, has_b = ctx.conf
        need_x, need_w, need_b = ctx.needs_input_grad[:3]
        go = go.contiguous()
        gi = input_grad(go, w, tuple(x.shape), stride, padding) if need_x else None
        gw = gb = None
        if need_x and gi is None:
            gi = torch.ops.aten.convolution_backward(go, x, w, None, [stride] * 2, [padding] * 2, [1, 1], False,
                                                     [0, 0], 1, [True, False, False])[0]
        if need_w or need_b:
            # oneDNN's weight gradient of a stride-1 convolution on channels-last copies runs 1.5x faster, copies
            # included (the strided layers' gains no more than its copies cost), with the same numbers on one thread
            # where the output channels fill its blocks of 8 (tested; not for 1 or 2 channels, nor on several
            # threads, which split the sums otherwise)
            fast = stride == 1 and w.shape[0] % 8 == 0 and torch.get_num_threads() == 1
            cl = torch.channels_last if fast else torch.contiguous_format
            mask = [False, bool(need_w), bool(need_b and has_b)]
            g = torch.ops.aten.convolution_backward(go.contiguous(memory_format=cl), x.contiguous(memory_format=cl),
                                                    w, [w.shape[0]] if has_b else None, [stride] * 2, [padding] * 2,
                                                    [1, 1], False, [0, 0], 1, mask)
            gw, gb = g[1], g[2]
            if gw is not None:
                gw = gw.contiguous()
        return gi, gw, gb, None, None


#: batches up to this size run without gradients through aten's im2col convolution: oneDNN's fixed cost per
#: call (~35-70 us) is most of a forward of a few observations (REINFORCE's 2-copy rollouts: 6 a step)
SMALL_BATCH = 8


def _plain(m: nn.Conv2d) -> bool:
    return m.groups == 1 and m.dilation == (1, 1) and m.padding_mode == "zeros" and isinstance(m.padding, tuple) \
        and m.stride[0] == m.stride[1] and m.padding[0] == m.padding[1]


def conv2d(x: torch.Tensor, m: nn.Conv2d, weight: torch.Tensor | None = None) -> torch.Tensor:
    """``m(x)`` (with ``weight`` in place of ``m.weight`` when given): the input gradient of :func:`input_grad`
    when gradients are recorded, aten's im2col path for a small batch without gradients."""
    w = m.weight if weight is None else weight
    if torch.jit.is_tracing() or not _plain(m):
        return m(x) if weight is None else m._conv_forward(x, w, m.bias)
    if torch.is_grad_enabled() and w.requires_grad:
        return _Conv2d.apply(x, w, m.bias, int(m.stride[0]), int(m.padding[0]))  # type: ignore[no-any-return]
    if not torch.is_grad_enabled() and x.shape[0] <= SMALL_BATCH and x.dtype == torch.float32:
        return torch.ops.aten._slow_conv2d_forward(x, w, list(m.kernel_size), m.bias, list(m.stride), list(m.padding))
    return F.conv2d(x, w, m.bias, m.stride, m.padding)


def sequential(net: nn.Sequential, x: torch.Tensor, first_weight: torch.Tensor | None = None) -> torch.Tensor:
    """``net(x)`` with its convolutions through :func:`conv2d` (``first_weight`` in place of the first one's)."""
    for i, m in enumerate(net):
        x = conv2d(x, m, first_weight if i == 0 else None) if isinstance(m, nn.Conv2d) else m(x)
    return x
