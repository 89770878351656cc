"""``python -m bench.optimum``: the cached table of exact minimum makespans (``results/optimum.json``).

For each map, the incumbent planners fly the task (:func:`planner_steps`: their fewest collision-free
full-coverage steps, an upper bound), then :func:`planners.exact.min_makespan` raises the horizon from the lower
bound until a horizon is feasible or the time limits run out (see :mod:`planners.exact` for the problem solved).
It lives in ``bench`` because it flies the planners through :func:`bench.evaluate.evaluate`.
"""

from __future__ import annotations

from typing import Any

from envs.sim import Scenario
from planners.exact import BACKENDS, collision_free, have_cpsat, min_makespan, parity_bound

DEFAULT_MAPS = ("E1", "E2", "E3", "random:12:12:1", "maze:12:12:1", "rooms:12:12:1")
INCUMBENT_PLANNERS = ("ga", "moead", "boustrophedon", "greedy")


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


def main(argv: list[str] | None = None) -> int:
    import argparse
    import json
    import os
    import platform
    import sys

    from bench.atomic import write_text
    from envs.config import EnvConfig

    ap = argparse.ArgumentParser(prog="python -m bench.optimum", description=__doc__.split("\n")[0])
    ap.add_argument("--maps", nargs="+", default=list(DEFAULT_MAPS))
    ap.add_argument("--uavs", type=int, default=3)
    ap.add_argument("--time-limit", type=float, default=120.0, help="seconds per horizon")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--backend", choices=BACKENDS, default="auto",
                    help="auto: the walks model where it is small, else the time-expanded one (planners/exact)")
    ap.add_argument("--max-horizons", type=int, default=4)
    ap.add_argument("--out", help="write the table here as JSON (default: print it)")
    a = ap.parse_args(argv)
    backend = a.backend if a.backend != "auto" or have_cpsat() else "highs"
    version = "scipy " + __import__("scipy").__version__
    if backend != "highs":
        import ortools

        version = "ortools " + ortools.__version__  # type: ignore[attr-defined]
    tasks = []
    for ref in a.maps:  # every task checked before any work: a bad one is one line and exit code 2
        try:
            cfg = EnvConfig(map=ref, n_uavs=a.uavs, actions=4)
            sc = Scenario(cfg)
        except ValueError as e:  # MapError is a ValueError
            print(f"python -m bench.optimum: error: {e}", file=sys.stderr)
            return 2
        if sc.fixed_starts is None:
            print(f"python -m bench.optimum: error: {ref}: the map has no start cells", file=sys.stderr)
            return 2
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
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    doc = {"problem": "minimum full-coverage makespan, UAV-UAV collisions ignored, pauses only by a blocked move or "
                      "after landing (planners/exact/)", "backend": backend, "solver": version,
           "time_limit_s": a.time_limit, "threads": a.threads,
           "machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                       "load_avg_after": None if load is None else [round(v, 2) for v in load]},
           "results": rows}
    text = json.dumps(doc, indent=1, sort_keys=True) + "\n"
    if a.out:
        write_text(a.out, text)
    else:
        print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
