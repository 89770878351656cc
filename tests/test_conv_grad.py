"""The RL networks' convolutions (planners.rl.conv_grad): the same forward and weight gradients as torch's,
the input gradient equal to float32 rounding; the folded input scale gives the same numbers."""

from __future__ import annotations

import copy

import gymnasium
import numpy as np
import pytest
import torch
import torch.nn as nn

from planners.rl.conv_grad import SMALL_BATCH, conv2d, input_grad, sequential
from planners.rl.networks import CoverageCNN

# (c_in, c_out, stride, padding, side): the recipe CNN's layers, the destination head's, the full view's
SHAPES = [(5, 8, 2, 1, 15), (8, 16, 2, 1, 8), (16, 16, 2, 1, 4), (5, 16, 1, 0, 7), (16, 1, 1, 0, 5), (4, 16, 1, 1, 12),
          (16, 32, 2, 1, 12)]


@pytest.fixture(autouse=True)
def one_thread():
    """The training recipes' one torch thread (the weight gradients equal torch's bit for bit there)."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.mark.parametrize("ci,co,stride,pad,side", SHAPES)
def test_gradients_match_torch(ci: int, co: int, stride: int, pad: int, side: int) -> None:
    g = torch.Generator().manual_seed(ci * 100 + co + side)
    m = nn.Conv2d(ci, co, 3, stride=stride, padding=pad)
    x = torch.randn(37, ci, side, side, generator=g, requires_grad=True)
    y0 = m(x)
    go = torch.randn(y0.shape, generator=g)
    ref = torch.autograd.grad(y0, [x, m.weight, m.bias], go)
    y1 = conv2d(x, m)
    new = torch.autograd.grad(y1, [x, m.weight, m.bias], go)
    assert torch.equal(y0, y1)
    assert torch.equal(ref[1], new[1]) and torch.equal(ref[2], new[2])
    torch.testing.assert_close(new[0], ref[0], rtol=1e-5, atol=1e-5)


def test_input_grad_has_no_fast_form_for_odd_strided_inputs() -> None:
    w = torch.randn(8, 5, 3, 3)
    assert input_grad(torch.randn(2, 8, 8, 8), w, (2, 5, 15, 15), 2, 1) is None  # 15 is odd: aten's gradient
    m = nn.Conv2d(5, 8, 3, stride=2, padding=1)
    x = torch.randn(3, 5, 15, 15, requires_grad=True)
    go = torch.randn(3, 8, 8, 8)
    assert torch.equal(torch.autograd.grad(conv2d(x, m), x, go)[0], torch.autograd.grad(m(x), x, go)[0])


@pytest.mark.parametrize("n", [1, SMALL_BATCH, SMALL_BATCH + 1])
def test_without_gradients_any_batch_is_the_convolution(n: int) -> None:
    m = nn.Conv2d(5, 8, 3, stride=2, padding=1)
    x = torch.randn(n, 5, 15, 15)
    with torch.no_grad():
        torch.testing.assert_close(conv2d(x, m), m(x), rtol=1e-5, atol=1e-6)
    with torch.inference_mode():
        torch.testing.assert_close(sequential(nn.Sequential(m, nn.ReLU()), x), torch.relu(m(x)), rtol=1e-5, atol=1e-6)


def test_folded_input_scale_gives_the_same_numbers() -> None:
    """Powers of two are folded into the first convolution's weights: outputs and every parameter's gradient
    equal the explicit multiplication bit for bit."""
    space = gymnasium.spaces.Box(0, 63, (5, 15, 15), np.uint8)
    torch.manual_seed(0)
    cnn = CoverageCNN(space, 64, (8, 16, 16), (2, 2, 2), (1.0, 1.0, 1.0, 1.0, 1 / 16), patch=2)
    assert cnn._fold_scale
    plain = copy.deepcopy(cnn)
    plain._fold_scale = False
    obs = torch.randint(0, 64, (64, 5, 15, 15), generator=torch.Generator().manual_seed(1)).float()
    out_f, out_p = cnn(obs), plain(obs)
    assert torch.equal(out_f, out_p)
    out_f.square().sum().backward()
    out_p.square().sum().backward()
    for (name, a), b in zip(cnn.named_parameters(), plain.parameters(), strict=True):
        assert a.grad is not None and b.grad is not None
        assert torch.equal(a.grad, b.grad), name


def test_other_scales_are_not_folded() -> None:
    space = gymnasium.spaces.Box(0, 63, (5, 9, 9), np.uint8)
    assert not CoverageCNN(space, 16, (4, 4, 4), (2, 2, 2), (1.0, 1.0, 1.0, 1.0, 0.1))._fold_scale
