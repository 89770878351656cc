"""Checkpoint selection on a validation set of generated maps, never on the test maps (E2, E3).

During ``uavbench train`` (a recipe's ``[validation]`` table, or ``--val-maps``) the policy is evaluated every
``every`` agent-steps on maps no training uses (generated with seeds of their own, e.g.
``maze:16:16:9001``); the scores go to ``OUT/validation.json`` and the best checkpoint so far to
``OUT/best.zip`` (as rl-baselines3-zoo's ``EvalCallback`` keeps ``best_model.zip``).
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from planners.atomic import write_text

#: seeds of the validation maps start here, far from any training map seed (1-1000 in the recipes)
VALIDATION_SEEDS = 9001


@dataclass(frozen=True)
class ValidationSet:
    """Maps (references, as ``--map`` takes them), UAV counts and episodes of one validation pass."""

    maps: tuple[str, ...]
    uavs: tuple[int, ...] = (3,)
    episodes: int = 2
    every: int = 250_000
    seed: int = 0
    #: > 0: after training, the best checkpoint and the final policy are scored again with this many episodes
    #: (seed + 1, other episodes than the periodic passes) and the better is kept as best.zip
    final_episodes: int = 0

    def __post_init__(self) -> None:
        if not self.maps:
            raise ValueError("validation: give at least one map")
        if self.episodes < 1 or self.every < 1 or not self.uavs or min(self.uavs) < 1:
            raise ValueError("validation: episodes, every and uavs must be >= 1")
        if self.final_episodes < 0:
            raise ValueError("validation: final_episodes must be >= 0")
        from envs.maps import load_map
        from envs.sim import Scenario  # noqa: F401 - imported here so a bad map fails before training

        for ref in self.maps:
            load_map(ref)


def score(planner: Any, vs: ValidationSet) -> dict[str, Any]:
    """Coverage, full-coverage rate and obstacle collisions of ``planner``'s current policy on every
    validation map and UAV count (means over episodes), their means over tasks, and the selection score
    ``score`` = (coverage + full-coverage rate) / 2: a policy that leaves the last cells of every map is not
    the best one, however close its coverage; among equal scores the lower mean makespan ratio (steps /
    lower bound, censored at the step limit) wins."""
    from bench.evaluate import evaluate

    rows = []
    t0 = time.perf_counter()
    for ref in vs.maps:
        for u in vs.uavs:
            q = planner.transfer(planner.config.replace(map=ref, n_uavs=u))
            s = evaluate(q, episodes=vs.episodes, seed=vs.seed, warmup=False).summary()
            rows.append({"map": ref, "uavs": u, "coverage": s["coverage"],
                         "full_coverage_rate": s["full_coverage_rate"],
                         "collisions_obstacle": s["collisions_obstacle"], "makespan_ratio": s["makespan_ratio"]})
    mean = {k: float(np.mean([r[k] for r in rows])) for k in ("coverage", "full_coverage_rate",
                                                              "collisions_obstacle", "makespan_ratio")}
    mean["score"] = (mean["coverage"] + mean["full_coverage_rate"]) / 2
    return {**mean, "tasks": rows, "seconds": round(time.perf_counter() - t0, 3)}


def _key(point: dict[str, Any]) -> tuple[float, float, float]:
    # ties (every map covered in every episode) go to the faster policy: the lower mean makespan ratio
    return (point.get("score", point["coverage"]), point["coverage"], -point.get("makespan_ratio", float("inf")))


def make_callback(planner: Any, vs: ValidationSet, best_path: Path, log_path: Path) -> Any:
    """An SB3 callback that scores the policy every ``vs.every`` agent-steps and saves the best one."""
    from stable_baselines3.common.callbacks import BaseCallback

    class ValidationCallback(BaseCallback):  # type: ignore[misc]
        def __init__(self) -> None:
            super().__init__(verbose=0)
            self.log: dict[str, Any] = {"maps": list(vs.maps), "uavs": list(vs.uavs), "episodes": vs.episodes,
                                        "every": vs.every, "points": []}
            if log_path.exists():  # a resumed training continues its log and keeps its best
                try:
                    old = json.loads(log_path.read_text())
                    if isinstance(old, dict) and isinstance(old.get("points"), list):
                        self.log["points"] = old["points"]
                except (OSError, ValueError):
                    pass
            self.last = self.log["points"][-1]["timesteps"] if self.log["points"] else 0
            self.best = max((_key(p) for p in self.log["points"]), default=(-1.0, -1.0, -float("inf")))

        def _on_training_start(self) -> None:
            if planner.info.get("demonstrations") and not self.log["points"]:
                self.evaluate_now()  # the policy cloned from the demonstrations is a candidate too

        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            if self.num_timesteps - self.last < vs.every:
                return
            self.evaluate_now()

        def evaluate_now(self) -> None:
            self.last = self.num_timesteps
            s = score(planner, vs)
            key = _key(s)
            s = {"timesteps": int(self.num_timesteps), **s, "best": key > self.best}
            if key > self.best:
                self.best = key
                planner.save(best_path)
            self.log["points"].append(s)
            self.log["best"] = max(self.log["points"], key=_key)
            self.log["best"] = {k: v for k, v in self.log["best"].items() if k != "tasks"}
            write_text(log_path, json.dumps(self.log, indent=1, allow_nan=False) + "\n")
            if self.logger is not None:
                self.logger.record("validation/coverage", s["coverage"])
                self.logger.record("validation/score", s["score"])
                self.logger.record("validation/full_coverage_rate", s["full_coverage_rate"])

    return ValidationCallback()


def final_selection(planner: Any, vs: ValidationSet, best_path: Path, log_path: Path) -> dict[str, Any] | None:
    """With ``vs.final_episodes``: score the best checkpoint and ``planner``'s final policy again, with more
    episodes and other episode seeds than the periodic passes (whose few episodes tie once every map is
    covered), keep the better as ``best_path`` and record both in the log's ``final``. A decaying learning
    rate often ends on a better policy than an early checkpoint that tied at a perfect score."""
    if vs.final_episodes < 1 or not best_path.exists():
        return None
    again = dataclasses.replace(vs, episodes=vs.final_episodes, seed=vs.seed + 1)
    best = type(planner)(planner.config, seed=planner.seed).load(best_path)
    cands = {"best": (best.num_timesteps, score(best, again)), "final": (planner.num_timesteps, score(planner, again))}
    kept = max(cands, key=lambda k: _key(cands[k][1]))
    if kept == "final":
        planner.save(best_path)
    final = {"episodes": again.episodes, "seed": again.seed, "kept": kept,
             **{k: {"timesteps": int(t), **{m: v for m, v in sc.items() if m != "tasks"}}
                for k, (t, sc) in cands.items()}}
    log = json.loads(log_path.read_text()) if log_path.exists() else {}
    log["final"] = final
    if kept == "final":
        log["best"] = final["final"]
    write_text(log_path, json.dumps(log, indent=1, allow_nan=False) + "\n")
    return final
