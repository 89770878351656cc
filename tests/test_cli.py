"""The CLI as a user types it: evaluate (--json, same seed same output), render, maps, bench env."""

import json
import subprocess
import sys

import pytest

from bench.cli import main

KEYS = {"coverage", "full_coverage_rate", "steps", "makespan_ratio", "collisions_obstacle", "collisions_uav",
        "nfz_entries", "revisits", "turns", "energy", "decision_ms", "plan_s"}


def run_json(capsys, argv):
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_evaluate_json_keys_and_same_seed(capsys):
    argv = ["evaluate", "--planner", "greedy", "--map", "E2", "--uavs", "4", "--episodes", "2", "--seed", "3",
            "--json"]
    a, b = run_json(capsys, argv), run_json(capsys, argv)
    assert KEYS <= set(a)
    assert a["coverage"] == 1.0 and a["collisions_uav"] == 0 and a["plan_s"] == 0
    for k in KEYS - {"decision_ms"}:
        assert a[k] == b[k]


def test_evaluate_map_file_and_actions(tmp_path, capsys):
    p = tmp_path / "mine.txt"
    p.write_text("S.....\n.##...\n....N.\n......\n")
    out = run_json(capsys, ["evaluate", "--planner", "greedy", "--map", str(p), "--uavs", "1", "--actions", "8",
                            "--episodes", "1", "--json"])
    assert out["coverage"] == 1.0


@pytest.mark.parametrize("argv,msg", [
    (["evaluate", "--planner", "nope"], "unknown planner 'nope'"),
    (["evaluate", "--planner", "greedy", "--map", "E1", "--uavs", "9"], "8 start cell(s) but 9 UAVs"),
    (["evaluate", "--planner", "greedy", "--episodes", "0"], "episodes must be >= 1"),
    (["evaluate", "--planner", "greedy", "--set", "speed=3"], "unknown setting(s) speed"),
    (["train", "--planner", "ppo", "--set", "frontier=maybe", "--out", "/tmp/uavbench-never"],
     "frontier must be true or false"),
    (["render", "--planner", "greedy", "--out", "x.jpg"], "must end in .gif or .png"),
    (["maps", "show", "no/such/map.txt"], "no such map file"),
])
def test_user_errors_exit_2_with_one_line(capsys, argv, msg):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and msg in err[0]


@pytest.mark.parametrize("suffix", ["gif", "png"])
def test_render(tmp_path, capsys, suffix):
    out = tmp_path / f"roll.{suffix}"
    assert main(["render", "--planner", "greedy", "--map", "E3", "--out", str(out), "--cell", "8"]) == 0
    data = out.read_bytes()
    assert data[:3] == b"GIF" if suffix == "gif" else data[:4] == b"\x89PNG"
    assert not list(tmp_path.glob(".*"))  # no temporary file left behind


def test_maps_commands(capsys):
    assert main(["maps", "list"]) == 0
    assert "E3\t12x12" in capsys.readouterr().out
    assert main(["maps", "validate", "E1", "E2", "E3"]) == 0
    assert capsys.readouterr().out.count("OK ") == 3
    assert main(["maps", "show", "E3"]) == 0
    assert "SSSSSSSS.#.." in capsys.readouterr().out


def test_bench_env_runs_and_reports_reference_ratio(capsys):
    out = run_json(capsys, ["bench", "env", "--copies", "4", "--uavs", "3", "--seconds", "0.05", "--json"])
    row = out["rows"][0]
    assert row["sim"] > 0 and row["vecenv"] > 0 and out["machine"]["cores"]
    if "reference" in row:
        assert row["ratio_sim"] == pytest.approx(row["sim"] / row["reference"])


def test_console_script_and_module_entry_point():
    out = subprocess.run([sys.executable, "-m", "bench", "planners"], capture_output=True, text=True)
    assert out.returncode == 0 and "greedy" in out.stdout
    # the commands other modules register are there under ``python -m bench.cli`` too
    out = subprocess.run([sys.executable, "-m", "bench.cli", "tune", "--help"], capture_output=True, text=True)
    assert out.returncode == 0 and "--trials" in out.stdout


def test_the_command_table_is_the_parser(monkeypatch):
    """Every command of the one table is in ``uavbench --help``; a command module that does not import is an
    error, never a command left out in silence."""
    import bench.cli as cli

    choices = cli.build_parser()._subparsers._group_actions[0].choices  # type: ignore[union-attr]
    assert list(choices) == list(cli.COMMANDS)
    monkeypatch.setitem(cli.COMMANDS, "broken", ("bench.no_such_module:add", "a command whose module is missing"))
    with pytest.raises(ModuleNotFoundError):
        cli.build_parser()


def test_planners_name_lists_typed_settings(capsys):
    assert main(["planners", "ppo"]) == 0
    out = capsys.readouterr().out
    assert "n_copies: int = 32  (>= 1 and <= 4096)" in out and "tune search space" in out
    assert main(["planners", "nope"]) == 2
