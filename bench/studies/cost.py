"""What ``uavbench studies list`` estimates: a study's cells, trainings and worker-seconds of training."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from bench.studies.definitions import Study
from bench.studies.variants import StudyRun, combined

#: agent-steps per second per worker (1 torch thread, 2 jobs on the 2-core machine): the median fit rate of
#: the study records of 2026-12-13 (ppo 2,750, recurrent_ppo 2,060; a2c and pg scaled from paper.toml's
#: ratios), rounded down; only for `studies list` estimates
RATES = {"ppo": 2500.0, "a2c": 4000.0, "pg": 3000.0, "recurrent_ppo": 1800.0}
#: the recipe's network (15x15 window, 8-16-16 CNN; docs/rl.md) trains ~2x faster per agent-step: a
#: rerun of study_learning, study_lstm and study_uavs with it took 22.5 min with 2 jobs, evaluation included,
#: where :data:`RATES` estimated 43 min of training alone
RECIPE_SPEEDUP = 2.0


def _rate(planner: str, settings: dict[str, Any]) -> float:
    small = int(settings.get("ego_radius", 11)) <= 7 and list(settings.get("channels", [16, 32, 32])) == [8, 16, 16]
    return RATES.get(planner, 500.0) * (RECIPE_SPEEDUP if small else 1.0)


def estimate(study: Study, path: Path | None = None, run: StudyRun | None = None) -> dict[str, Any]:
    """Cells, trainings and training agent-steps of a study (per planner), and its estimated worker-seconds
    of training at :data:`RATES` (x :data:`RECIPE_SPEEDUP` for the recipe's network; evaluation and non-learners
    not counted)."""
    from planners import PLANNERS

    cells = {c.config_hash: c for c in (run or combined(study, path)).cells()}
    trainings: dict[str, int] = {}
    steps: dict[str, int] = {}
    seen: set[str] = set()
    worker_s = 0.0
    for c in cells.values():
        if not PLANNERS[c.planner].learns or c.train_hash in seen:
            continue
        seen.add(c.train_hash)
        trainings[c.planner] = trainings.get(c.planner, 0) + 1
        steps[c.planner] = steps.get(c.planner, 0) + int(c.budget or 100_000)
        worker_s += int(c.budget or 100_000) / _rate(c.planner, c.settings)
    return {"cells": len(cells), "trainings": trainings, "agent_steps": steps, "worker_s": worker_s}
