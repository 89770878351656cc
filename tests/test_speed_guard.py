"""``uavbench check --speed``: the ratios of a benchmark JSON against a baseline (synthetic JSON; not timed)."""

import json

import pytest

from bench.cli import main
from bench.speed.guard import compare_speed, run_speed_check, speed_ratios


def _env_result(sim_ratio=5.0, vec_ratio=2.5, batched_ratio=0.9, reference=True):
    rows = []
    for copies in (1, 64):
        row = {"copies": copies, "uavs": 3, "sim": 1e6, "vecenv": 5e5}
        if reference:
            row.update(reference=2e5, ratio_sim=sim_ratio, ratio_vecenv=vec_ratio)
        rows.append(row)
    rows.append({"copies": 1, "uavs": 8, "sim": 1e6, "vecenv": 5e5})  # no sketch at 8 UAVs
    batched = [{"copies": 64, "uavs": 3, "sim_ego": 1e6, "batched": 9e5, "ratio_batched_sim": batched_ratio}]
    return {"map": "E1", "rows": rows, "batched": batched, "machine": {"cpu": "test"}}


def _write(path, obj):
    path.write_text(json.dumps(obj))
    return path


@pytest.fixture
def baseline(tmp_path):
    src = _write(tmp_path / "measured.json", _env_result())
    out = tmp_path / "speed.json"
    assert run_speed_check(src, out, write_baseline=True) == 0
    return out


def test_ratios_named_per_cell():
    sketch, ours = speed_ratios(_env_result())
    assert sketch["env simulator / sketch at 64 copies x 3 UAVs"] == 5.0
    assert sketch["env VecEnv / sketch at 1 copies x 3 UAVs"] == 2.5 and len(sketch) == 4
    assert ours == {"env batched / simulator at 64 copies x 3 UAVs, ego": 0.9}
    rl, _ = speed_ratios({"throughput": {"ratio": 1.7, "threads": 1}})
    assert rl == {"rl ppo / sketch_ppo, 1 thread(s)": 1.7}


def test_a_ratio_that_fell_warns_with_the_figure(tmp_path, baseline, capsys):
    run = _write(tmp_path / "run.json", _env_result(sim_ratio=3.0))  # -40%
    assert run_speed_check(run, baseline) == 0  # a warning, not a failure
    lines = capsys.readouterr().out.splitlines()
    warn = [ln for ln in lines if ln.startswith("speed warning")]
    assert len(warn) == 2 and all("3.00x against the baseline's 5.00x (-40%" in w for w in warn)
    assert "simulator / sketch at 1 copies x 3 UAVs" in warn[0]
    assert run_speed_check(run, baseline, strict=True) == 1


def test_a_ratio_within_tolerance_is_silent(tmp_path, baseline, capsys):
    run = _write(tmp_path / "run.json", _env_result(sim_ratio=4.0, vec_ratio=3.0, batched_ratio=0.7))  # -20%
    capsys.readouterr()
    assert run_speed_check(run, baseline, strict=True) == 0
    out = capsys.readouterr().out
    assert "warning" not in out and "5 ratios within 30%" in out
    assert run_speed_check(run, baseline, tolerance=0.1) == 0  # a tighter tolerance warns on the same run
    assert capsys.readouterr().out.count("speed warning") == 3  # -20%, -20%, -22%


def test_missing_reference_says_so_and_skips(tmp_path, baseline, capsys):
    run = _write(tmp_path / "ci.json", _env_result(reference=False, batched_ratio=0.2))
    capsys.readouterr()
    assert run_speed_check(run, baseline) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("uavbench check --speed: skipped the ratios to the reference sketch")
    assert any("batched / simulator" in ln and "0.20x" in ln for ln in lines)  # ours against ours still checked
    run = _write(tmp_path / "bare.json", {"rows": [{"copies": 1, "uavs": 3, "sim": 1.0, "vecenv": 1.0}]})
    assert run_speed_check(run, baseline, strict=True) == 0
    assert capsys.readouterr().out.count("\n") == 1  # the skip line alone


def test_compare_only_the_ratios_of_both():
    assert compare_speed({"a": 1.0, "b": 0.1}, {"a": 1.0, "c": 9.0}, 0.3) == []
    assert compare_speed({"a": 0.69}, {"a": 1.0}, 0.3)[0].startswith("speed warning: a: 0.69x")


def test_cli_check_speed_bad_input_one_line(tmp_path, baseline, capsys):
    run = _write(tmp_path / "run.json", _env_result())
    assert main(["check", "--speed", str(run), "--speed-baseline", str(baseline)]) == 0
    assert main(["check", "--speed", str(run)]) == 2
    assert main(["check", "--speed", str(tmp_path / "none.json"), "--speed-baseline", str(baseline)]) == 2
    assert main(["check", "--speed", str(_write(tmp_path / "x.json", [1])), "--speed-baseline", str(baseline)]) == 2
    assert main(["check", "--speed", str(run), "--speed-baseline", str(run)]) == 2  # not a baseline
    no_ref = _write(tmp_path / "noref.json", _env_result(reference=False))
    assert main(["check", "--speed", str(no_ref), "--speed-baseline", str(tmp_path / "b.json"),
                 "--write-baseline"]) == 2
    bad_row = _write(tmp_path / "bad.json", {"rows": [{"uavs": 3, "ratio_sim": 2.0}]})
    assert main(["check", "--speed", str(bad_row), "--speed-baseline", str(baseline)]) == 2
    bad_base = _write(tmp_path / "badbase.json", {"ratios": {"a": "fast"}})
    assert main(["check", "--speed", str(run), "--speed-baseline", str(bad_base)]) == 2
    assert main(["check"]) == 2
    err = capsys.readouterr().err
    assert "no such benchmark result" in err and "needs --speed-baseline" in err and "not a speed baseline" in err
    assert "is malformed (KeyError" in err and "'a' is not a number" in err
    assert not (tmp_path / "b.json").exists()


def test_bench_env_out_feeds_the_check(tmp_path, baseline):
    out = tmp_path / "env.json"
    assert main(["bench", "env", "--copies", "2", "--uavs", "3", "--seconds", "0.01", "--batched-copies", "2",
                 "--no-reference", "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    assert res["reference"] is None and res["batched"][0]["copies"] == 2
    assert res["batched"][0]["ratio_batched_sim"] == res["batched"][0]["batched"] / res["batched"][0]["sim_ego"]
    assert main(["check", "--speed", str(out), "--speed-baseline", str(baseline)]) == 0
