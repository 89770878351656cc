"""Drawing the simulator: frames of a state or of a recorded rollout (PIL), and a text frame.

Cells: white free, green covered, dark grey obstacle, red no-fly zone. UAVs: coloured discs numbered
from 0 with their path so far; a yellow ring marks an obstacle collision, a magenta cross a UAV collision.
On an unknown map (``sensing`` = a radius) the cells the team has not seen yet are shaded blue-grey, over
their true colour, so a frame shows the belief and the truth together. The environments' ``render`` and
``uavbench render`` (:mod:`bench.render`, which runs a planner and writes GIF/PNG files) both draw here.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from PIL import Image, ImageDraw

from envs.config import UNKNOWN
from envs.sim import CoverageSim

UAV_COLOURS = [(31, 119, 180), (255, 127, 14), (148, 103, 189), (23, 190, 207), (214, 39, 40),
               (140, 86, 75), (227, 119, 194), (127, 127, 127)]
FREE, COVERED, OBST, NFZ_C = (250, 250, 250), (170, 220, 160), (60, 60, 60), (235, 120, 120)
UNSEEN = (120, 135, 170)  #: the shade over cells not seen yet (unknown maps)


@dataclass
class Trace:
    """What a rollout did, step by step (positions include the start)."""

    positions: list[np.ndarray] = field(default_factory=list)  #: (U,) flat cells
    covered: list[np.ndarray] = field(default_factory=list)  #: (HW,) bool
    hit_obstacle: list[np.ndarray] = field(default_factory=list)  #: (U,) bool, at each step
    hit_uav: list[np.ndarray] = field(default_factory=list)
    unknown: list[np.ndarray] = field(default_factory=list)  #: (HW,) bool: not seen yet (unknown maps only)


def draw(sim: CoverageSim, tr: Trace, k: int, cell: int = 32) -> Image.Image:
    """Frame ``k`` of a trace."""
    sc = sim.sc
    H, W = sc.H, sc.W
    img = Image.new("RGB", (W * cell, H * cell + 18), (255, 255, 255))
    d = ImageDraw.Draw(img)
    cov = tr.covered[k]
    for i in range(sc.HW):
        r, c = divmod(i, W)
        col = OBST if sc.obstacle[i] else NFZ_C if sc.nfz[i] else COVERED if cov[i] else FREE
        if tr.unknown and tr.unknown[k][i]:
            col = ((col[0] + 2 * UNSEEN[0]) // 3, (col[1] + 2 * UNSEEN[1]) // 3, (col[2] + 2 * UNSEEN[2]) // 3)
        d.rectangle([c * cell, r * cell, (c + 1) * cell - 1, (r + 1) * cell - 1], fill=col, outline=(210, 210, 210))

    def centre(cell_idx: int) -> tuple[float, float]:
        r, c = divmod(int(cell_idx), W)
        return (c + 0.5) * cell, (r + 0.5) * cell

    for u in range(sc.U):
        colour = UAV_COLOURS[u % len(UAV_COLOURS)]
        off = (u - (sc.U - 1) / 2) * max(1.0, cell / (3 * sc.U))  # side by side where paths overlap
        pts = [(x + off, y + off) for x, y in (centre(p[u]) for p in tr.positions[: k + 1])]
        if len(pts) > 1:
            d.line(pts, fill=colour, width=max(2, cell // 10))
    for u in range(sc.U):
        colour = UAV_COLOURS[u % len(UAV_COLOURS)]
        x, y = centre(tr.positions[k][u])
        rad = cell * 0.35
        d.ellipse([x - rad, y - rad, x + rad, y + rad], fill=colour, outline=(0, 0, 0))
        d.text((x - 3, y - 6), str(u), fill=(255, 255, 255))
        if tr.hit_obstacle[k][u]:
            d.ellipse([x - rad - 3, y - rad - 3, x + rad + 3, y + rad + 3], outline=(240, 200, 0), width=3)
        if tr.hit_uav[k][u]:
            d.line([x - rad, y - rad, x + rad, y + rad], fill=(255, 0, 255), width=3)
            d.line([x - rad, y + rad, x + rad, y - rad], fill=(255, 0, 255), width=3)
    n_cov = int((cov & sc.coverable).sum())
    d.text((4, H * cell + 3), f"step {k}  coverage {n_cov}/{sc.n_coverable} ({100 * n_cov / sc.n_coverable:.0f}%)",
           fill=(0, 0, 0))
    return img


# ---- frames of a live simulator (PettingZoo / Gymnasium render) -------------------------------------
def frame_rgb(sim: CoverageSim, cell: int = 24) -> np.ndarray:
    """The first copy's state as an RGB array (unseen cells shaded on an unknown map)."""
    tr = Trace([sim.pos[0].copy()], [sim.covered[0, : sim.sc.HW].copy()], [np.zeros(sim.U, bool)],
               [np.zeros(sim.U, bool)], [sim.belief[0] == UNKNOWN] if sim.belief is not None else [])
    return np.asarray(draw(sim, tr, 0, cell))


def frame_ansi(sim: CoverageSim) -> str:
    """The first copy's state as text: UAV digits, # obstacle, N no-fly, + covered, . free."""
    sc = sim.sc
    grid = []
    cov = sim.covered[0, : sc.HW]
    where = {int(p): u for u, p in enumerate(sim.pos[0])}
    for r in range(sc.H):
        row = []
        for c in range(sc.W):
            i = r * sc.W + c
            if i in where:
                row.append(str(where[i] % 10))
            elif sc.obstacle[i]:
                row.append("#")
            elif sc.nfz[i]:
                row.append("N")
            else:
                row.append("+" if cov[i] else ".")
        grid.append("".join(row))
    return "\n".join(grid)
