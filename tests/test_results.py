"""The results model: records round-trip their files, the metric list is defined once, one aggregation."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from bench.results.aggregate import aggregate, mean_ci, summarise
from bench.results.metrics import AGGREGATED, EPISODE_KEYS, FLOORS, MARL_EVAL_EPISODE, TABLE_COLUMNS
from bench.results.record import Record
from bench.results.store import check_record, load_records, write_record
from bench.stats import t_interval

LEGACY = Path(__file__).parent / "golden" / "legacy"


@pytest.mark.parametrize("path", sorted(LEGACY.glob("*.json")), ids=lambda p: p.name.split("__")[0])
def test_a_record_file_of_the_code_before_round_trips(path: Path, tmp_path: Path) -> None:
    raw = json.loads(path.read_text())
    assert check_record(raw) is None
    rec = Record.from_json(raw)
    assert rec.to_json() == raw  # the same keys and values: old files load, new files read the same
    assert rec.cell.planner == raw["cell"]["planner"] and rec.manifest.git == raw["manifest"]["git"]
    written = write_record(tmp_path, rec)
    assert json.loads(written.read_text()) == raw
    assert written.read_text() == path.read_text()  # byte for byte (indent 1, sorted keys)
    assert load_records(tmp_path) == [rec]


def test_absent_and_null_fields_stay_as_they_were() -> None:
    raw = json.loads(sorted(LEGACY.glob("boustrophedon*.json"))[0].read_text())
    rec = Record.from_json(raw)
    assert rec.train_hash is None and "train_hash" in rec.to_json()  # null for a non-learner: written
    assert rec.reason is None and "reason" not in rec.to_json()  # absent: not written
    assert rec.cell.budget is None and rec.to_json()["cell"]["budget"] is None
    raw["future_key"] = {"kept": True}
    assert Record.from_json(raw).to_json()["future_key"] == {"kept": True}


def test_the_metric_list_is_the_one_the_formats_had() -> None:
    assert AGGREGATED == ("coverage", "full_coverage_rate", "steps", "makespan_ratio", "collisions_obstacle",
                          "collisions_uav", "nfz_entries", "revisits", "turns", "energy", "episode_return",
                          "decision_ms", "plan_s", "fit_s")
    assert set(EPISODE_KEYS) == {"coverage", "full_coverage", "steps", "makespan_ratio", "energy",
                                 "collisions_obstacle", "collisions_uav", "waits", "nfz_entries", "episode_return"}
    assert [c[0] for c in TABLE_COLUMNS] == ["coverage", "quality", "full_coverage_rate", "steps", "makespan_ratio",
                                             "collisions_obstacle", "collisions_uav", "nfz_entries", "energy",
                                             "decision_ms", "plan_s", "fit_s"]
    assert list(FLOORS) == ["coverage", "full_coverage_rate", "steps", "makespan_ratio", "collisions_obstacle",
                            "collisions_uav", "nfz_entries", "energy"]
    assert MARL_EVAL_EPISODE["return"] == "episode_return" and "quality" not in MARL_EVAL_EPISODE


def test_one_aggregation_and_one_interval() -> None:
    recs = [Record.from_json(json.loads(p.read_text())) for p in sorted(LEGACY.glob("*.json"))]
    rows = aggregate(recs)
    assert [r.planner for r in rows] == ["a2c", "boustrophedon"]
    assert rows[0].values["trained_steps"] == [3072.0] and rows[0].budget_text() == "3,072 agent-steps"
    assert mean_ci is t_interval
    p = summarise(recs)
    assert p.finished == 2 and p.commits == ["b9b0a39e80"] and p.machines == ["Intel(R) Xeon(R) Processor (2 cores)"]


def test_a_run_is_identified_in_one_place():
    import dataclasses

    from bench.experiment import load_experiment
    from bench.experiment.model import RUN_FIELDS, Cell, run_key
    from bench.results.aggregate import Row
    from bench.results.record import RunCell
    from bench.results.runs_csv import RUNS_COLUMNS

    for cls in (Cell, RunCell):
        assert set(RUN_FIELDS) <= {f.name for f in dataclasses.fields(cls)}, cls
    assert set(RUN_FIELDS) <= set(RUNS_COLUMNS)
    assert set(RUN_FIELDS) - {"seed", "episodes"} <= {f.name for f in dataclasses.fields(Row)}
    cell = load_experiment("quick").cells()[0]
    as_recorded = RunCell.from_json({**cell.key(), "label": "", "learns": False, "offline": False, "budget_unit": ""})
    assert run_key(cell) == run_key(as_recorded) == run_key(cell.key())
