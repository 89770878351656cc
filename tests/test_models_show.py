"""``uavbench models show MODEL [--curve] [--json]``: a model's record and curve."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from bench.cli import main

MODEL = Path(__file__).resolve().parents[1] / "results" / "models" / "a2c_E1_3uav.zip"
pytestmark = pytest.mark.skipif(not MODEL.exists(), reason="shipped model not present")


def test_show_prints_the_record(capsys):
    assert main(["models", "show", str(MODEL)]) == 0
    out = capsys.readouterr().out
    for word in ("planner      a2c", "agent-steps  ", "wall time", "task         map=E1, n_uavs=3",
                 "settings", "curve        "):
        assert word in out, word
    assert "timesteps\twall_s" not in out  # the curve only with --curve


def test_show_json_and_curve(capsys):
    from planners.rl import persistence

    meta = persistence.read_meta(MODEL)
    assert main(["models", "show", str(MODEL), "--json", "--curve"]) == 0
    rec = json.loads(capsys.readouterr().out)
    assert rec["planner"] == "a2c" and rec["agent_steps"] == meta["num_timesteps"]
    assert rec["settings"] == meta["params"] and rec["task"]["map"] == meta["config"]["map"]
    assert rec["curve"]["timesteps"] == meta["curve"]["timesteps"]
    assert rec["wall_s"] == meta["curve"]["wall_s"][-1] and rec["curve_points"] == len(meta["curve"]["timesteps"])
    assert main(["models", "show", str(MODEL), "--curve"]) == 0
    lines = capsys.readouterr().out.splitlines()
    head = lines.index("timesteps\twall_s\tepisodes\tcoverage\tepisode_return")
    assert len(lines) - head - 1 == rec["curve_points"]


def test_show_refusals(tmp_path, capsys):
    bad = tmp_path / "x.zip"
    bad.write_text("not a zip")
    assert main(["models", "show", str(bad)]) == 2
    assert main(["models", "inspect", str(MODEL), "--curve"]) == 2
    assert main(["models", "show", str(MODEL), "--out", str(tmp_path / "y.zip")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 3 and "not a uavbench model" in err[0] and "applies to models show only" in err[1]
