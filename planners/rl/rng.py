"""The private random state of an SB3 planner: SB3 draws from the global generators, so the planner keeps its
own torch/numpy/random states and swaps them in around every SB3 call; the process' global state is untouched
and the same seed gives the same parameters."""

from __future__ import annotations

import contextlib
import random
from collections.abc import Iterator
from typing import Any

import numpy as np
import torch


@contextlib.contextmanager
def private_rng(owner: Any) -> Iterator[None]:
    """Swap the owner's private torch/numpy/random states into the global generators for the duration
    (SB3 samples actions and shuffles minibatches from them), then restore the caller's states."""
    saved = (torch.get_rng_state(), np.random.get_state(), random.getstate())  # noqa: NPY002
    torch.set_rng_state(owner._rng_torch)
    np.random.set_state(owner._rng_np)  # noqa: NPY002
    random.setstate(owner._rng_py)
    try:
        yield
    finally:
        owner._rng_torch, owner._rng_py = torch.get_rng_state(), random.getstate()
        owner._rng_np = np.random.get_state()  # noqa: NPY002
        torch.set_rng_state(saved[0])
        np.random.set_state(saved[1])  # noqa: NPY002
        random.setstate(saved[2])


def seed_states(seed: int) -> tuple[torch.Tensor, Any, Any]:
    g = torch.Generator().manual_seed(seed)
    rs = np.random.RandomState(seed)
    r = random.Random(seed)
    return g.get_state(), rs.get_state(), r.getstate()
