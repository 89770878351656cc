"""Rows of an experiment that differ only in how the trained model acts (``Planner.acting_only``: a search over
sampled flights) share one training: one model, the same training time, their own flights."""

from pathlib import Path

from bench.experiment import load_experiment
from bench.results.store import load_records
from bench.run import run_experiment
from bench.run.groups import make_groups

EXP = """
name = "shared"
train_maps = ["E1"]
test_maps = ["E1", "E2"]
seeds = [0]
episodes = 2

[planners.ppo]
budgets = [1536]
settings = { n_copies = 2, n_steps = 8, batch_size = 48, shield = true, temperature = 0.5 }

[planners.ppo_best8]
planner = "ppo"
budgets = [1536]
settings = { n_copies = 2, n_steps = 8, batch_size = 48, shield = true, temperature = 0.5, samples = 8 }

[planners.ppo_other]
planner = "ppo"
budgets = [1536]
settings = { n_copies = 2, n_steps = 8, batch_size = 48, shield = true, temperature = 0.3 }
"""


def test_rows_differing_only_in_acting_share_one_training(tmp_path: Path):
    path = tmp_path / "shared.toml"
    path.write_text(EXP)
    exp = load_experiment(path)
    cells = exp.cells()
    by_variant: dict[str, set[str]] = {}
    for c in cells:
        by_variant.setdefault(c.variant or c.planner, set()).add(c.train_hash)
    assert by_variant["ppo"] == by_variant["ppo_best8"]  # samples only: one training
    assert by_variant["ppo"] != by_variant["ppo_other"]  # temperature shapes demonstrations' flights: its own
    assert len({c.config_hash for c in cells}) == len(cells)  # every row still has its own records
    assert len(make_groups(exp, cells)) == 2

    run_experiment(exp, tmp_path / "out", jobs=1)
    recs = {(r.cell.variant or r.cell.planner, r.cell.test_map): r
            for r in load_records(tmp_path / "out" / "runs" / "shared" / "records")}
    for m in ("E1", "E2"):
        plain, searched = recs[("ppo", m)], recs[("ppo_best8", m)]
        assert plain.metrics["fit_s"] == searched.metrics["fit_s"]  # the same training, timed once
        assert plain.metrics["plan_s"] == 0 and searched.metrics["plan_s"] > 0
        assert searched.metrics["collisions_uav"] == 0
