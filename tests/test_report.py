"""The reports: confidence intervals, number formats (golden strings), every table and figure written
with budget and hardware stated, the aggregate section, reports from runs.csv, the marl-eval export; and
`uavbench check` (intervals, not points) fails a deliberately worse planner and passes a rerun."""

from __future__ import annotations

import csv
import io
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from bench.check import band, compare, run_check
from bench.cli import main
from bench.export import layout_problems, marl_eval
from bench.report import write_report
from bench.report.format import fmt, fmt_est
from bench.results.aggregate import Row, aggregate, estimate, mean_ci
from bench.results.record import Record
from envs.sim import CoverageSim
from planners import PLANNERS
from planners.base import Planner
from planners.reference import GreedyPlanner


def test_mean_ci_student_t():
    m, ci = mean_ci([1.0, 2.0, 3.0, 4.0, 5.0])
    assert m == 3.0
    assert ci == pytest.approx(2.7764451 * math.sqrt(2.5) / math.sqrt(5))
    assert math.isnan(mean_ci([1.0])[1])
    assert mean_ci([2.0] * 40) == (2.0, 0.0)


def test_number_formats_golden():
    assert fmt(0.9861, 0.0123, scale=100, fixed=1) == "98.6 ± 1.2"
    assert fmt(0.001262, 0.0001, scale=1) == "0.00126 ± 0.00010"
    assert fmt(367.4, 12.34) == "367 ± 12"
    assert fmt(1.5, math.nan) == "1.50 ± n/a"
    assert fmt(math.nan, 1.0) == "—"
    assert fmt_est(estimate([0.97, 0.96, 0.95, 0.94, 0.93]), scale=100, fixed=1) == "95.0 ± 2.0"
    boot = estimate([0.97, 0.96, 0.95, 0.94, 0.93], "rliable")
    assert boot.half is None and boot.lo < 0.95 < boot.hi and 0.93 <= boot.lo and boot.hi <= 0.97
    assert fmt_est(boot, scale=100, fixed=1) == f"95.0 [{100 * boot.lo:.1f}, {100 * boot.hi:.1f}]"
    assert fmt_est(estimate([1.0], "rliable"), fixed=2) == "1.00 [n/a]"
    with pytest.raises(ValueError, match="--stats"):
        estimate([1.0, 2.0], "bayes")


def _record(planner: str, label: str, test_map: str, seed: int, coverage: float, learns: bool = False,
            offline: bool = False, plan_s: float = 0.0, fit_s: float = 0.0,
            budget: int | None = None, episodes: int = 0) -> dict[str, Any]:
    metrics = {"coverage": coverage, "full_coverage_rate": float(coverage == 1), "steps": 50.0, "makespan_ratio": 1.2,
               "collisions_obstacle": 0.0, "collisions_uav": 0.0, "nfz_entries": 0.0, "revisits": 3.0, "turns": 9.0,
               "energy": 150.0 + seed, "episode_return": 10.0, "decision_ms": 1.262, "plan_s": plan_s, "fit_s": fit_s}
    return {"id": f"{planner}-{test_map}-{seed}", "status": "ok", "config_hash": f"{planner}{test_map}{seed}",
            "cell": {"planner": planner, "label": label, "learns": learns, "offline": offline, "recurrent": False,
                     "train_map": "E1" if learns else None, "test_map": test_map, "uavs": 3, "actions": 4,
                     "reward": "shaped", "seed": seed, "budget": budget, "episodes": 5,
                     "budget_unit": "agent-steps" if learns else "generations"},
            "metrics": metrics,
            "manifest": {"machine": {"cpu": "Test CPU", "cores": 2}, "backend": "local", "jobs": 2, "threads": 1,
                         "packages": {"torch": "2.13.0+cpu"}, "git": {"commit": "abc1234567", "dirty": False},
                         "started": "2026-01-01T00:00:00Z", "finished": "2026-01-01T00:10:00Z"},
            **({"episodes": [{"coverage": coverage, "full_coverage": coverage == 1, "steps": 50, "makespan_ratio": 1.2,
                              "energy": 150.0 + seed, "collisions_obstacle": 0, "collisions_uav": 0,
                              "nfz_entries": 0, "episode_return": 10.0}] * episodes} if episodes else {})}


@pytest.fixture
def records_dir(tmp_path: Path) -> Path:
    d = tmp_path / "runs" / "synthetic" / "records"
    d.mkdir(parents=True)
    recs = []
    for s in range(5):
        for m, base in (("E1", 0.99), ("E2", 0.97), ("E3", 0.90)):
            recs.append(_record("ppo", "PPO", m, s, base - 0.01 * s, learns=True, fit_s=600.0 + s, budget=60000))
            recs.append(_record("ga", "GA", m, s, 1.0, offline=True, plan_s=4.0 + 0.1 * s, budget=50))
            recs.append(_record("greedy", "Greedy (BFS)", m, s, 1.0))
    for r in recs:
        (d / f"{r['id']}.json").write_text(json.dumps(r))
    return tmp_path


def test_report_writes_every_table_and_figure(records_dir):
    paths = write_report("synthetic", out=records_dir)
    names = {p.relative_to(records_dir).as_posix() for p in paths}
    for t in ("table3", "table4", "table5", "planners"):
        assert f"tables/{t}.csv" in names and f"tables/{t}.md" in names
    assert {"figures/coverage.png", "figures/time_vs_coverage.png", "figures/makespan_energy.png",
            "figures/quality_vs_time.png", "figures/quality_vs_time.csv", "REPORT.md"} <= names
    trade = list(csv.DictReader(io.StringIO((records_dir / "figures" / "quality_vs_time.csv").read_text())))
    assert {r["label"] for r in trade} == {"PPO", "GA", "Greedy (BFS)"}
    ppo = next(r for r in trade if r["planner"] == "ppo")
    assert float(ppo["one_off_s"]) == pytest.approx(602.0) and int(ppo["n_runs"]) == 15  # trained once, on E1
    for t in ("table3", "table4", "table5", "planners"):
        md = (records_dir / "tables" / f"{t}.md").read_text()
        assert "Budget:" in md and "Hardware: Test CPU (2 cores)" in md and "±" in md, t
    t3 = (records_dir / "tables" / "table3.md").read_text()
    # golden row: PPO trained on E1, 5 seeds; E2 = 97, 96, 95, 94, 93 -> 95.0 ± 2.0; paper 98.6 beside it
    # beside each map's coverage: steps over the proven optimum (E2 38, E3 33: results/optimum.json) and UAV
    # collisions per episode
    assert "| PPO | E1 | 60,000 agent-steps | 95.0 ± 2.0 | 98.6 | " in t3 and "| 88.0 ± 2.0 | 95.1 | " in t3
    assert "| GA | — (plans per map) | 50 generations | 100.0 ± 0.0 | — |" in t3
    assert "steps / optimum" in t3 and "UAV coll." in t3 and "| 1.32 ± 0.00 | 0.0 ± 0.0 |" in t3  # 50 / 38
    rows = list(csv.DictReader(io.StringIO((records_dir / "tables" / "table3.csv").read_text())))
    ppo = next(r for r in rows if r["planner"] == "ppo")
    assert float(ppo["E2_coverage_pct_mean"]) == pytest.approx(95.0) and ppo["E2_paper"] == "98.6"
    t4 = (records_dir / "tables" / "table4.md").read_text()
    assert "| PPO | 60,000 agent-steps | 0.00126 ± 0.00000 | 0.001262 | 10.0 ± 0.0 | 1020 |" in t4
    t5 = (records_dir / "tables" / "table5.md").read_text()
    assert "| GA | E1 | 50 generations | 4.20 ± 0.20 | 4.42 | 100.0 ± 0.0 | 1.200 ± 0.000 | 152.0 ± 2.0 | 5 |" in t5
    rep = (records_dir / "REPORT.md").read_text()
    assert "tables/table3.csv" in rep and "figures/coverage.png" in rep and "abc1234567" in rep
    assert len(list(csv.reader(io.StringIO((records_dir / "tables" / "planners.csv").read_text())))) == 1 + 9
    runs = list(csv.DictReader(io.StringIO((records_dir / "tables" / "runs.csv").read_text())))
    assert len(runs) == 45 and {r["git_commit"] for r in runs} == {"abc1234567"}
    assert {r["cpu"] for r in runs} == {"Test CPU"} and float(runs[0]["quality"]) > 0


def test_report_aggregate_section(records_dir):
    """IQM and friends on hand-checkable numbers: PPO's 15 coverage runs are E1 .99-.95, E2 .97-.93,
    E3 .90-.86; IQM drops the 3 lowest and 3 highest: mean(.89 .90 .93 .94 .95 .95 .96 .96 .97) = .9389."""
    paths = write_report("synthetic", out=records_dir)
    names = {p.relative_to(records_dir).as_posix() for p in paths}
    assert {"tables/aggregate.csv", "tables/aggregate.md", "figures/aggregate_poi.png",
            "figures/aggregate_poi.csv", "figures/aggregate_profiles.png", "figures/aggregate_profiles.csv"} <= names
    md = (records_dir / "tables" / "aggregate.md").read_text()
    assert "| Coverage | PPO | 3 | 15 | 0.939 [" in md and "] | 0.933 [" in md and "] | 0.950 [" in md
    assert "| Quality score | GA | 3 | 15 | 0.833 [0.833, 0.833] |" in md  # coverage 1 / makespan ratio 1.2
    rows = list(csv.DictReader(io.StringIO((records_dir / "tables" / "aggregate.csv").read_text())))
    ppo = next(r for r in rows if r["score"] == "coverage" and r["planner"] == "PPO")
    assert float(ppo["iqm"]) == pytest.approx(8.45 / 9) and float(ppo["optimality_gap"]) == pytest.approx(1 - 2.8 / 3)
    assert float(ppo["iqm_ci95_lo"]) <= float(ppo["iqm"]) <= float(ppo["iqm_ci95_hi"])
    poi = {(r["score"], r["planner_x"], r["planner_y"]): r for r in
           csv.DictReader(io.StringIO((records_dir / "figures" / "aggregate_poi.csv").read_text()))}
    assert float(poi["coverage", "GA", "PPO"]["p_x_beats_y"]) == 1.0
    assert float(poi["coverage", "PPO", "GA"]["p_x_beats_y"]) == 0.0
    assert float(poi["coverage", "GA", "Greedy (BFS)"]["p_x_beats_y"]) == 0.5  # all ties
    prof = list(csv.DictReader(io.StringIO((records_dir / "figures" / "aggregate_profiles.csv").read_text())))
    assert len(prof) == 2 * 3 * 101
    rep = (records_dir / "REPORT.md").read_text()
    assert "## Aggregate: every task at once" in rep and "figures/aggregate_poi.png" in rep
    assert "aggregate_profiles.csv" in rep and "LB / steps when coverage is full" in rep


def test_report_stats_rliable_intervals(records_dir):
    write_report("synthetic", out=records_dir, stats="rliable")
    t3 = (records_dir / "tables" / "table3.md").read_text()
    assert "| PPO | E1 | 60,000 agent-steps | 95.0 [" in t3 and "bootstrap percentile" in t3
    head = (records_dir / "tables" / "table3.csv").read_text().splitlines()[0].split(",")
    assert "E2_coverage_pct_ci95_lo" in head and "E2_coverage_pct_ci95" not in head
    assert "--stats rliable" in (records_dir / "REPORT.md").read_text()
    assert main(["report", "synthetic", "--out", str(records_dir), "--stats", "t"]) == 0
    assert "| PPO | E1 | 60,000 agent-steps | 95.0 ± 2.0 | 98.6 |" in (records_dir / "tables" / "table3.md").read_text()


def test_report_from_runs_csv_when_records_are_gone(records_dir, tmp_path):
    """The records are not committed; runs.csv is: a report from it gives the same tables."""
    write_report("synthetic", out=records_dir)
    fresh = tmp_path / "fresh"
    (fresh / "tables").mkdir(parents=True)
    runs = (records_dir / "tables" / "runs.csv").read_bytes()
    (fresh / "tables" / "runs.csv").write_bytes(runs)
    write_report("synthetic", out=fresh)
    for t in ("table3", "table5", "aggregate"):
        assert (fresh / "tables" / f"{t}.md").read_text() == (records_dir / "tables" / f"{t}.md").read_text(), t
    assert (fresh / "tables" / "runs.csv").read_bytes() == runs  # the source is never rewritten
    rep = (fresh / "REPORT.md").read_text()
    assert "from [runs.csv](tables/runs.csv)" in rep and "Hardware: Test CPU (2 cores)" in rep
    # an older runs.csv without the hardware columns: said, not guessed
    old_cols = [c for c in runs.decode().splitlines()[0].split(",") if c not in ("cpu", "cores", "torch")]
    rows = list(csv.DictReader(io.StringIO(runs.decode())))
    buf = io.StringIO()
    w = csv.DictWriter(buf, old_cols, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    (fresh / "tables" / "runs.csv").write_text(buf.getvalue())
    write_report("synthetic", out=fresh)
    assert "Hardware: not in runs.csv" in (fresh / "tables" / "table3.md").read_text()


def test_runs_csv_with_hashes_of_an_older_definition(tmp_path):
    """Config hashes changed meaning (map contents joined them): rows of runs.csv whose hash the experiment no
    longer has are matched to its cells by their fields, and said so; a row of another budget stays out."""
    exp = tmp_path / "mini.toml"
    exp.write_text('name = "mini"\ntest_maps = ["E1", "E3"]\nseeds = [0, 1]\nepisodes = 1\n[planners.greedy]\n')
    main(["run", str(exp), "--out", str(tmp_path), "--jobs", "1"])
    write_report(str(exp), out=tmp_path)
    rows = list(csv.DictReader(io.StringIO((tmp_path / "tables" / "runs.csv").read_text())))

    def report_from(rows: list[dict[str, str]], name: str) -> Path:
        out = tmp_path / name
        buf = io.StringIO()
        w = csv.DictWriter(buf, list(rows[0]), lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
        (out / "tables").mkdir(parents=True)
        (out / "tables" / "runs.csv").write_text(buf.getvalue())
        write_report(str(exp), out=out)
        return out

    # the same runs.csv with its own hashes is the reference (its numbers are the CSV's 6 significant digits,
    # so an interval may differ from the records' in the last digit)
    want = (report_from(rows, "same") / "tables" / "planners.md").read_text()
    older = [{**r, "config_hash": "0123456789abcdef"} for r in rows]
    older.append({**older[0], "id": "old-budget", "budget": "7"})
    fresh = report_from(older, "fresh")
    assert (fresh / "tables" / "planners.md").read_text() == want
    rep = (fresh / "REPORT.md").read_text()
    assert "4 run(s) of runs.csv carry a config hash of an older definition" in rep
    assert "1 older record(s)" in rep


def test_variants_are_their_own_rows_in_aggregates_and_export(records_dir):
    recs = [json.loads(p.read_text()) for p in (records_dir / "runs" / "synthetic" / "records").glob("*.json")]
    for r in [r for r in recs if r["cell"]["planner"] == "greedy"]:
        v = json.loads(json.dumps(r))
        v["id"] += "-v"
        v["cell"].update(variant="greedy_slow", label="Greedy (slow)")
        v["metrics"]["makespan_ratio"] = 2.0
        recs.append(v)
    rows = aggregate([Record.from_json(r) for r in recs])
    from bench.report.aggregates import task_scores

    scores = task_scores(rows, "quality")
    assert scores["Greedy (slow)"]["E1 (3 UAVs)"] == [0.5] * 5
    assert scores["Greedy (BFS)"]["E1 (3 UAVs)"] == pytest.approx([1 / 1.2] * 5)
    assert {"greedy", "greedy_slow"} <= set(marl_eval([Record.from_json(r) for r in recs])["uavbench"]["e1_3uav"])


# ---- uavbench export --format marl-eval ---------------------------------------------------------------
def test_export_marl_eval_layout(tmp_path):
    recs = []
    for s in range(3):
        for m in ("E1", "E2"):
            ppo = _record("ppo", "PPO", m, s, 0.9, learns=True, budget=60000, episodes=2)
            ppo["info"] = {"trained_steps": 61440}
            if s == 0 and m == "E1":  # the runner's absolute metric: 10x the episodes
                ppo["absolute"] = {"factor": 10, "episodes": ppo["episodes"] * 10}
            recs += [ppo, _record("ga", "GA", m, s, 1.0, offline=True, budget=50, episodes=2)]
    recs.append({**recs[0], "id": "skipped-one", "status": "skipped", "reason": "x"})
    data = marl_eval([Record.from_json(r) for r in recs])
    assert list(data) == ["uavbench"]
    env = data["uavbench"]
    assert set(env) == {"e1_3uav", "e2_3uav"}
    for task in env.values():
        assert set(task) == {"ppo", "ga"}
        for alg, runs in task.items():
            assert list(runs) == ["run_0", "run_1", "run_2"]
            for run in runs.values():
                assert list(run) == ["step_1", "absolute_metrics"]  # marl-eval reads the last entry as absolute
                step = run["step_1"]
                assert step["step_count"] == (61440 if alg == "ppo" else 0)
                for metric in ("coverage", "quality", "full_coverage", "steps", "makespan_ratio", "energy", "return"):
                    assert len(step[metric]) == 2, metric
                assert step["quality"] == pytest.approx([(0.9 if alg == "ppo" else 1.0) / 1.2] * 2)
    assert len(env["e1_3uav"]["ppo"]["run_0"]["absolute_metrics"]["coverage"]) == 20
    ga = env["e1_3uav"]["ga"]["run_1"]  # no re-evaluation recorded: its own evaluation, same lengths
    assert ga["absolute_metrics"] == {k: v for k, v in ga["step_1"].items() if k != "step_count"}
    assert layout_problems(data) == []
    del env["e2_3uav"]["ga"]["run_2"]
    assert layout_problems(data) == ["uavbench/e2_3uav/ga: runs ['run_0', 'run_1'] differ from ['run_0', 'run_1', "
                                     "'run_2']"]


def test_export_cli_writes_strict_json(records_dir, tmp_path, capsys):
    out = tmp_path / "x" / "paper.json"
    assert main(["export", "synthetic", "--format", "marl-eval", "--results", str(records_dir), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert f"wrote {out} (45 runs)" in text and "absolute_metrics: 0 of 45 runs" in text

    def refuse(name: str) -> None:
        raise AssertionError(f"bare {name}")

    data = json.loads(out.read_text(), parse_constant=refuse)
    assert set(data["uavbench"]) == {"e1_3uav", "e2_3uav", "e3_3uav"}
    assert data["uavbench"]["e2_3uav"]["ppo"]["run_3"]["step_1"]["coverage"] == [pytest.approx(0.94)]
    try:  # argparse refuses the format (older CLIs let its SystemExit through)
        rc = main(["export", "synthetic", "--format", "csv", "--results", str(records_dir)])
    except SystemExit as exc:
        rc = int(exc.code or 0)
    assert rc == 2


def test_report_leaves_out_cells_no_longer_in_the_experiment(tmp_path):
    """Records of cells the experiment file no longer has (an old budget) are not reported."""
    exp = tmp_path / "mini.toml"
    exp.write_text('name = "mini"\ntest_maps = ["E1"]\nseeds = [0, 1]\nepisodes = 1\n[planners.greedy]\n')
    main(["run", str(exp), "--out", str(tmp_path), "--jobs", "1"])
    old = _record("greedy", "Greedy (BFS)", "E1", 0, 0.5, budget=7)
    (tmp_path / "runs" / "mini" / "records" / "old.json").write_text(json.dumps(old))
    write_report(str(exp), out=tmp_path, records=tmp_path / "runs" / "mini" / "records")
    assert "| Greedy (BFS) | — | E1 | default | 100.0 ± 0.0 |" in (tmp_path / "tables" / "planners.md").read_text()
    assert old["id"] not in (tmp_path / "tables" / "runs.csv").read_text()
    assert "1 older record(s)" in (tmp_path / "REPORT.md").read_text()


def test_aggregate_ignores_skipped(records_dir):
    recs = [json.loads(p.read_text()) for p in (records_dir / "runs" / "synthetic" / "records").glob("*.json")]
    recs.append({**recs[0], "status": "skipped", "reason": "x"})
    rows = aggregate([Record.from_json(r) for r in recs])
    assert len(rows) == 9 and all(r.n == 5 for r in rows)


def test_report_cli_errors_without_records(tmp_path, capsys):
    assert main(["report", "paper", "--out", str(tmp_path)]) == 2
    assert "no records" in capsys.readouterr().err


# ---- uavbench check -----------------------------------------------------------------------------------
def test_band_from_seed_spread():
    mean, sd, lo, hi = band([1.0, 1.0, 1.0], floor=0.01)
    assert (mean, sd) == (1.0, 0.0) and (lo, hi) == pytest.approx((0.995, 1.005))  # floor / 2 each side
    mean, sd, lo, hi = band([0.4, 0.5, 0.6], floor=0.01)
    assert sd == pytest.approx(0.1) and hi - mean == pytest.approx(4.3026527 * 0.1 / math.sqrt(3))


def _row(values: list[float], planner: str = "ga") -> Row:
    return Row(planner, planner.upper(), False, True, None, "E1", 3, 4, "shaped", 20, "generations",
               list(range(len(values))), {"coverage": values})


def test_check_compares_intervals_not_points():
    from bench.check import make_baseline

    base = make_baseline([_row([0.60, 0.61, 0.62])], "chk", "chk.toml")
    assert base["cells"][0]["metrics"]["coverage"]["lo"] == pytest.approx(0.61 - 4.3026527 * 0.01 / math.sqrt(3))
    # the mean 0.70 is far outside the baseline's interval, but with this seed spread the run's interval
    # reaches it: seed noise, not a regression (the old point-in-band rule failed this)
    assert compare([_row([0.50, 0.70, 0.90])], base) == ([], [])
    # a worse planner: its whole interval lies below the baseline's
    fails, _ = compare([_row([0.30, 0.31, 0.32])], base)
    assert len(fails) == 1 and fails[0].startswith("coverage of ga on E1: 0.31 [") and "lies below" in fails[0]
    fails, _ = compare([_row([0.90, 0.91, 0.92])], base)
    assert "lies above" in fails[0]  # better is a change too: the baseline is out of date
    # deterministic planners: intervals of floor / 2 overlap while the means differ by at most the floor
    det = make_baseline([_row([1.0, 1.0, 1.0])], "chk", "chk.toml")
    assert compare([_row([0.991] * 3)], det)[0] == []
    assert len(compare([_row([0.98] * 3)], det)[0]) == 1
    fails, notes = compare([_row([1.0] * 3, planner="greedy")], det)
    assert "no result" in fails[0] and "not in the baseline" in notes[0]


def test_committed_baseline_reads_under_the_interval_rule():
    """The baseline written under the older band rule is read from its means, sds and seeds."""
    base = json.loads((Path(__file__).resolve().parents[1] / "results" / "baseline" / "quick.json").read_text())
    rows = [Row(c["planner"], c["label"], c["train_map"] is not None, False, c["train_map"], c["test_map"],
                c["uavs"], c["actions"], c["reward"], c["budget"], "", c["seeds"],
                {m: [b["mean"]] * len(c["seeds"]) for m, b in c["metrics"].items()}) for c in base["cells"]]
    assert compare(rows, base) == ([], [])


class WorseGreedy(GreedyPlanner):
    """Greedy that takes a random action one step in two: a deliberately worse planner."""

    def _act(self, sim: CoverageSim, state: Any) -> tuple[np.ndarray, Any]:
        out, state = super()._act(sim, state)
        noise = self.rng.random(out.shape) < 0.5
        return np.where(noise, self.rng.integers(0, self.scenario.n_actions, out.shape), out), state


CHECK_EXP = ('name = "chk"\ntest_maps = ["E1", "E3"]\nseeds = [0, 1, 2]\nepisodes = 1\n'
             '[planners.greedy]\n[planners.random]\n')


def test_check_passes_itself_and_fails_a_worse_planner(tmp_path, monkeypatch):
    exp = tmp_path / "chk.toml"
    exp.write_text(CHECK_EXP)
    base = tmp_path / "base.json"
    devnull = open(os.devnull, "w")
    monkeypatch.setattr("sys.stderr", devnull)  # the runner's progress lines
    assert run_check(base, str(exp), jobs=1, write_baseline=True, stream=io.StringIO()) == 0
    ok = io.StringIO()
    assert run_check(base, str(exp), jobs=1, stream=ok) == 0, ok.getvalue()
    assert "check passed" in ok.getvalue()

    monkeypatch.setitem(PLANNERS._cache, "greedy", WorseGreedy)  # type: ignore[attr-defined]
    bad = io.StringIO()
    assert run_check(base, str(exp), jobs=1, stream=bad) == 1
    text = bad.getvalue()
    fails = [line for line in text.splitlines() if line.startswith("FAIL: ")]
    assert any(line.startswith("FAIL: steps of greedy on E1: ") and "lies above the baseline's" in line
               for line in fails), text
    assert any(line.startswith("FAIL: collisions_obstacle of greedy on E3: ") for line in fails), text
    assert not any("random" in line for line in fails)  # the unchanged planner stays inside its bands


def test_committed_baseline_matches_quick_toml():
    """The committed baseline covers exactly what quick.toml runs now (refresh it when planners land)."""
    from bench.experiment import load_experiment

    base = json.loads((Path(__file__).resolve().parents[1] / "results" / "baseline" / "quick.json").read_text())
    exp = load_experiment("quick")
    assert base["experiment"] == "quick"
    want = {(c.planner, c.train_map, c.test_map) for c in exp.cells()}
    have = {(c["planner"], c["train_map"], c["test_map"]) for c in base["cells"]}
    assert want == have


# ---- the absolute metric (runner) ---------------------------------------------------------------------
class TinyLearner(Planner):
    """A learner that learns nothing: enough for the runner's learner path."""

    name = "tiny_learner"
    label = "Tiny learner"
    learns = True

    def _fit(self, budget: int | None) -> None:
        self.info["fitted"] = True

    def _act(self, sim: CoverageSim, state: Any) -> tuple[np.ndarray, Any]:
        return self.rng.integers(0, self.scenario.n_actions, (sim.B, sim.U)), None

    def transfer(self, config: Any) -> Planner:
        return type(self)(config, seed=self.seed, **self.settings.to_dict())


def test_absolute_metric_in_the_runner_and_the_export(tmp_path, monkeypatch):
    from bench.results.store import load_records, records_path
    from bench.run import run_experiment
    from bench.run.groups import absolute_metric

    monkeypatch.setitem(PLANNERS._entries, "tiny_learner", "tests.test_report:TinyLearner")  # type: ignore[attr-defined]
    monkeypatch.setitem(PLANNERS._cache, "tiny_learner", TinyLearner)  # type: ignore[attr-defined]
    monkeypatch.setenv("UAVBENCH_ABSOLUTE", "3")
    exp = tmp_path / "absx.toml"
    exp.write_text('name = "absx"\ntrain_maps = ["E1"]\ntest_maps = ["E1"]\nseeds = [0, 1]\nepisodes = 2\n'
                   '[planners.tiny_learner]\nbudgets = [10]\n[planners.random]\n')
    from bench.experiment import load_experiment

    assert run_experiment(load_experiment(str(exp)), out=tmp_path, stream=open(os.devnull, "w")).ok
    recs = load_records(records_path(tmp_path, "absx"))
    tiny = [r for r in recs if r.cell.planner == "tiny_learner"]
    assert len(tiny) == 2 and all(r.absolute["factor"] == 3 and len(r.absolute["episodes"]) == 6 for r in tiny)
    assert all(0 <= r.absolute["metrics"]["coverage"] <= 1 for r in tiny)
    assert not any(r.absolute is not None for r in recs if r.cell.planner == "random")  # learners only
    data = marl_eval(recs)["uavbench"]["e1_3uav"]
    assert len(data["tiny_learner"]["run_1"]["absolute_metrics"]["coverage"]) == 6
    assert len(data["random"]["run_1"]["absolute_metrics"]["coverage"]) == 2
    monkeypatch.setenv("UAVBENCH_ABSOLUTE", "ten")
    with pytest.raises(ValueError, match="UAVBENCH_ABSOLUTE"):
        absolute_metric(None, None)  # type: ignore[arg-type]
    monkeypatch.setenv("UAVBENCH_ABSOLUTE", "0")
    assert absolute_metric(None, None) is None  # type: ignore[arg-type]
