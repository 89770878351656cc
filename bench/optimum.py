"""``uavbench optimum``: the cached table of exact minimum makespans (``results/optimum.json``), and its reading
(:func:`best_bounds`, the optimum column of the report's tables and of ``uavbench bench plan``).

For each map, the incumbent planners fly the task (:func:`planner_steps`: their fewest collision-free
full-coverage steps, an upper bound), then :func:`planners.exact.min_makespan` raises the horizon from the lower
bound until a horizon is feasible or the time limits run out (see :mod:`planners.exact` for the problem solved).
It lives in ``bench`` because it flies the planners through :func:`bench.evaluate.evaluate`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from envs.sim import Scenario
from planners.exact import BACKENDS, collision_free, have_cpsat, min_makespan, parity_bound

DEFAULT_MAPS = ("E1", "E2", "E3", "random:12:12:1", "maze:12:12:1", "rooms:12:12:1")
INCUMBENT_PLANNERS = ("ga", "moead", "boustrophedon", "greedy")
OPTIMUM = Path(__file__).resolve().parents[1] / "results" / "optimum.json"


def best_bounds(path: Path = OPTIMUM) -> dict[tuple[str, int], dict[str, Any]]:
    """(map, UAVs) -> the cached exact result (``uavbench optimum``): ``lower`` (proven bound), ``upper``,
    ``optimal``; empty when the file is missing."""
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return {(r["map"], int(r["n_uavs"])): r for r in doc.get("results", []) if r.get("actions") == 4}


def planner_steps(cfg: Any, seeds: int = 5) -> dict[str, int]:
    """Each planner's fewest full-coverage steps over ``seeds`` seeds, from flown plans with no UAV collision
    (valid plans of the problem solved here, so each is an upper bound on its minimum)."""
    from bench.evaluate import evaluate
    from planners import PLANNERS

    out: dict[str, int] = {}
    for name in INCUMBENT_PLANNERS:
        cls = PLANNERS[name]
        for seed in range(seeds if cls.offline else 1):
            m = evaluate(cls(cfg, seed=seed).fit(), episodes=1, seed=seed, warmup=False).episodes[0]
            if m.full_coverage and m.collisions_uav == 0:
                out[name] = min(out.get(name, m.steps), m.steps)
    return out


def add_optimum(ap: argparse.ArgumentParser) -> None:
    """``uavbench optimum``'s options (``ap`` is its parser)."""
    ap.add_argument("--maps", nargs="+", default=list(DEFAULT_MAPS))
    ap.add_argument("--uavs", type=int, default=3)
    ap.add_argument("--time-limit", type=float, default=120.0, help="seconds per horizon")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--backend", choices=BACKENDS, default="auto",
                    help="auto: the walks model where it is small, else the time-expanded one (planners/exact)")
    ap.add_argument("--max-horizons", type=int, default=4)
    ap.add_argument("--out", help="write the table here as JSON (default: print it)")
    ap.set_defaults(func=cmd_optimum)


def cmd_optimum(a: argparse.Namespace) -> int:
    from bench.cli.common import UsageError
    from envs.config import EnvConfig
    from planners.atomic import write_text
    from planners.provenance import machine_load

    backend = a.backend if a.backend != "auto" or have_cpsat() else "highs"
    version = "scipy " + __import__("scipy").__version__
    if backend != "highs":
        if not have_cpsat():  # walks and cpsat are OR-Tools models: one line, not an ImportError
            raise UsageError(f"--backend {backend} needs OR-Tools (pip install -e '.[exact]'); "
                             "--backend highs or auto runs without it")
        import ortools

        version = "ortools " + ortools.__version__  # type: ignore[attr-defined]
    tasks = []
    for ref in a.maps:  # every task checked before any work: a bad one is one line and exit code 2
        try:
            cfg = EnvConfig(map=ref, n_uavs=a.uavs, actions=4)
            sc = Scenario(cfg)
        except ValueError as e:  # MapError is a ValueError
            raise UsageError(str(e)) from None
        if sc.fixed_starts is None:
            raise UsageError(f"{ref}: the map has no start cells")
        tasks.append((ref, cfg, sc, sc.fixed_starts))
    rows = []
    for ref, cfg, sc, starts in tasks:
        steps = planner_steps(cfg)
        upper = min(steps.values()) if steps else None
        res = min_makespan(sc, starts, a.time_limit, a.threads, backend, upper=upper, max_horizons=a.max_horizons)
        row = {"map": ref, "n_uavs": a.uavs, "actions": 4, "lower_bound_sim": int(sc.lower_bound(starts)),
               "parity_bound": parity_bound(sc, starts), "lower": res.lower, "upper": res.upper,
               "optimal": res.optimal, "gap": None if res.gap is None else round(res.gap, 4),
               "incumbent": "solver" if res.paths is not None else
               ",".join(k for k, v in steps.items() if v == upper),
               "planner_steps": steps, "solve_s": round(res.solve_s, 1), "horizons": res.horizons,
               "witness": res.paths,
               "witness_collision_free": None if res.paths is None else collision_free(res.paths)}
        print(f"{ref}: lower {res.lower}, upper {res.upper}, optimal {res.optimal}, planners {steps}, "
              f"{res.solve_s:.0f} s", flush=True)
        rows.append(row)
    doc = {"problem": "minimum full-coverage makespan, UAV-UAV collisions ignored, pauses only by a blocked move or "
                      "after landing (planners/exact/)", "backend": backend, "solver": version,
           "time_limit_s": a.time_limit, "threads": a.threads, "machine_after": machine_load(), "results": rows}
    text = json.dumps(doc, indent=1, sort_keys=True) + "\n"
    if a.out:
        write_text(a.out, text)
    else:
        print(text)
    return 0
