"""marl-eval itself reads ``uavbench export --format marl-eval``: its ``DiagnoseData`` finds the layout valid,
its ``data_process_pipeline`` processes it and ``create_matrices_for_rliable`` builds the (runs x tasks)
matrices its aggregate scores take, with the values of the records; also for an experiment with holes."""

from __future__ import annotations

import copy
import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from bench.cli import main
from bench.experiment import load_experiment
from bench.results.store import load_records
from bench.run.runner import run_experiment

marl_eval = pytest.importorskip("marl_eval")
from marl_eval.utils.data_processing_utils import create_matrices_for_rliable, data_process_pipeline  # noqa: E402
from marl_eval.utils.diagnose_data_errors import DiagnoseData  # noqa: E402

TINY = Path(__file__).parent / "golden" / "tiny.toml"
NORMALIZE = ["return", "steps", "energy"]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """tests/golden/tiny.toml run to the end (non-learners, 2 seeds, E1 and E2)."""
    out = tmp_path_factory.mktemp("tiny")
    with open(os.devnull, "w") as devnull:
        assert run_experiment(load_experiment(TINY), out=out, stream=devnull).ok
    return out


def _export(results: Path, out: Path, *extra: str) -> dict:
    assert main(["export", str(TINY), "--format", "marl-eval", "--results", str(results), "--out", str(out),
                 *extra]) == 0
    return json.loads(out.read_text())


def _read_by_marl_eval(data: dict, normalize: list[str] = NORMALIZE) -> tuple[dict, dict]:
    """marl-eval's own checks and pipeline; its matrices for rliable (it prints, never raises, on a bad file:
    a processed file has its ``extra`` entry)."""
    check = DiagnoseData(copy.deepcopy(data)).check_data()
    assert check == {"uavbench": dict.fromkeys(("valid_algorithms", "valid_algorithm_names", "valid_runs",
                                                "valid_steps", "valid_metrics"), True)}
    processed = data_process_pipeline(copy.deepcopy(data), metrics_to_normalize=normalize)
    assert "extra" in processed, "data_process_pipeline refused the export"
    extra = processed["extra"]
    matrices, _ = create_matrices_for_rliable(processed, "uavbench", normalize)
    return extra, matrices


def test_marl_eval_reads_the_export_with_the_records_values(tiny, tmp_path):
    data = _export(tiny, tmp_path / "tiny.json")
    extra, matrices = _read_by_marl_eval(data)
    algs = ["boustrophedon", "ga_short", "ga", "greedy", "random"]
    assert sorted(extra["algorithm_list"]) == sorted(algs) and extra["number_of_runs"] == 2
    assert extra["environment_list"] == {"uavbench": ["e1_3uav", "e2_3uav"]}
    assert {"mean_coverage", "mean_quality", "mean_norm_return", "mean_norm_steps"} <= set(matrices)
    recs = [r for r in load_records(tiny / "runs" / "tiny" / "records") if r.ok]
    tasks = extra["environment_list"]["uavbench"]
    for alg in algs:
        m = matrices["mean_coverage"][alg]
        assert m.shape == (2, 2)  # runs x tasks
        for r in (r for r in recs if r.cell.name == alg):
            j = tasks.index(f"{r.cell.test_map.lower()}_3uav")
            assert m[r.cell.seed, j] == pytest.approx(r.metrics["coverage"])
    # an aggregate score on marl-eval's matrices, as rliable takes them: the mean over runs and tasks
    assert float(np.mean(matrices["mean_coverage"]["greedy"])) == 1.0
    assert 0.0 <= float(np.mean(matrices["mean_norm_steps"]["random"])) <= 1.0


def test_an_experiment_with_holes_is_still_rectangular(tiny, tmp_path, capsys):
    """A planner refused on one map, a seed that failed: marl-eval needs every algorithm on every task with
    the same runs, so the export keeps what is complete and says what it left out."""
    records = tmp_path / "records"
    shutil.copytree(tiny / "runs" / "tiny" / "records", records)
    for p in records.glob("random__E2__*.json"):  # random has no run on E2
        p.unlink()
    next(records.glob("greedy__E2__*__s1__*.json")).unlink()  # greedy lost seed 1 on E2
    capsys.readouterr()
    data = _export(tiny, tmp_path / "holes.json", "--records", str(records))
    notes = capsys.readouterr().out
    assert "uavbench: left out random: no runs on e2_3uav" in notes
    assert "uavbench: left out run_1 of every algorithm: greedy on e2_3uav has no such run" in notes
    env = data["uavbench"]
    assert set(env["e1_3uav"]) == set(env["e2_3uav"]) == {"boustrophedon", "ga_short", "ga", "greedy"}
    assert all(list(runs) == ["run_0"] for task in env.values() for runs in task.values())
    extra, matrices = _read_by_marl_eval(data)
    assert matrices["mean_coverage"]["greedy"].shape == (1, 2)


def test_a_metric_without_a_value_is_left_out_everywhere():
    from bench.export import layout_problems, rectangular

    run = {"step_1": {"step_count": 0, "coverage": [1.0], "quality": [None]},
           "absolute_metrics": {"coverage": [1.0], "quality": [None]}}
    data = {"uavbench": {"e1_3uav": {"a": {"run_0": copy.deepcopy(run)}, "b": {"run_0": copy.deepcopy(run)}}}}
    data["uavbench"]["e1_3uav"]["b"]["run_0"]["step_1"]["quality"] = [0.5]
    assert rectangular(data) == ["uavbench: left out metric quality: not a number in every run"]
    assert layout_problems(data) == []
    _, matrices = _read_by_marl_eval(data, ["coverage"])
    assert set(matrices) == {"mean_norm_coverage"}


def test_two_maps_with_one_stem_are_two_tasks():
    from bench.export import _map_names

    assert _map_names(["E2", "a/m.txt", "b/m.txt", "maze:9:9:2"]) == {
        "E2": "E2", "a/m.txt": "a_m.txt", "b/m.txt": "b_m.txt", "maze:9:9:2": "maze:9:9:2"}
