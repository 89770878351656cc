"""`uavbench tune`: a study killed mid-way resumes where it stopped."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest

optuna = pytest.importorskip("optuna")


def complete_trials(storage):
    from bench.tune import open_storage

    try:
        study = optuna.load_study(study_name="t", storage=open_storage(storage))
    except KeyError:
        return []
    return study.get_trials(states=(optuna.trial.TrialState.COMPLETE,))


def test_killed_study_resumes(tmp_path):
    storage = tmp_path / "study.log"
    cmd = [sys.executable, "-m", "bench", "tune", "--planner", "ppo", "--trials", "3", "--storage", str(storage),
           "--study-name", "t", "--timesteps", "96", "--episodes", "1", "--set", "n_copies=2",
           "--set", "threads=1", "--write-defaults", str(tmp_path / "best.json")]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    deadline = time.time() + 240
    while time.time() < deadline and len(complete_trials(storage)) < 1 and proc.poll() is None:
        time.sleep(0.5)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    first = complete_trials(storage)
    assert 1 <= len(first) <= 3
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert f"{len(first)} trials finished" in out.stderr
    final = complete_trials(storage)
    assert len(final) == 3
    assert {t.number: t.params for t in first}.items() <= {t.number: t.params for t in final}.items()
    best = json.loads((tmp_path / "best.json").read_text())
    assert best["planner"] == "ppo" and set(best["settings"]) >= {"learning_rate", "clip_range"}


def test_tune_rejects_unknown_planner(capsys):
    from bench.cli import main

    assert main(["tune", "--planner", "greedy", "--storage", "/tmp/x.log"]) == 2
    assert "no search space" in capsys.readouterr().err


@pytest.mark.parametrize("planner", ["a2c", "pg", "recurrent_ppo"])
def test_every_learner_has_a_search_space_that_trains(planner, tmp_path):
    """One tiny trial per space: every sampled setting is one the planner accepts."""
    from bench.tune import run_tune, space

    study = run_tune(planner, 1, tmp_path / "s.log", timesteps=96, episodes=1, fixed={"threads": 1})
    assert set(study.best_trial.params) == set(space(planner)) and 0 <= study.best_value <= 1
