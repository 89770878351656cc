"""What `make bench` runs: every registered non-learning reference planner on the built-in maps."""

from __future__ import annotations

import json

from bench.evaluate import evaluate
from envs.config import EnvConfig
from planners import PLANNERS


def main() -> None:
    for map_name in ("E1", "E2", "E3"):
        for name in ("random", "greedy"):
            planner = PLANNERS[name](EnvConfig(map=map_name, n_uavs=3), seed=0)
            res = evaluate(planner.fit(), episodes=5, seed=0).summary()
            keep = ("planner", "map", "coverage", "full_coverage_rate", "steps", "makespan_ratio",
                    "collisions_obstacle", "collisions_uav", "energy", "decision_ms")
            print(json.dumps({k: res[k] for k in keep}))


if __name__ == "__main__":
    main()
