"""Training recipes (``uavbench train --recipe``) and checkpoint choice on validation maps."""

import json

import pytest

from bench.cli import main
from bench.recipes import list_recipes, load_recipe
from planners.rl.sb3_planners import read_meta

TINY = """
description = "tiny"
planner = "ppo"
map = "E1"
timesteps = 96
[settings]
n_copies = 2
n_steps = 8
[validation]
maps = ["maze:8:8:9001-9002"]
episodes = 1
every = 48
"""


def test_a_recipe_trains_and_keeps_the_best_checkpoint_on_validation_maps(tmp_path):
    recipe = tmp_path / "tiny.toml"
    recipe.write_text(TINY)
    out = tmp_path / "run"
    assert main(["train", "--recipe", str(recipe), "--out", str(out), "--no-progress"]) == 0
    rec = json.loads((out / "train.json").read_text())
    assert rec["recipe"] == str(recipe) and rec["num_timesteps"] >= 96 and rec["wall_s"] > 0
    assert rec["params"]["n_copies"] == 2 and rec["validation_best"]["coverage"] > 0
    log = json.loads((out / "validation.json").read_text())
    assert [p["timesteps"] for p in log["points"]] == [48, 96]
    assert {t["map"] for t in log["points"][0]["tasks"]} == {"maze:8:8:9001", "maze:8:8:9002"}
    assert read_meta(out / "best.zip")["num_timesteps"] == log["best"]["timesteps"]
    assert (out / "recipe.toml").read_text() == TINY


@pytest.mark.parametrize("text, reason", [
    ("planner = 'ppo'", "timesteps: missing"),
    ("planner = 'ppo'\ntimesteps = 'lots'", "timesteps: expected int"),
    ("planner = 'ppo'\ntimesteps = 10\nfoo = 1", "foo: unknown key"),
    ("planner = 'ppo'\ntimesteps = 0", "timesteps: must be >= 1"),
    ("planner = 'ppo'\ntimesteps = 10\n[settings]\nn_stepz = 3", "unknown setting"),
    ("planner = 'greedy'\ntimesteps = 10", "not one of the RL planners"),
    ("planner = 'ppo'\ntimesteps = 10\n[validation]\nmaps = ['maze:8:x:1']", "validation"),
    ("planner = 'ppo'\ntimesteps = 10\n[validation]\nmaps = []", "at least one map"),
    ("planner = ", "not valid TOML"),
])
def test_a_bad_recipe_is_one_line_and_exit_2(tmp_path, capsys, text, reason):
    recipe = tmp_path / "bad.toml"
    recipe.write_text(text)
    out = tmp_path / "run"
    assert main(["train", "--recipe", str(recipe), "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and reason in err[0] and err[0].startswith("uavbench: error:"), err
    assert not out.exists()


def test_a_flag_that_contradicts_the_recipe_is_refused(tmp_path, capsys):
    recipe = tmp_path / "tiny.toml"
    recipe.write_text(TINY)
    assert main(["train", "--recipe", str(recipe), "--map", "E2", "--out", str(tmp_path / "r")]) == 2
    assert "conflicts with recipe" in capsys.readouterr().err
    assert main(["train", "--recipe", str(tmp_path / "nope"), "--out", str(tmp_path / "r")]) == 2


def test_built_in_recipes_load_and_build():
    from bench.recipes import check_recipe

    for name in list_recipes():
        check_recipe(load_recipe(name))
    assert main(["recipes"]) == 0


def test_validation_ties_go_to_the_faster_policy():
    from bench.validation import _key

    slow = {"score": 1.0, "coverage": 1.0, "makespan_ratio": 2.4}
    fast = {"score": 1.0, "coverage": 1.0, "makespan_ratio": 2.1}
    assert _key(fast) > _key(slow)
    assert _key({"score": 0.99, "coverage": 1.0, "makespan_ratio": 1.0}) < _key(slow)
    assert _key({"coverage": 0.5}) < _key({"coverage": 0.6})  # older logs without a score or makespan


def test_final_selection_rescores_the_best_checkpoint_and_the_final_policy(tmp_path):
    recipe = tmp_path / "tiny.toml"
    recipe.write_text(TINY + "final_episodes = 2\n")
    out = tmp_path / "run"
    assert main(["train", "--recipe", str(recipe), "--out", str(out), "--no-progress"]) == 0
    log = json.loads((out / "validation.json").read_text())
    fin = log["final"]
    assert fin["episodes"] == 2 and fin["seed"] == 1 and fin["kept"] in ("best", "final")
    assert fin["final"]["timesteps"] == 96 and "makespan_ratio" in fin["best"]
    assert read_meta(out / "best.zip")["num_timesteps"] == fin[fin["kept"]]["timesteps"]
    recipe.write_text(TINY + "final_episodes = -1\n")
    assert main(["train", "--recipe", str(recipe), "--out", str(tmp_path / "bad"), "--no-progress"]) == 2
    assert not (tmp_path / "bad").exists()


def test_a_recipe_may_fix_the_sensing_and_the_command_must_agree(tmp_path, capsys):
    recipe = tmp_path / "s.toml"
    recipe.write_text(TINY.replace('map = "E1"', 'map = "E1"\nsensing = 1'))
    assert load_recipe(str(recipe)).sensing == 1
    assert main(["train", "--recipe", str(recipe), "--sensing", "2", "--out", str(tmp_path / "a")]) == 2
    assert "conflicts with recipe" in capsys.readouterr().err
    recipe.write_text(TINY.replace('map = "E1"', 'map = "E1"\nsensing = "far"'))
    assert main(["train", "--recipe", str(recipe), "--out", str(tmp_path / "b")]) == 2
    assert "sensing" in capsys.readouterr().err and not (tmp_path / "b").exists()
    recipe.write_text(TINY)  # a recipe that leaves the sensing open takes the command's
    out = tmp_path / "c"
    assert main(["train", "--recipe", str(recipe), "--sensing", "1", "--out", str(out), "--no-progress"]) == 0
    assert read_meta(out / "model.zip")["config"]["sensing"] == 1


def _experiment(tmp_path, table):
    path = tmp_path / "exp.toml"
    path.write_text(f'name = "exp"\ntest_maps = ["E1"]\nseeds = [0]\nepisodes = 1\n\n[planners.ppo]\n{table}')
    return path


def test_an_experiment_names_a_recipe_and_overrides_its_settings(tmp_path):
    from bench.experiment import load_experiment

    recipe = load_recipe("ppo_uavbench").settings
    (spec,) = load_experiment(_experiment(tmp_path, 'recipe = "ppo_uavbench"\n')).planners
    assert spec.settings == recipe
    table = 'recipe = "ppo_uavbench"\nsettings = { n_copies = 4, patch = 1, lr_decay = false }\n'
    (spec,) = load_experiment(_experiment(tmp_path, table)).planners
    # an explicit key wins; one set back to the planner's default is the run of a table that never set it
    assert spec.settings == {**{k: v for k, v in recipe.items() if k != "lr_decay"}, "n_copies": 4, "patch": 1}
    paper = {s.variant: s for s in load_experiment("paper").planners}
    assert paper["pg_uavbench"].settings == load_recipe("pg_uavbench").settings


def test_a_recipe_change_reaches_every_cell_that_names_it(tmp_path):
    from bench.experiment import load_experiment

    recipe = tmp_path / "mine.toml"
    recipe.write_text('planner = "ppo"\ntimesteps = 96\n[settings]\nn_copies = 2\n')
    path = _experiment(tmp_path, f'recipe = "{recipe}"\n')
    before = load_experiment(path).cells()[0]
    recipe.write_text('planner = "ppo"\ntimesteps = 96\n[settings]\nn_copies = 4\n')
    after = load_experiment(path).cells()[0]
    assert (before.settings, after.settings) == ({"n_copies": 2}, {"n_copies": 4})
    assert before.config_hash != after.config_hash and before.train_hash != after.train_hash


@pytest.mark.parametrize(("table", "reason"), [
    ('recipe = "nope"\n', r"exp\.toml:7: \[planners\.ppo\] recipe: nope: no such recipe"),
    ('label = "x"\nrecipe = "a2c_uavbench"\n', r"exp\.toml:8: \[planners\.ppo\] recipe 'a2c_uavbench' trains 'a2c'"),
    ('recipe = "ppo_uavbench"\nsettings = { frobnicate = 1 }\n', r"exp\.toml: \[planners\.ppo\] settings: unknown"),
])
def test_an_unknown_recipe_is_one_line_and_exit_2(tmp_path, capsys, table, reason):
    import re

    path = _experiment(tmp_path, table)
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert re.search(reason, err) and "\n" not in err and not (tmp_path / "out").exists()
