"""``uavbench bench rl throughput --recipes``: the recipes' training throughput, its breakdown, the tables."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from bench.cli import main
from bench.speed.rl_train import PARTS, markdown


def test_an_unknown_recipe_is_one_line_and_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "rl", "throughput", "--recipes", "no_such_recipe", "--timesteps", "96"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no_such_recipe" in err[0]


def test_against_a_folder_that_is_no_source_tree_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "rl", "throughput", "--recipes", "ppo_uavbench", "--against", str(tmp_path)]) == 2
    assert "not a uavbench source tree" in capsys.readouterr().err


def test_markdown_has_a_row_per_recipe_and_tree() -> None:
    parts = dict.fromkeys(PARTS, 1.0)
    row = {"this_median": 2000.0, "against_median": 1000.0, "ratio": 2.0, "this_parts_s": parts,
           "against_parts_s": parts}
    md = markdown({"trees": {"this": "/a", "against": "/b"}, "recipes": {"ppo_uavbench": row}}).splitlines()
    assert md[2] == "| ppo_uavbench | 2,000 | 1,000 | 2.00x |"
    assert [line.split(" | ")[1] for line in md if line.startswith("| ppo_uavbench | ") and "x |" not in line] \
        == ["this", "against"]


@pytest.mark.slow
def test_a_breakdown_run_accounts_for_its_time(tmp_path: Path) -> None:
    out = tmp_path / "rl.json"
    assert main(["bench", "rl", "throughput", "--recipes", "ppo_uavbench", "--timesteps", "2048", "--repeats", "1",
                 "--breakdown", "--out", str(out)]) == 0
    run = json.loads(out.read_text())["training"]["recipes"]["ppo_uavbench"]["runs"]["this"][0]
    p = run["parts_s"]
    assert run["timesteps"] >= 2048 and run["agent_steps_per_s"] > 0
    assert p["obs"] <= p["env"] and p["bias"] <= p["policy"] and p["ubias"] <= p["fwd"]
    total = sum(p[k] for k in ("env", "policy", "sb3", "fwd", "bwd", "opt", "rest"))
    assert total == pytest.approx(run["cpu_s"], rel=1e-6)
