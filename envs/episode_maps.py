"""Generated maps, one per episode: the ``KIND:MIN-MAX`` specs and the per-copy sampler that draws them
(used by :class:`envs.batched.BatchedCoverageEnv` and the SB3 bridge's ``EpisodeMapsVecEnv``)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np


def parse_episode_maps(specs: Sequence[str]) -> list[tuple[str, int, int]]:
    """``KIND:A-B`` (sides drawn from A..B, height and width each) or ``KIND:N`` (N x N), ``KIND`` one of
    :data:`envs.maps.GENERATORS`, as ``(kind, A, B)``; a one-line ``ValueError`` for anything else."""
    from envs.maps import GENERATORS, MAX_SIDE, MIN_SIDE

    out = []
    for spec in specs:
        kind, _, sides = str(spec).partition(":")
        lo, _, hi = sides.partition("-")
        try:
            a, b = int(lo), int(hi or lo)
        except ValueError:
            a = b = -1
        if kind not in GENERATORS or not MIN_SIDE <= a <= b <= MAX_SIDE:
            raise ValueError(f"episode map {spec!r}: expected KIND:MIN-MAX or KIND:SIDE with KIND one of "
                             f"{', '.join(GENERATORS)} and sides in {MIN_SIDE}..{MAX_SIDE}, MIN <= MAX")
        out.append((kind, a, b))
    return out


class EpisodeMapSampler:
    """Draws the maps of one copy, one per episode, from its own generator: a spec uniformly, then height
    and width uniformly in its side range, then the generator's map seed (so a map is also reproducible by
    its reference ``KIND:H:W:SEED``, its ``name``), and the simulator seed of the episode's starts."""

    def __init__(self, specs: Sequence[tuple[str, int, int]], n_starts: int, rng: np.random.Generator):
        self.specs, self.n_starts, self.rng = list(specs), int(n_starts), rng

    def draw(self) -> tuple[Any, int]:
        from envs.maps import GENERATORS

        kind, a, b = self.specs[int(self.rng.integers(len(self.specs)))]
        h, w = (int(v) for v in self.rng.integers(a, b + 1, size=2))
        seed = int(self.rng.integers(2**31))
        grid = GENERATORS[kind](h, w, seed, n_starts=self.n_starts, name=f"{kind}:{h}:{w}:{seed}")
        return grid, int(self.rng.integers(2**63))
