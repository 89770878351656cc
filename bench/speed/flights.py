"""Flights against their plans: every offline planner and greedy on generated maps with packed starts, one line
of Markdown a (map, UAVs, planner): steps flown, the planner's ``scheduled_makespan``, coverage, collisions.

``python -m bench.speed.flights`` (the table of docs/evolutionary.md); ``--quick`` for 32x32 only. The maps are
the property test's (``tests/test_flights.py``): a generated map, its start cells replaced by ``n`` cells
side by side on the first free cells, the step limit three times the task's default.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from envs.config import EnvConfig
from envs.maps import load_map
from envs.rollout import rollout
from envs.sim import CoverageSim, Scenario
from planners import PLANNERS, OfflinePlanner, make_planner

CELLS = [("rooms:32:32:1", 8), ("maze:32:32:1", 8), ("random:32:32:1", 16), ("rooms:64:64:1", 16),
         ("maze:64:64:1", 16), ("random:64:64:1", 16), ("rooms:128:128:1", 16), ("maze:128:128:1", 16),
         ("random:128:128:1", 16)]


def packed_task(folder: Path, ref: str, n_uavs: int, packing: str = "top", seed: int = 0,
                actions: int = 4) -> EnvConfig:
    """The generated map ``ref`` with ``n_uavs`` start cells placed by ``packing`` (``top``: the first free
    cells, side by side; ``cluster``: the cells nearest one random cell; ``spread``: random cells), written to
    ``folder``; the step limit three times the default."""
    gm = load_map(ref)
    rows = [list(r) for r in gm.to_text().replace("S", ".").splitlines()]
    free = [(r, c) for r, row in enumerate(rows) for c, ch in enumerate(row) if ch == "."]
    rng = np.random.default_rng(seed)
    if packing == "top":
        pick = free[:n_uavs]
    elif packing == "cluster":
        r0, c0 = free[int(rng.integers(len(free)))]
        pick = sorted(free, key=lambda p: (abs(p[0] - r0) + abs(p[1] - c0), p))[:n_uavs]
    else:
        pick = [free[i] for i in rng.choice(len(free), n_uavs, replace=False)]
    for r, c in pick:
        rows[r][c] = "S"
    path = Path(folder) / f"{ref.replace(':', '_')}_{n_uavs}_{packing}_{seed}.txt"
    path.write_text("\n".join("".join(r) for r in rows) + "\n")
    cfg = EnvConfig(map=str(path), n_uavs=n_uavs, actions=actions)
    return EnvConfig(map=str(path), n_uavs=n_uavs, actions=actions, i_max=3 * Scenario(cfg).i_max)


def greedy_metrics(cfg: EnvConfig):  # type: ignore[no-untyped-def]
    """One episode of ``greedy`` from the map's starts."""
    planner = make_planner("greedy", cfg)
    sim = CoverageSim(planner.scenario, 1)
    sim.reset(seed=0)
    state = planner.reset(sim)
    while True:
        a, state = planner.act(sim, state)
        if sim.step(a).done[0]:
            return sim.episode_metrics(0)


def main(argv: list[str] | None = None) -> int:
    """Print the table (module docstring)."""
    ap = argparse.ArgumentParser(prog="python -m bench.speed.flights")
    ap.add_argument("--quick", action="store_true", help="32x32 maps only")
    args = ap.parse_args(argv)
    offline = [n for n, cls in PLANNERS.items() if cls.offline and not cls.learns]
    print("| map | UAVs | planner | flown steps | scheduled | coverage | UAV coll. | obstacle coll. | plan s |")
    print("|---|---:|---|---:|---:|---:|---:|---:|---:|")
    with tempfile.TemporaryDirectory() as tmp:
        for ref, n in CELLS[:3] if args.quick else CELLS:
            cfg = packed_task(Path(tmp), ref, n)
            t0 = time.perf_counter()
            g = greedy_metrics(cfg)
            rows: list[tuple[str, Any, Any, float]] = [("greedy", g, "-", time.perf_counter() - t0)]
            for name in offline:
                planner = make_planner(name, cfg)
                assert isinstance(planner, OfflinePlanner)
                fixed = planner.scenario.fixed_starts
                assert fixed is not None  # the map's S cells
                starts = [int(c) for c in fixed]
                t0 = time.perf_counter()
                plan = planner.plan(np.asarray(starts))
                rows.append((name, rollout(planner.scenario, plan, starts), planner.info.get("scheduled_makespan"),
                             time.perf_counter() - t0))
            for name, m, sched, s in rows:
                print(f"| {ref} | {n} | {name} | {m.full_coverage_step} | {sched} | {m.coverage:.3f} | "
                      f"{m.collisions_uav} | {m.collisions_obstacle} | {s:.1f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
