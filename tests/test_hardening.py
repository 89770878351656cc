"""Hardening: every probe of the attack/careless-user pass, through the CLI.

Each probe must end in exactly one ``uavbench: error: ...`` line on stderr and exit code 2 (never a
traceback, a hang or a silent wrong answer); the behaviours that have a right answer instead (a bad record
skipped and reported, an edited map rerun, ``--set deterministic=true`` winning over a model, train.json
keeping every leg, one run per folder) are checked for it. Probes run in-process (``bench.cli.main``), a few
in a subprocess; the fuzz tests feed seeded random bytes to the map loader and the experiment parser.
A new command or setting is checked here the day it is added: add its probe to ``PROBES``.
"""

from __future__ import annotations

import json
import math
import os
import random
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from bench.cli import main
from bench.experiment import ExperimentError, load_experiment, parse_experiment
from envs.maps import MAX_SIDE, MIN_SIDE, GridMap, MapError, load_map, parse_map

REPO = Path(__file__).resolve().parents[1]
LONG = "x" * 300


# ---- files the probes point at --------------------------------------------------------------------------
def _toml(body: str) -> str:
    return 'name = "probe"\ntest_maps = ["E1"]\nepisodes = 1\n' + body


TOMLS = {
    "ga_population_big": _toml('[planners.ga]\nsettings = { population = "big" }\n'),
    "ga_population_huge": _toml("[planners.ga]\nsettings = { population = 100000000 }\n"),
    "ga_cx_prob_nan": _toml("[planners.ga]\nsettings = { cx_prob = nan }\n"),
    "ga_greedy_seed_yes": _toml('[planners.ga]\nsettings = { greedy_seed = "yes" }\n'),
    "ga_generations_2_63": _toml("[planners.ga]\nbudgets = [9223372036854775807]\n"),
    "ppo_n_steps_zero": _toml("[planners.ppo]\nsettings = { n_steps = 0 }\n"),
    "ppo_n_copies_wrong_type": _toml('[planners.ppo]\nsettings = { n_copies = "8" }\n'),
    "moead_partitions_huge": _toml("[planners.moead]\nsettings = { n_partitions = 100000 }\n"),
    "seeds_empty": _toml("seeds = []\n[planners.greedy]\n"),
    "budgets_empty": _toml("[planners.ga]\nbudgets = []\n"),
    "test_maps_twice": 'name = "probe"\ntest_maps = ["E1", "E1"]\n[planners.greedy]\n',
    "uavs_twice": _toml("uavs = [3, 3]\n[planners.greedy]\n"),
    "i_max_nan": _toml("[env]\ni_max = nan\n[planners.greedy]\n"),
    "i_max_inf": _toml("[env]\ni_max = inf\n[planners.greedy]\n"),
    "i_max_1e12": _toml("[env]\ni_max = 1e12\n[planners.greedy]\n"),
    "reward_terminal_nan": _toml("[env.reward]\nterminal = nan\n[planners.greedy]\n"),
    "energy_move_inf": _toml("[env.energy]\nmove = inf\n[planners.greedy]\n"),
    "footprint_float": _toml("[env]\nfootprint = [2.5, 1]\n[planners.greedy]\n"),
    "env_reward_string": _toml('[env]\nreward = "T1"\n[planners.greedy]\n'),
    "dev_zero_test_map": 'name = "probe"\ntest_maps = ["/dev/zero"]\n[planners.greedy]\n',
    "name_300_chars": f'name = "{"n" * 300}"\ntest_maps = ["E1"]\n[planners.greedy]\n',
    "name_with_slash": 'name = "../x"\ntest_maps = ["E1"]\n[planners.greedy]\n',
    "cells_too_many": 'name = "probe"\ntest_maps = ["E1", "E2", "E3"]\nseeds = ['
                      + ", ".join(map(str, range(100_000))) + ']\n[planners.greedy]\n',
    "needs_yes": 'name = "probe"\ntest_maps = ["E1"]\nseeds = [' + ", ".join(map(str, range(6000)))
                 + ']\n[planners.greedy]\n',
    "binary": "\udcff",  # written as a lone 0xff byte below
    "not_toml": "name = = =\n",
}


@pytest.fixture(scope="module")
def d(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("probes")
    os.mkfifo(root / "fifo")
    (root / "adir").mkdir()
    (root / "gifdir.gif").mkdir()
    (root / "afile").write_text("not a folder\n")
    (root / "garbage.db").write_text("not an SQLite file\n")
    (root / "garbage.log").write_bytes(b"\x00\xffnot a journal\n{]\n")
    for name, body in TOMLS.items():
        path = root / f"{name}.toml"
        path.write_bytes(b"\xff" if name == "binary" else body.encode())
    return root


# (id, argv) with {d} the probe folder; every one must print one error line and exit 2
PROBES: list[tuple[str, list[str]]] = [
    # part 2: settings with a type and a range, checked before any work
    ("train-n_copies-0", ["train", "--planner", "ppo", "--set", "n_copies=0", "--out", "{d}/t"]),
    ("train-n_copies-1e8", ["train", "--planner", "ppo", "--set", "n_copies=100000000", "--out", "{d}/t"]),
    ("train-learning_rate-word", ["train", "--planner", "ppo", "--set", "learning_rate=fast", "--out", "{d}/t"]),
    ("train-n_steps-word", ["train", "--planner", "ppo", "--set", "n_steps=abc", "--out", "{d}/t"]),
    ("train-n_steps-0", ["train", "--planner", "ppo", "--set", "n_steps=0", "--out", "{d}/t"]),
    ("train-rollout-too-big", ["train", "--planner", "ppo", "--set", "n_copies=4096", "--set", "n_steps=4096",
                               "--out", "{d}/t"]),
    ("train-batch_size-1", ["train", "--planner", "ppo", "--set", "batch_size=1", "--out", "{d}/t"]),
    ("evaluate-ga-population-1e8", ["evaluate", "--planner", "ga", "--set", "population=100000000"]),
    ("evaluate-moead-partitions-1e5", ["evaluate", "--planner", "moead", "--set", "n_partitions=100000"]),
    ("evaluate-moead-hv_ref-number", ["evaluate", "--planner", "moead", "--set", "hv_ref=5"]),
    ("evaluate-set-twice", ["evaluate", "--planner", "ga", "--set", "population=8", "--set", "population=9"]),
    ("train-threads-0", ["train", "--planner", "ppo", "--threads", "0", "--out", "{d}/t"]),
    ("train-threads--1", ["train", "--planner", "ppo", "--threads", "-1", "--out", "{d}/t"]),
    ("run-threads-0", ["run", "quick", "--threads", "0", "--out", "{d}/r"]),
    ("bench-rl-threads-0", ["bench", "rl", "latency", "--threads", "0"]),
    ("train-timesteps-huge", ["train", "--planner", "ppo", "--timesteps", "100000000000", "--out", "{d}/t"]),
    ("run-toml-population-big", ["run", "{d}/ga_population_big.toml", "--out", "{d}/r"]),
    ("run-toml-population-huge", ["run", "{d}/ga_population_huge.toml", "--out", "{d}/r"]),
    ("run-toml-n_steps-0", ["run", "{d}/ppo_n_steps_zero.toml", "--out", "{d}/r"]),
    ("run-toml-n_copies-string", ["run", "{d}/ppo_n_copies_wrong_type.toml", "--out", "{d}/r"]),
    ("run-toml-partitions-huge", ["run", "{d}/moead_partitions_huge.toml", "--out", "{d}/r"]),
    # part 2: files that are not what they seem
    ("map-dev-zero", ["maps", "validate", "/dev/zero"]),
    ("map-dev-urandom", ["maps", "validate", "/dev/urandom"]),
    ("map-fifo", ["maps", "validate", "{d}/fifo"]),
    ("map-directory", ["maps", "show", "{d}/adir"]),
    ("evaluate-map-dev-zero", ["evaluate", "--planner", "greedy", "--map", "/dev/zero"]),
    ("evaluate-map-fifo", ["evaluate", "--planner", "greedy", "--map", "{d}/fifo"]),
    ("run-toml-dev-zero-map", ["run", "{d}/dev_zero_test_map.toml", "--out", "{d}/r"]),
    ("run-experiment-dev-zero", ["run", "/dev/zero", "--out", "{d}/r"]),
    ("run-experiment-fifo", ["run", "{d}/fifo", "--out", "{d}/r"]),
    ("run-experiment-directory", ["run", "{d}/adir", "--out", "{d}/r"]),
    ("run-experiment-binary", ["run", "{d}/binary.toml", "--out", "{d}/r"]),
    ("run-experiment-not-toml", ["run", "{d}/not_toml.toml", "--out", "{d}/r"]),
    ("tune-storage-directory", ["tune", "--storage", "{d}/adir", "--trials", "1"]),
    ("tune-storage-fifo", ["tune", "--storage", "{d}/fifo", "--trials", "1"]),
    ("tune-storage-not-sqlite", ["tune", "--storage", "{d}/garbage.db", "--trials", "1", "--timesteps", "64"]),
    ("tune-storage-not-a-journal", ["tune", "--storage", "{d}/garbage.log", "--trials", "1", "--timesteps", "64"]),
    ("model-dev-zero", ["evaluate", "--planner", "ppo", "--model", "/dev/zero"]),
    ("bench-env-reference-fifo", ["bench", "env", "--reference", "{d}/fifo", "--copies", "1", "--seconds", "0.01"]),
    # part 2: output folders
    ("train-out-file", ["train", "--planner", "ppo", "--out", "{d}/afile"]),
    ("run-out-file", ["run", "quick", "--out", "{d}/afile"]),
    ("report-out-file", ["report", "quick", "--out", "{d}/afile"]),
    ("render-out-under-file", ["render", "--planner", "greedy", "--out", "{d}/afile/x.gif"]),
    ("render-out-directory", ["render", "--planner", "greedy", "--out", "{d}/gifdir.gif"]),
    ("genmap-out-directory", ["genmap", "--size", "8", "--seed", "1", "--out", "{d}/adir"]),
    ("genmap-out-under-file", ["genmap", "--size", "8", "--seed", "1", "--out", "{d}/afile/x.txt"]),
    ("train-out-name-too-long", ["train", "--planner", "ppo", "--out", "{d}/" + LONG]),
    ("run-out-name-too-long", ["run", "quick", "--out", "{d}/" + LONG]),
    ("render-out-name-too-long", ["render", "--planner", "greedy", "--out", "{d}/" + LONG + ".gif"]),
    ("genmap-out-name-too-long", ["genmap", "--size", "8", "--seed", "1", "--out", "{d}/" + LONG + ".txt"]),
    ("run-name-300-chars", ["run", "{d}/name_300_chars.toml", "--out", "{d}/r"]),
    ("run-name-with-slash", ["run", "{d}/name_with_slash.toml", "--out", "{d}/r"]),
    ("bench-rl-out-directory", ["bench", "rl", "latency", "--out", "{d}/adir", "--calls", "1"]),
    # part 2: counts and sizes before work
    ("bench-env-copies-0", ["bench", "env", "--copies", "0"]),
    ("bench-rl-calls-0", ["bench", "rl", "latency", "--calls", "0"]),
    ("bench-rl-rounds-0", ["bench", "rl", "latency", "--rounds", "0"]),
    ("run-cells-too-many", ["run", "{d}/cells_too_many.toml", "--out", "{d}/r"]),
    ("run-ga-2-63-generations", ["run", "{d}/ga_generations_2_63.toml", "--out", "{d}/r"]),
    ("run-large-without-yes", ["run", "{d}/needs_yes.toml", "--out", "{d}/r"]),
    ("evaluate-episodes-huge", ["evaluate", "--planner", "greedy", "--episodes", "100000000"]),
    # part 3: values in experiment files, checked as --set values are, before any cell runs
    ("run-cx_prob-nan", ["run", "{d}/ga_cx_prob_nan.toml", "--out", "{d}/r"]),
    ("run-greedy_seed-yes", ["run", "{d}/ga_greedy_seed_yes.toml", "--out", "{d}/r"]),
    ("run-seeds-empty", ["run", "{d}/seeds_empty.toml", "--out", "{d}/r"]),
    ("run-budgets-empty", ["run", "{d}/budgets_empty.toml", "--out", "{d}/r"]),
    ("run-test_maps-twice", ["run", "{d}/test_maps_twice.toml", "--out", "{d}/r"]),
    ("run-uavs-twice", ["run", "{d}/uavs_twice.toml", "--out", "{d}/r"]),
    # part 3: NaN and infinity
    ("run-i_max-nan", ["run", "{d}/i_max_nan.toml", "--out", "{d}/r"]),
    ("run-i_max-inf", ["run", "{d}/i_max_inf.toml", "--out", "{d}/r"]),
    ("run-i_max-1e12", ["run", "{d}/i_max_1e12.toml", "--out", "{d}/r"]),
    ("run-reward-terminal-nan", ["run", "{d}/reward_terminal_nan.toml", "--out", "{d}/r"]),
    ("run-energy-move-inf", ["run", "{d}/energy_move_inf.toml", "--out", "{d}/r"]),
    ("run-footprint-float", ["run", "{d}/footprint_float.toml", "--out", "{d}/r"]),
    ("run-env-reward-string", ["run", "{d}/env_reward_string.toml", "--out", "{d}/r"]),
    ("evaluate-set-w_coverage-NaN", ["evaluate", "--planner", "ga", "--set", "w_coverage=NaN"]),
    ("evaluate-set-cx_prob-Infinity", ["evaluate", "--planner", "ga", "--set", "cx_prob=Infinity"]),
    ("bench-rl-settings-NaN", ["bench", "rl", "throughput", "--settings", '{"n_steps": NaN}']),
    # part 3: options that would do nothing
    ("evaluate-i-max-0", ["evaluate", "--planner", "greedy", "--i-max", "0"]),
    ("train-max-minutes--1", ["train", "--planner", "ppo", "--max-minutes", "-1", "--out", "{d}/t"]),
    ("train-max-minutes-0", ["train", "--planner", "ppo", "--max-minutes", "0", "--out", "{d}/t"]),
    ("train-checkpoint-every--1", ["train", "--planner", "ppo", "--checkpoint-every", "-1", "--out", "{d}/t"]),
    ("bench-env-seconds--1", ["bench", "env", "--seconds", "-1"]),
    ("bench-env-seconds-nan", ["bench", "env", "--seconds", "nan"]),
    ("evaluate-seed--1", ["evaluate", "--planner", "greedy", "--seed", "-1"]),
    ("evaluate-footprint-0", ["evaluate", "--planner", "greedy", "--footprint", "0", "1"]),
    ("render-cell-0", ["render", "--planner", "greedy", "--out", "{d}/x.png", "--cell", "0"]),
    # part 3: argparse's errors as one line
    ("argparse-no-command", []),
    ("argparse-unknown-command", ["nope"]),
    ("argparse-missing-planner", ["evaluate"]),
    ("argparse-bad-int", ["evaluate", "--planner", "greedy", "--uavs", "x"]),
    ("argparse-bad-choice", ["evaluate", "--planner", "greedy", "--actions", "6"]),
    ("argparse-unknown-option", ["maps", "list", "--frobnicate"]),
]


def _argv(argv: list[str], d: Path) -> list[str]:
    return [a.replace("{d}", str(d)) for a in argv]


def _one_error_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    lines = [x for x in err.splitlines() if x.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("uavbench: error: "), lines[0]
    assert "Traceback" not in err
    return lines[0]


@pytest.mark.parametrize("argv", [p[1] for p in PROBES], ids=[p[0] for p in PROBES])
def test_probe_gives_one_line_and_exit_2(argv: list[str], d: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(_argv(argv, d)) == 2
    _one_error_line(capsys)
    assert not (d / "t").exists() and not (d / "r" / "runs" / "probe" / "records").exists()  # refused before work


@pytest.mark.parametrize("argv", [
    ["maps", "validate", "{d}/fifo"],                          # would hang on open()
    ["run", "{d}/ga_population_big.toml", "--out", "{d}/r"],
    ["evaluate", "--planner", "greedy", "--uavs", "x"],        # argparse, in the console script itself
], ids=["fifo", "toml-value", "argparse"])
def test_probe_in_a_subprocess(argv: list[str], d: Path) -> None:
    out = subprocess.run([sys.executable, "-m", "bench", *_argv(argv, d)], capture_output=True, text=True,
                         timeout=120, cwd=REPO)
    lines = [x for x in out.stderr.splitlines() if x.strip()]
    assert out.returncode == 2 and len(lines) == 1 and lines[0].startswith("uavbench: error: "), out.stderr


def test_large_experiment_runs_with_yes(d: Path, capsys: pytest.CaptureFixture[str], monkeypatch) -> None:
    import bench.run

    seen = {}

    def fake_run(exp: Any, **kw: Any) -> Any:
        seen["cells"] = exp.n_cells()
        return bench.run.RunSummary(0, 0, 0, [], Path(), 0.0)

    monkeypatch.setattr(bench.run, "run_experiment", fake_run)
    assert main(["run", str(d / "needs_yes.toml"), "--out", str(d / "yes"), "--yes"]) == 0
    assert seen["cells"] == 6000


# ---- records: a bad one is reported by path and skipped, never counted ------------------------------------
def _good_record(seed: int) -> dict[str, Any]:
    return {"id": f"greedy-E1-{seed}", "status": "ok", "config_hash": f"h{seed}", "experiment": "recs",
            "cell": {"planner": "greedy", "label": "Greedy (BFS)", "learns": False, "offline": False,
                     "recurrent": False, "train_map": None, "test_map": "E1", "uavs": 3, "actions": 4,
                     "reward": "shaped", "seed": seed, "budget": None, "episodes": 1, "settings": {},
                     "budget_unit": "planner units"},
            "metrics": {"coverage": 1.0, "full_coverage_rate": 1.0, "steps": 50.0, "makespan_ratio": 1.2,
                        "collisions_obstacle": 0.0, "collisions_uav": 0.0, "nfz_entries": 0.0, "revisits": 3.0,
                        "turns": 9.0, "energy": 150.0, "episode_return": 10.0, "decision_ms": 1.0, "plan_s": 0.0,
                        "fit_s": 0.0},
            "manifest": {"machine": {"cpu": "Test CPU", "cores": 2}, "packages": {"torch": "2.13.0"},
                         "git": {"commit": "abc", "dirty": False}, "started": "", "finished": ""}}


BAD_RECORDS = {
    "list": [1, 2, 3],
    "no_config_hash": {k: v for k, v in _good_record(9).items() if k != "config_hash"},
    "no_cell": {k: v for k, v in _good_record(9).items() if k != "cell"},
    "cell_is_list": {**_good_record(9), "cell": []},
    "metric_string": {**_good_record(9), "metrics": {"coverage": "high"}},
}


@pytest.mark.parametrize("bad", list(BAD_RECORDS), ids=list(BAD_RECORDS))
def test_bad_record_is_reported_and_not_counted(bad: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    from bench.results.store import load_records

    rec_dir = tmp_path / "runs" / "recs" / "records"
    rec_dir.mkdir(parents=True)
    for s in range(3):
        (rec_dir / f"good{s}.json").write_text(json.dumps(_good_record(s)))
    (rec_dir / "bad.json").write_text(json.dumps(BAD_RECORDS[bad]))
    recs = load_records(rec_dir)
    err = capsys.readouterr().err.splitlines()
    assert len(recs) == 3 and len(err) == 1 and str(rec_dir / "bad.json") in err[0] and "skipped" in err[0]
    assert main(["report", "recs", "--out", str(tmp_path)]) == 0  # the report counts the three good ones
    csv = (tmp_path / "tables" / "runs.csv").read_text().splitlines()
    assert len(csv) == 1 + 3


def test_bare_nan_record_and_fifo_record_are_skipped(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    from bench.results.store import load_records

    (tmp_path / "nan.json").write_text(json.dumps(_good_record(0)).replace("150.0", "NaN"))
    os.mkfifo(tmp_path / "fifo.json")
    (tmp_path / "ok.json").write_text(json.dumps(_good_record(1)))
    assert [r.id for r in load_records(tmp_path)] == ["greedy-E1-1"]
    assert capsys.readouterr().err.count("skipped") == 2


def test_report_with_only_bad_records_is_one_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    rec_dir = tmp_path / "runs" / "recs" / "records"
    rec_dir.mkdir(parents=True)
    (rec_dir / "bad.json").write_text("[]")
    assert main(["report", "recs", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2 and "warning" in err[0] and err[1].startswith("uavbench: error: ")


def _strict(text: str) -> Any:
    def refuse(c: str) -> Any:
        raise AssertionError(f"bare {c} in JSON output")

    return json.loads(text, parse_constant=refuse)


def test_json_output_and_records_are_strict(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    from bench.results.record import Record
    from bench.results.store import write_record
    from planners.atomic import dumps

    assert dumps({"a": math.nan, "b": [math.inf, 1.0], "c": np.float64("nan"), "d": np.array([np.inf, 2.0])}) == \
        '{"a": null, "b": [null, 1.0], "c": null, "d": [null, 2.0]}'
    rec = {**_good_record(0), "info": {"x": math.nan}}
    _strict(write_record(tmp_path, Record.from_json(rec)).read_text())
    assert main(["evaluate", "--planner", "greedy", "--episodes", "1", "--json"]) == 0
    _strict(capsys.readouterr().out)


# ---- part 3: right answers ----------------------------------------------------------------------------------
def _run(exp: Path, out: Path) -> Any:
    from bench.run import run_experiment

    return run_experiment(load_experiment(exp), out=out, stream=open(os.devnull, "w"))


def test_editing_a_map_reruns_its_cells(tmp_path: Path):
    m = tmp_path / "m.txt"
    m.write_text("S....\n.....\n.....\n....S\n")
    exp = tmp_path / "e.toml"
    exp.write_text(f'name = "edit"\ntest_maps = ["{m}"]\nuavs = [2]\nepisodes = 1\n[planners.greedy]\n')
    assert _run(exp, tmp_path).ran == 1
    assert _run(exp, tmp_path).ran == 0  # unchanged: nothing to do
    m.write_text("S..#.\n..##.\n.....\n....S\n")  # same path, other content
    assert _run(exp, tmp_path).ran == 1
    from bench.results.store import load_records

    recs = load_records(tmp_path / "runs" / "edit" / "records")
    assert len({r.cell.extra["test_map_sha"] for r in recs}) == 2


def test_model_cache_key_follows_the_train_map_content(tmp_path: Path):
    from bench.experiment import Cell

    m = tmp_path / "train.txt"
    m.write_text("S....\n.....\n.....\n....S\n")
    c = Cell("ppo", str(m), "E1", 2, 4, "shaped", 0, 64, 1)
    before = c.train_hash
    m.write_text("S..#.\n.....\n.....\n....S\n")
    assert c.train_hash != before
    assert Cell("ppo", str(m), "E2", 2, 4, "shaped", 0, 64, 1).train_hash == c.train_hash  # test map: not in it


def test_second_run_on_one_folder_refuses(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    from bench.results.store import run_lock

    with run_lock(tmp_path / "runs" / "quick"):  # as a first `uavbench run quick --out tmp_path` does
        assert main(["run", "quick", "--out", str(tmp_path)]) == 2
        line = _one_error_line(capsys)
        assert "another uavbench run" in line and str(os.getpid()) in line
    assert not (tmp_path / "runs" / "quick" / "records").exists()


def test_lock_is_held_across_processes(tmp_path: Path):
    code = ("import sys, time; from pathlib import Path; from bench.results.store import run_lock\n"
            "with run_lock(Path(sys.argv[1])):\n    print('locked', flush=True); time.sleep(30)\n")
    holder = subprocess.Popen([sys.executable, "-c", code, str(tmp_path)], stdout=subprocess.PIPE, text=True,
                              cwd=REPO)
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "locked"
        from bench.results.store import RunLocked, run_lock

        with pytest.raises(RunLocked, match=f"pid {holder.pid}"), run_lock(tmp_path):
            pass
    finally:
        holder.kill()
        holder.wait()
    with run_lock(tmp_path):  # released when the holder died
        pass


def test_set_deterministic_overrides_the_stored_model_setting(capsys: pytest.CaptureFixture[str]):
    import argparse

    from bench.cli import build_parser
    from bench.cli import build_planner as _build_planner
    from planners.rl.persistence import read_meta

    model = REPO / "results" / "models" / "ppo_E1_3uav.zip"
    if not model.exists():
        pytest.skip("no shipped ppo model")
    stored = read_meta(model)["params"]["deterministic"]
    want = not stored
    args: argparse.Namespace = build_parser().parse_args(
        ["evaluate", "--planner", "ppo", "--model", str(model), "--set", f"deterministic={json.dumps(want)}",
         "--set", "inference=torch"])
    p = _build_planner(args)
    assert p.settings.deterministic is want and p.settings.inference == "torch"
    args = build_parser().parse_args(["evaluate", "--planner", "ppo", "--model", str(model)])
    assert _build_planner(args).settings.deterministic is stored  # not given: the model's


def test_train_json_keeps_every_resume_leg(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    out = tmp_path / "ppo"
    base = ["train", "--planner", "ppo", "--map", "E1", "--uavs", "2", "--out", str(out), "--no-progress",
            "--set", "n_copies=2", "--set", "n_steps=16", "--set", "batch_size=32", "--set", "n_epochs=1"]
    assert main([*base, "--timesteps", "64"]) == 0
    assert main([*base, "--timesteps", "128", "--resume"]) == 0
    assert main([*base, "--timesteps", "192", "--resume"]) == 0
    rec = _strict((out / "train.json").read_text())
    assert [leg["start_timesteps"] for leg in rec["legs"]] == [0, 64, 128]
    assert rec["num_timesteps"] == rec["legs"][-1]["num_timesteps"] >= 192
    assert not list(out.glob(".*tmp"))  # written atomically


def test_settings_ranges_hold_for_every_planner_default():
    from envs.config import EnvConfig
    from planners import PLANNERS
    from planners.settings import defaults_of

    for name in PLANNERS:
        PLANNERS[name].check_settings(defaults_of(PLANNERS[name].Settings))  # the defaults are in range
        PLANNERS[name](EnvConfig(map="E1", n_uavs=3))


# ---- part 4: the PettingZoo env as clients drive it ---------------------------------------------------------
def test_pettingzoo_state_test_passes():
    from pettingzoo.test.state_test import state_test
    from pettingzoo.utils.conversions import parallel_to_aec

    from envs import parallel_env

    for kw in ({}, {"obs_dtype": "float32", "channels_last": True}):
        state_test(parallel_to_aec(parallel_env(map="E2", n_uavs=3, **kw)), parallel_env(map="E2", n_uavs=3, **kw))


def test_pettingzoo_flat_infos_from_reset_and_opt_in_layout():
    from pettingzoo.test import parallel_api_test

    from envs import parallel_env

    env = parallel_env(map="E1", n_uavs=3, i_max=5)
    obs, infos = env.reset(seed=0)
    from envs.pz import METRIC_KEYS

    keys = {"coverage": float, "collisions": int, "nfz_entries": int, **{f"metric_{k}": float for k in METRIC_KEYS}}
    assert obs["uav_0"].dtype == np.uint8 and obs["uav_0"].shape == (4, 12, 12)  # defaults unchanged
    for t in range(6):
        assert all({k: type(v) for k, v in i.items()} == keys for i in infos.values())
        assert all(v == 0.0 for k, v in infos["uav_2"].items() if k.startswith("metric_")) == (t < 5)
        if t < 5:
            obs, _, _, _, infos = env.step({a: 1 for a in env.agents})
    assert infos["uav_0"]["metric_steps"] == 5.0 and infos["uav_0"]["coverage"] == infos["uav_0"]["metric_coverage"]
    env = parallel_env(map="E1", n_uavs=3, view="ego", obs_dtype="float32", channels_last=True)
    obs, _ = env.reset(seed=0)
    assert obs["uav_1"].dtype == np.float32 and obs["uav_1"].shape == (15, 15, 4)
    assert env.state().shape == env.state_space.shape == (12, 12, 4)
    parallel_api_test(env, num_cycles=50)
    with pytest.raises(ValueError, match="obs_dtype"):
        parallel_env(map="E1", obs_dtype="float16")


def test_torchrl_receives_per_step_coverage():
    # torchrl and supersuit are in the dev extra (`make venv`), so these two run wherever the tests do
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper
    from torchrl.envs.utils import check_env_specs

    from envs import parallel_env

    # docs/env.md's lines
    env = PettingZooWrapper(parallel_env(map="E1", n_uavs=3, i_max=20, obs_dtype="float32"),
                            categorical_actions=True, return_state=True)
    check_env_specs(env)
    td = env.rollout(25, break_when_any_done=False)
    cov = td["next", "uav", "info", "coverage"]
    assert cov.shape[:2] == (25, 3) and float(cov.max()) > float(cov[0].min())


def test_supersuit_sb3_trains_with_the_seeding_workaround():
    import supersuit as ss
    from stable_baselines3 import PPO

    from envs import parallel_env

    # docs/env.md's lines: seed the PettingZoo env before wrapping (SuperSuit's vec env has no seed())
    env = parallel_env(map="E1", n_uavs=3, i_max=30, obs_dtype="float32")
    env.reset(seed=0)
    venv = ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(env), 1, num_cpus=0, base_class="stable_baselines3")
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=48, n_epochs=1, device="cpu")
    model.learn(96)
    assert model.num_timesteps >= 96


# ---- part 5: fuzz the map loader and the experiment parser ----------------------------------------------------
def _check_valid_map(gm: GridMap) -> None:
    h, w = gm.shape
    assert MIN_SIDE <= h <= MAX_SIDE and MIN_SIDE <= w <= MAX_SIDE and gm.n_coverable > 0
    assert parse_map(gm.to_text()).to_text() == gm.to_text()


def _fuzz_map_bytes(rng: random.Random) -> bytes:
    kind = rng.randrange(4)
    if kind == 0:  # raw random bytes
        return bytes(rng.randrange(256) for _ in range(rng.randrange(0, 400)))
    if kind == 1:  # a valid map with a few bytes flipped
        gm = load_map(rng.choice(["E1", "E2", "E3"]))
        data = bytearray(gm.to_text().encode())
        for _ in range(rng.randrange(1, 6)):
            data[rng.randrange(len(data))] = rng.randrange(256)
        return bytes(data)
    # grids of the map alphabet (mostly well-formed, some ragged or too small/large)
    h, w = rng.randrange(1, 70), rng.randrange(1, 70)
    alphabet = ".#NS" if kind == 2 else ".#NSx \t\r\ufeff"
    rows = ["".join(rng.choice(alphabet) for _ in range(w if rng.random() < 0.9 else rng.randrange(1, 70)))
            for _ in range(h)]
    return ("\n".join(rows) + rng.choice(["", "\n", "\n\n", "\r\n"])).encode("utf-8", "replace")


def test_fuzz_map_loader(tmp_path: Path):
    rng = random.Random(1616)
    n_valid = 0
    for i in range(400):
        data = _fuzz_map_bytes(rng)
        try:
            gm = parse_map(data, source=f"fuzz{i}")
        except MapError as exc:
            assert str(exc).startswith(f"fuzz{i}") and "\n" not in str(exc)
        else:
            _check_valid_map(gm)
            n_valid += 1
        if i % 20 == 0:  # the same through a file
            p = tmp_path / f"f{i}.txt"
            p.write_bytes(data)
            try:
                _check_valid_map(load_map(str(p)))
            except MapError as exc:
                assert str(exc).startswith(str(p))
    assert n_valid > 0  # the fuzz reaches valid maps too, not only refusals


_KEYS = ["name", "description", "episodes", "train_maps", "test_maps", "uavs", "actions", "rewards", "seeds",
         "skip_unregistered", "env", "planners", "bogus"]
_ENV_KEYS = ["i_max", "footprint", "view", "ego_radius", "starts", "reward", "energy", "map", "frontier"]
_PLANNER_NAMES = ["greedy", "random", "ga", "moead", "ppo", "boustrophedon", "nope"]


def _fuzz_value(rng: random.Random, depth: int = 0) -> Any:
    pick = rng.randrange(12 if depth < 2 else 9)
    return [lambda: rng.randrange(-3, 10), lambda: rng.choice([0, 1, 2**63 - 1, -2**63, 10**9]),
            lambda: rng.choice([math.nan, math.inf, -math.inf, 0.5, 2.5, 1e12]), lambda: rng.choice([True, False]),
            lambda: rng.choice(["", "E1", "E2", "T1", "shaped", "ego", "full", "random", "/dev/zero", "x" * 300,
                                "maze:12:12:1", "../x", "big"]),
            lambda: None, lambda: rng.choice(["E1", "E3"]), lambda: rng.randrange(1, 9), lambda: [],
            lambda: [_fuzz_value(rng, depth + 1) for _ in range(rng.randrange(0, 4))],
            lambda: {rng.choice(_ENV_KEYS + ["kind", "move", "terminal"]): _fuzz_value(rng, depth + 1)
                     for _ in range(rng.randrange(0, 3))},
            lambda: {"settings": {rng.choice(["population", "n_steps", "n_copies", "cx_prob", "hv_ref",
                                              "learning_rate", "greedy_seed"]): _fuzz_value(rng, depth + 1)}},
            ][pick]()


def _fuzz_experiment(rng: random.Random) -> dict[str, Any]:
    doc: dict[str, Any] = {"name": "fuzz", "test_maps": ["E1"], "episodes": 1,
                           "planners": {rng.choice(_PLANNER_NAMES[:3]): {}}}
    for _ in range(rng.randrange(1, 5)):
        key = rng.choice(_KEYS)
        if key == "planners":
            doc["planners"] = {rng.choice(_PLANNER_NAMES): rng.choice([{}, _fuzz_value(rng, 1),
                                                                       {"budgets": _fuzz_value(rng, 1)},
                                                                       {"settings": _fuzz_value(rng, 1)}])}
        elif key == "env":
            doc["env"] = {rng.choice(_ENV_KEYS): _fuzz_value(rng, 1)}
        else:
            doc[key] = _fuzz_value(rng)
    if rng.random() < 0.2:
        del doc[rng.choice(list(doc))]
    return doc


def test_fuzz_experiment_parser(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    rng = random.Random(16)
    accepted = 0
    for _ in range(300):
        doc = _fuzz_experiment(rng)
        try:
            exp = parse_experiment(doc, source="fuzz.toml")
        except ExperimentError as exc:
            assert str(exc).startswith("fuzz.toml") and "\n" not in str(exc).strip(), str(exc)
        else:
            accepted += 1
            assert exp.n_cells() == len(exp.cells()) >= 1
    assert accepted > 0
    # random bytes as a file: a refusal naming the file, never another exception
    for i in range(60):
        p = tmp_path / f"e{i}.toml"
        p.write_bytes(bytes(rng.randrange(256) for _ in range(rng.randrange(0, 200))) if i % 2 else
                      tomllib_text(rng))
        try:
            load_experiment(p)
        except ExperimentError as exc:
            assert str(exc).startswith(str(p))
    capsys.readouterr()


def tomllib_text(rng: random.Random) -> bytes:
    """A small TOML-looking text with random damage (valid TOML some of the time)."""
    lines = ['name = "fz"', 'test_maps = ["E1"]', "episodes = 1", "[planners.greedy]", "[env]", "i_max = nan",
             "seeds = [0, 0]", "uavs = [70]", "[planners.ga]", 'settings = { population = "big" }', "= =", "[["]
    return "\n".join(rng.sample(lines, rng.randrange(1, len(lines)))).encode()
