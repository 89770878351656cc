"""Planner variants in an experiment: one registered planner in two rows with their own settings and labels."""

import json

import pytest

from bench.cli import main
from bench.experiment import ExperimentError, load_experiment

EXP = """
name = "variants"
test_maps = ["E1", "E2"]
seeds = [0]
episodes = 1
[planners.ppo]
budgets = [96]
settings = { n_copies = 2, n_steps = 8 }
[planners.ppo_masked]
planner = "ppo"
label = "PPO (masked)"
budgets = [96]
settings = { n_copies = 2, n_steps = 8, mask = true }
[planners.greedy]
"""


def test_a_variant_is_its_own_row_with_its_own_training(tmp_path):
    path = tmp_path / "variants.toml"
    path.write_text(EXP)
    exp = load_experiment(str(path))
    cells = exp.cells()
    assert {c.variant for c in cells if c.planner == "ppo"} == {"", "ppo_masked"}
    assert len({c.train_hash for c in cells if c.planner == "ppo"}) == 2
    plain = next(c for c in cells if c.planner == "greedy")
    assert "variant" not in plain.key()  # plain planners keep their hashes
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--jobs", "1"]) == 0
    assert main(["report", str(path), "--out", str(out)]) == 0
    table3 = (out / "tables" / "table3.md").read_text()
    assert "PPO (masked)" in table3 and "| PPO |" in table3
    assert "Not in these records" not in (out / "REPORT.md").read_text()  # a variant's rows are its records
    recs = [json.loads(p.read_text()) for p in (out / "runs" / "variants").rglob("*.json")
            if not p.name.startswith(".")]
    masked = [r for r in recs if r.get("cell", {}).get("variant") == "ppo_masked"]
    assert masked and all(r["metrics"]["collisions_obstacle"] == 0 for r in masked)


@pytest.mark.parametrize("table, reason", [
    ('[planners.x]\nplanner = "nope"', "unknown planner"),
    ('[planners.greedy2]\nplanner = "ppo"\nsettings = { bogus = 1 }', "unknown setting"),
    ('[planners.random]\nplanner = "ppo"', "registered planner's name"),
    ('[planners."a b"]\nplanner = "ppo"', "variant's name"),
])
def test_a_bad_variant_is_refused(tmp_path, table, reason):
    path = tmp_path / "bad.toml"
    path.write_text('name = "bad"\ntest_maps = ["E1"]\n' + table)
    with pytest.raises(ExperimentError, match=reason):
        load_experiment(str(path))


def test_a_pretrained_model_is_a_row_beside_the_trainings(tmp_path):
    from envs.config import EnvConfig
    from planners import make_planner

    p = make_planner("ppo", EnvConfig(map="E1"), seed=0, n_copies=2, n_steps=8, mask=True, curve_every=1)
    p.fit(96)
    model = p.save(tmp_path / "m.zip")
    path = tmp_path / "shipped.toml"
    path.write_text(f'name = "shipped"\ntest_maps = ["E1", "E2"]\nseeds = [0]\nepisodes = 1\n'
                    f'[planners.ppo_shipped]\nplanner = "ppo"\nlabel = "PPO (shipped)"\n'
                    f'settings = {{ pretrained = "{model}" }}\n')
    exp = load_experiment(str(path))
    h0 = exp.cells()[0].config_hash
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--jobs", "1"]) == 0
    recs = [json.loads(f.read_text()) for f in (out / "runs" / "shipped").rglob("*.json") if not f.name.startswith(".")]
    recs = [r for r in recs if r.get("status") == "ok"]
    assert len(recs) == 2 and all(r["metrics"]["collisions_obstacle"] == 0 for r in recs)
    assert all(r["info"]["model_timesteps"] == p.num_timesteps for r in recs)  # loaded, not trained
    wall = p.info["curve"]["wall_s"][-1]
    assert all(r["metrics"]["fit_s"] == pytest.approx(wall) for r in recs)  # what the model cost to train
    p.learn(48)
    p.save(model)  # another model in the same file: another run
    assert load_experiment(str(path)).cells()[0].config_hash != h0


def test_a_missing_pretrained_model_is_refused_before_anything_runs(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text('name = "bad"\ntest_maps = ["E1"]\n[planners.ppo_shipped]\nplanner = "ppo"\n'
                    'settings = { pretrained = "nope.zip" }\n')
    with pytest.raises(ExperimentError, match="no such file"):
        load_experiment(str(path))
    assert main(["evaluate", "--planner", "greedy", "--episodes", "1"]) == 0
    assert main(["train", "--planner", "ppo", "--set", "pretrained=nope.zip", "--out", str(tmp_path / "r")]) == 2
    assert "no such file" in capsys.readouterr().err and not (tmp_path / "r").exists()
