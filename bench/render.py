"""Pictures of rollouts: ``uavbench render`` runs a planner for one episode and writes a GIF (one frame per
step) or a PNG (the final state with every path), drawn by :mod:`envs.render`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

from envs.config import UNKNOWN
from envs.render import Trace, draw, frame_ansi, frame_rgb
from envs.sim import CoverageSim
from planners.atomic import atomic_write
from planners.base import Planner

__all__ = ["Trace", "draw", "frame_ansi", "frame_rgb", "render_rollout", "trace_episode", "write_atomic_image"]


def trace_episode(planner: Planner, seed: int = 0) -> tuple[Trace, CoverageSim]:
    """Run one episode of ``planner`` and record it."""
    sim = CoverageSim(planner.scenario, 1)
    sim.reset(seed=seed)
    state = planner.reset(sim)
    tr = Trace()
    hw = planner.scenario.HW
    tr.positions.append(sim.pos[0].copy())
    tr.covered.append(sim.covered[0, :hw].copy())
    tr.hit_obstacle.append(np.zeros(sim.U, bool))
    tr.hit_uav.append(np.zeros(sim.U, bool))
    if sim.belief is not None:
        tr.unknown.append(sim.belief[0] == UNKNOWN)
    while True:
        o0, u0 = sim.c_obstacle[0].copy(), sim.c_uav[0].copy()
        actions, state = planner.act(sim, state)
        res = sim.step(actions)
        tr.positions.append(sim.pos[0].copy())
        tr.covered.append(sim.covered[0, :hw].copy())
        tr.hit_obstacle.append(sim.c_obstacle[0] > o0)
        tr.hit_uav.append(sim.c_uav[0] > u0)
        if sim.belief is not None:
            tr.unknown.append(sim.belief[0] == UNKNOWN)
        if res.done[0]:
            break
    return tr, sim


def write_atomic_image(frames: list[Image.Image], out: Path, fps: int = 6) -> None:
    """Write a PNG (last frame) or a GIF (all frames) via a temporary file, then rename."""
    suffix = out.suffix.lower()
    if suffix not in (".gif", ".png"):
        raise ValueError(f"{out}: output must end in .gif or .png")

    def write(fh: Any) -> None:
        if suffix == ".gif":
            frames[0].save(fh, format="GIF", save_all=True, append_images=frames[1:] + [frames[-1]] * fps,
                           duration=int(1000 / fps), loop=0)
        else:
            frames[-1].save(fh, format="PNG")

    atomic_write(out, write, binary=True)


def render_rollout(planner: Planner, out: str | Path, seed: int = 0, cell: int = 32, fps: int = 6) -> Trace:
    """Run one episode and write it to ``out`` (``.gif`` animation or ``.png`` final picture)."""
    out = Path(out)
    if out.suffix.lower() not in (".gif", ".png"):
        raise ValueError(f"{out}: output must end in .gif or .png")
    tr, sim = trace_episode(planner, seed)
    ks = range(len(tr.positions)) if out.suffix.lower() == ".gif" else [len(tr.positions) - 1]
    frames = [draw(sim, tr, k, cell) for k in ks]
    write_atomic_image(frames, out, fps)
    return tr
