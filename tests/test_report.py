"""The reports: confidence intervals, number formats (golden strings), every table and figure written
with budget and hardware stated; and `uavbench check` fails a deliberately worse planner."""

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

from bench.check import band, run_check
from bench.cli import main
from bench.report import aggregate, fmt, mean_ci, write_report
from envs.sim import CoverageSim
from planners import PLANNERS
from planners.reference import GreedyPlanner


def test_mean_ci_student_t():
    m, ci = mean_ci([1.0, 2.0, 3.0, 4.0, 5.0])
    assert m == 3.0
    assert ci == pytest.approx(2.776 * math.sqrt(2.5) / math.sqrt(5))
    assert math.isnan(mean_ci([1.0])[1])
    assert mean_ci([2.0] * 40) == (2.0, 0.0)


def test_number_formats_golden():
    assert fmt(0.9861, 0.0123, scale=100, fixed=1) == "98.6 ± 1.2"
    assert fmt(0.001262, 0.0001, scale=1) == "0.00126 ± 0.00010"
    assert fmt(367.4, 12.34) == "367 ± 12"
    assert fmt(1.5, math.nan) == "1.50 ± n/a"
    assert fmt(math.nan, 1.0) == "—"


def _record(planner: str, label: str, test_map: str, seed: int, coverage: float, learns: bool = False,
            offline: bool = False, plan_s: float = 0.0, fit_s: float = 0.0,
            budget: int | None = None) -> dict[str, Any]:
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
                         "started": "2026-01-01T00:00:00Z", "finished": "2026-01-01T00:10:00Z"}}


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
            "REPORT.md"} <= names
    for t in ("table3", "table4", "table5", "planners"):
        md = (records_dir / "tables" / f"{t}.md").read_text()
        assert "Budget:" in md and "Hardware: Test CPU (2 cores)" in md and "±" in md, t
    t3 = (records_dir / "tables" / "table3.md").read_text()
    # golden row: PPO trained on E1, 5 seeds; E2 = 97, 96, 95, 94, 93 -> 95.0 ± 2.0; paper 98.6 beside it
    assert "| PPO | E1 | 60,000 agent-steps | 95.0 ± 2.0 | 98.6 | 88.0 ± 2.0 | 95.1 | 5 |" in t3
    assert "| GA | — (plans per map) | 50 generations | 100.0 ± 0.0 | — |" in t3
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
    rows = aggregate(recs)
    assert len(rows) == 9 and all(r.n == 5 for r in rows)


def test_report_cli_errors_without_records(tmp_path, capsys):
    assert main(["report", "paper", "--out", str(tmp_path)]) == 2
    assert "no records" in capsys.readouterr().err


# ---- uavbench check -----------------------------------------------------------------------------------
def test_band_from_seed_spread():
    mean, sd, lo, hi = band([1.0, 1.0, 1.0], floor=0.01)
    assert (mean, sd, lo, hi) == (1.0, 0.0, 0.99, 1.01)
    mean, sd, lo, hi = band([0.4, 0.5, 0.6], floor=0.01)
    assert sd == pytest.approx(0.1) and hi - mean == pytest.approx(4 * 0.1 * math.sqrt(2 / 3))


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
    assert any(line.startswith("FAIL: steps of greedy on E1: ") and "above its band" in line for line in fails), text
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
