"""The pockets option of a task: ``unreachable = "error" | "ignore"`` in experiment files,
``--unreachable ignore`` on the commands that take ``--map``; ignored cells are not coverable, counted, and
coverage is scored over the reachable part."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from bench.cli import main
from bench.experiment import ExperimentError, parse_experiment
from bench.results.store import load_records
from bench.run import run_experiment
from envs.config import EnvConfig
from envs.maps import MapError, load_map, map_file_of, with_unreachable
from envs.sim import CoverageSim

# 6x6: the 3x3 block of the starts is reachable; a 2x2 pocket (top right) and two bottom rows are not (16 cells)
POCKETED = "SSS#..\n...#..\n...###\n######\n......\n......\n"


@pytest.fixture
def pocketed(tmp_path: Path) -> Path:
    p = tmp_path / "pk.txt"
    p.write_text(POCKETED)
    return p


def test_reference_rule():
    assert with_unreachable("E1", "error") == "E1"
    assert with_unreachable("E1", "ignore") == "reachable:E1"
    assert with_unreachable("reachable:E1", "ignore") == "reachable:E1"  # never twice
    assert map_file_of("reachable:a/b.map") == "a/b.map" and map_file_of("E2") == "E2"
    with pytest.raises(ValueError, match="unreachable must be one of error, ignore"):
        with_unreachable("E1", "drop")


def test_ignore_makes_pockets_not_coverable(pocketed):
    with pytest.raises(MapError, match="16 coverable cell.*--unreachable ignore"):
        load_map(pocketed)
    gm = load_map(f"reachable:{pocketed}")
    assert gm.dropped == 16 and gm.n_coverable == 9
    assert load_map("reachable:E1").n_coverable == load_map("E1").n_coverable  # a valid map is unchanged
    sim = CoverageSim(EnvConfig(map=f"reachable:{pocketed}", n_uavs=3), 1)
    assert sim.sc.n_coverable == 9  # the simulator scores coverage over the reachable part


def test_evaluate_refuses_or_ignores(pocketed, capsys):
    assert main(["evaluate", "--planner", "greedy", "--map", str(pocketed), "--episodes", "1", "--json"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "unreachable" in err and "--unreachable ignore" in err
    assert main(["evaluate", "--planner", "greedy", "--map", str(pocketed), "--episodes", "1", "--json",
                 "--unreachable", "ignore"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["unreachable_cells"] == 16 and out["coverage"] == 1.0 and out["full_coverage_rate"] == 1.0
    # a map with nothing unreachable reports 0 under ignore, and nothing under error
    assert main(["evaluate", "--planner", "greedy", "--map", "E1", "--episodes", "1", "--json",
                 "--unreachable", "ignore"]) == 0
    assert json.loads(capsys.readouterr().out)["unreachable_cells"] == 0
    assert main(["evaluate", "--planner", "greedy", "--map", "E1", "--episodes", "1", "--json"]) == 0
    assert "unreachable_cells" not in json.loads(capsys.readouterr().out)


def test_tour_planner_on_the_reachable_part(pocketed, capsys):
    assert main(["evaluate", "--planner", "ga", "--map", str(pocketed), "--episodes", "1", "--json",
                 "--unreachable", "ignore", "--set", "generations=3"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["coverage"] == 1.0 and out["unreachable_cells"] == 16


def test_render_and_maps_take_the_option(pocketed, tmp_path, capsys):
    png = tmp_path / "r.png"
    assert main(["render", "--planner", "greedy", "--map", str(pocketed), "--out", str(png),
                 "--unreachable", "ignore"]) == 0
    assert png.stat().st_size > 0
    capsys.readouterr()
    assert main(["maps", "validate", str(pocketed), "--unreachable", "ignore"]) == 0
    assert "16 unreachable cell(s) made obstacles" in capsys.readouterr().out
    assert main(["maps", "validate", str(pocketed), "--unreachable", "error"]) == 2
    capsys.readouterr()
    assert main(["maps", "show", str(pocketed), "--unreachable", "ignore", "--pockets", "error"]) == 0
    assert main(["evaluate", "--planner", "greedy", "--map", "E1", "--unreachable", "maybe"]) == 2
    assert "invalid choice" in capsys.readouterr().err


def test_train_parser_takes_the_option():
    from bench.cli import build_parser, task_map

    args = build_parser().parse_args(["train", "--planner", "ppo", "--map", "x.map", "--unreachable", "ignore"])
    assert task_map(args) == "reachable:x.map"


def test_experiment_unreachable_key(pocketed, tmp_path):
    doc = {"name": "pk", "test_maps": [str(pocketed)], "seeds": [0], "episodes": 1,
           "planners": {"greedy": {}}}
    with pytest.raises(ExperimentError, match="unreachable"):
        parse_experiment(dict(doc))  # refused as before: the map does not load
    with pytest.raises(ExperimentError, match="unreachable must be one of 'error', 'ignore'"):
        parse_experiment(dict(doc, unreachable="drop"))
    exp = parse_experiment(dict(doc, unreachable="ignore"))
    assert exp.test_maps == (f"reachable:{pocketed}",)
    s = run_experiment(exp, out=tmp_path / "out", jobs=1, stream=open(os.devnull, "w"))
    assert s.ok and s.ran == 1
    (rec,) = load_records(tmp_path / "out" / "runs" / "pk" / "records")
    assert rec.metrics["unreachable_cells"] == 16 and rec.metrics["coverage"] == 1.0
    # editing the map file changes the cell's config hash (the digest reads the file behind the prefix)
    first = exp.cells()[0].config_hash
    pocketed.write_text(POCKETED.replace("SSS#..", "SSS.#."))
    exp2 = parse_experiment(dict(doc, unreachable="ignore"))
    assert exp2.cells()[0].config_hash != first


def test_real_maps_experiment_reads_its_stand_ins():
    from bench.experiment import load_experiment

    exp = load_experiment("real_maps")
    assert len(exp.test_maps) == 4 and all(m.startswith("reachable:") and m.endswith(".map") for m in exp.test_maps)
    gms = [load_map(m) for m in exp.test_maps]
    assert [g.shape for g in gms] == [(32, 32)] * 3 + [(64, 64)]
    assert gms[-1].dropped > 0 and all(len(g.starts) == 8 for g in gms)  # pockets ignored, corner starts
