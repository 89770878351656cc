"""The runner: experiment files are checked before anything runs, records are complete and atomic, runs
resume after a real kill, learners train once per group and transfer, the pool and Ray backends agree."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from bench.cli import main
from bench.experiment import ExperimentError, load_experiment, parse_experiment
from bench.results.store import load_records
from bench.run import run_experiment
from envs.sim import CoverageSim
from planners import PLANNERS
from planners.base import Planner
from planners.settings import PlannerSettings, setting

REPO = Path(__file__).resolve().parents[1]


def write(tmp_path: Path, text: str, name: str = "exp.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


SMALL = """
name = "small"
test_maps = ["E1", "E2"]
seeds = [0, 1]
episodes = 1
[planners.random]
[planners.greedy]
"""


# ---- experiment files: errors before anything runs ---------------------------------------------------
BAD = [
    ("unknown key", 'name = "x"\ntest_maps = ["E1"]\nfoo = 1\n[planners.random]\n', "unknown key 'foo'"),
    ("unknown planner key", 'name = "x"\ntest_maps = ["E1"]\n[planners.random]\nbudget = [1]\n',
     "unknown key 'budget' in [planners.random]"),
    ("wrong type", 'name = "x"\ntest_maps = ["E1"]\nseeds = ["a"]\n[planners.random]\n',
     "seeds must be a list of integers"),
    ("wrong type scalar", 'name = "x"\ntest_maps = "E1"\n[planners.random]\n',
     "'test_maps' in the top level must be a list"),
    ("missing map", 'name = "x"\ntest_maps = ["E9"]\n[planners.random]\n', "test_maps: "),
    ("missing planner", 'name = "x"\ntest_maps = ["E1"]\n[planners.nosuch]\n', "unknown planner 'nosuch'"),
    ("negative budget", 'name = "x"\ntest_maps = ["E1"]\n[planners.random]\nbudgets = [-5]\n',
     "budget must be >= 0, got -5"),
    ("unknown setting", 'name = "x"\ntest_maps = ["E1"]\n[planners.random]\nsettings = { lr = 1 }\n',
     "unknown setting(s) lr"),
    ("missing name", 'test_maps = ["E1"]\n[planners.random]\n', "missing key 'name'"),
    ("bad actions", 'name = "x"\ntest_maps = ["E1"]\nactions = [6]\n[planners.random]\n', "actions: 6"),
    ("bad env", 'name = "x"\ntest_maps = ["E1"]\n[env]\nview = "wide"\n[planners.random]\n', "view must be"),
    ("not toml", 'name = "x\n', "not valid TOML"),
]


@pytest.mark.parametrize("what,text,message", BAD, ids=[b[0] for b in BAD])
def test_bad_experiment_is_one_line_exit_2(tmp_path, capsys, what, text, message):
    path = write(tmp_path, text)
    with pytest.raises(ExperimentError, match=None) as err:
        load_experiment(path)
    assert message in str(err.value) and "\n" not in str(err.value)
    assert str(path) in str(err.value)
    rc = main(["run", str(path), "--out", str(tmp_path / "out")])
    out = capsys.readouterr()
    assert rc == 2
    assert out.err.count("\n") == 1 and out.err.startswith("uavbench: error: ") and "Traceback" not in out.err
    assert not (tmp_path / "out").exists()  # nothing ran


def test_missing_map_file_named(tmp_path):
    bad = tmp_path / "bad.txt"
    bad.write_text("..#\n.\n")
    with pytest.raises(ExperimentError, match="bad.txt"):
        load_experiment(write(tmp_path, f'name = "x"\ntest_maps = ["{bad}"]\n[planners.random]\n'))


def test_skip_unregistered_warns(tmp_path, capsys):
    exp = load_experiment(write(tmp_path, 'name = "x"\ntest_maps = ["E1"]\nskip_unregistered = true\n'
                                          '[planners.random]\n[planners.not_yet]\n'))
    assert [p.name for p in exp.planners] == ["random"] and exp.skipped == ("not_yet",)
    assert "skipping planner(s) not available yet: not_yet" in capsys.readouterr().err


def test_builtin_experiments_parse():
    for name in ("paper", "quick"):
        exp = load_experiment(name)
        assert exp.name == name and exp.cells()
    assert len(load_experiment("paper").seeds) >= 5


def test_cells_are_the_product_of_axes(tmp_path):
    exp = parse_experiment({"name": "x", "train_maps": ["E1"], "test_maps": ["E1", "E2", "E3"], "uavs": [2, 3],
                            "actions": [4, 8], "rewards": ["T1"], "seeds": [0, 1, 2],
                            "planners": {"random": {"budgets": [0, 10]}}})
    cells = exp.cells()
    assert len(cells) == 3 * 2 * 2 * 3 * 2  # maps x uavs x actions x seeds x budgets (no train map: not a learner)
    assert len({c.config_hash for c in cells}) == len(cells)
    assert all(c.train_map is None for c in cells)
    assert cells[0].env_config("E2").reward.kind == "T1"


# ---- records and resume -------------------------------------------------------------------------------
def test_records_have_manifest_and_rerun_skips(tmp_path):
    exp = load_experiment(write(tmp_path, SMALL))
    s = run_experiment(exp, out=tmp_path, jobs=1, stream=open(os.devnull, "w"))
    assert s.ok and s.ran == 8
    recs = load_records(tmp_path / "runs" / "small" / "records")
    assert len(recs) == 8 and {r.status for r in recs} == {"ok"}
    r = recs[0]
    m = r.manifest.to_json()
    for key in ("config_hash", "seed", "git", "packages", "machine", "wall_s", "group_cpu_s", "budget", "started",
                "finished", "threads"):
        assert key in m, key
    assert m["machine"]["cpu"] and m["packages"]["numpy"] and "commit" in m["git"]
    assert 0 <= r.metrics["coverage"] <= 1 and r.metrics["decision_ms"] > 0
    assert len(r.episodes) == 1
    mtimes = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "runs" / "small" / "records").iterdir()}
    s2 = run_experiment(exp, out=tmp_path, jobs=1, stream=open(os.devnull, "w"))
    assert s2.ran == 0 and s2.skipped_done == 8
    assert mtimes == {p.name: p.stat().st_mtime_ns for p in (tmp_path / "runs" / "small" / "records").iterdir()}


def test_same_seed_same_metrics(tmp_path):
    exp = load_experiment(write(tmp_path, SMALL))
    devnull = open(os.devnull, "w")
    run_experiment(exp, out=tmp_path / "a", stream=devnull)
    run_experiment(exp, out=tmp_path / "b", stream=devnull)

    def metrics(d: Path) -> dict[str, Any]:
        return {r.id: {k: v for k, v in r.metrics.items() if k not in ("decision_ms", "plan_s", "fit_s")}
                for r in load_records(d / "runs" / "small" / "records")}

    assert metrics(tmp_path / "a") == metrics(tmp_path / "b")


def _children(pid: int) -> list[int]:
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.parametrize("jobs", [1, 2])
def test_kill_and_resume_loses_nothing_finished(tmp_path, jobs):
    """A real subprocess is killed with SIGKILL mid-run; the rerun skips exactly what was finished, and
    (Linux) its worker processes die with it."""
    exp_path = write(tmp_path, 'name = "killme"\ntest_maps = ["E1", "E2", "E3"]\nseeds = [0, 1, 2, 3, 4, 5]\n'
                               'episodes = 2\n[planners.greedy]\n')
    rec_dir = tmp_path / "runs" / "killme" / "records"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "bench", "run", str(exp_path), "--out", str(tmp_path),
                             "--jobs", str(jobs)], cwd=REPO, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    workers: list[int] = []
    try:
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline:
            if rec_dir.exists() and len(list(rec_dir.glob("*.json"))) >= 3:
                break
            time.sleep(0.02)
        workers = _children(proc.pid) if sys.platform.startswith("linux") else []
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    if jobs > 1 and sys.platform.startswith("linux"):
        assert workers, "the pool had no worker processes"
        deadline = time.monotonic() + 10
        while any(_alive(w) for w in workers) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not any(_alive(w) for w in workers), "workers outlived the killed runner"
    before = {p.name: (p.stat().st_mtime_ns, p.read_text()) for p in rec_dir.glob("*.json")}
    assert 3 <= len(before) < 18, f"kill came too late or too early: {len(before)} of 18 records"
    for text in (t for _, t in before.values()):  # every finished record is complete JSON
        assert json.loads(text)["status"] == "ok"
    s = run_experiment(load_experiment(exp_path), out=tmp_path, stream=open(os.devnull, "w"))
    assert s.ok and s.skipped_done == len(before) and s.ran == 18 - len(before)
    after = {p.name: (p.stat().st_mtime_ns, p.read_text()) for p in rec_dir.glob("*.json")}
    assert len(after) == 18
    assert all(after[k] == v for k, v in before.items())  # finished records were not touched


# ---- learners: one training per group, transferred to every test map, cached -------------------------
FITS: list[tuple[str, int | None]] = []


@dataclass(frozen=True)
class ToySettings(PlannerSettings):
    bias: float = setting(0.5, "the share of decisions that take the learned action", 0.0, 1.0)


class ToyLearner(Planner):
    """Learns a preferred action on its train map (counting calls), transfers it, saves/loads it."""

    name = "toy_learner"
    label = "Toy learner"
    learns = True
    Settings = ToySettings
    settings: ToySettings

    def _fit(self, budget: int | None) -> None:
        FITS.append((self.config.map, budget))
        self.preferred = int(self.rng.integers(0, self.scenario.n_actions))
        self.info["trained_on"] = self.config.map

    def _act(self, sim: CoverageSim, state: Any) -> tuple[np.ndarray, Any]:
        a = self.rng.integers(0, self.scenario.n_actions, (sim.B, sim.U))
        keep = self.rng.random((sim.B, sim.U)) < self.settings.bias
        return np.where(keep, self.preferred, a), None

    def transfer(self, config: Any) -> Planner:
        p = type(self)(config, seed=self.seed, **self.settings.to_dict())
        p.preferred = self.preferred
        return p

    def save(self, path: Any) -> Path:
        out = Path(f"{path}.toy")
        out.write_text(json.dumps({"preferred": self.preferred}))
        return out

    def load(self, path: Any) -> Planner:
        self.preferred = json.loads(Path(path).read_text())["preferred"]
        return self


@pytest.fixture
def toy_learner(monkeypatch):
    monkeypatch.setitem(PLANNERS._entries, "toy_learner", "tests.test_runner:ToyLearner")  # type: ignore[attr-defined]
    monkeypatch.setitem(PLANNERS._cache, "toy_learner", ToyLearner)  # type: ignore[attr-defined]
    FITS.clear()
    yield ToyLearner


def test_learner_trains_once_per_group_and_transfers(tmp_path, toy_learner):
    exp = load_experiment(write(tmp_path, 'name = "learn"\ntrain_maps = ["E1"]\ntest_maps = ["E1", "E2", "E3"]\n'
                                          'seeds = [0, 1]\nepisodes = 1\n[planners.toy_learner]\nbudgets = [100]\n'
                                          '[planners.random]\n'))
    s = run_experiment(exp, out=tmp_path, stream=open(os.devnull, "w"))
    assert s.ok and s.ran == 12
    assert FITS == [("E1", 100), ("E1", 100)]  # one training per seed, shared by the three test maps
    recs = [r for r in load_records(tmp_path / "runs" / "learn" / "records") if r.cell.planner == "toy_learner"]
    assert len(recs) == 6 and {r.cell.train_map for r in recs} == {"E1"}
    assert {r.cell.test_map for r in recs} == {"E1", "E2", "E3"}
    assert all(r.info["trained_on"] == "E1" and r.cell.budget_unit == "agent-steps" for r in recs)
    # a lost record of a trained group: the model comes from the cache, no new training
    victim = next(r for r in recs if r.cell.test_map == "E3" and r.cell.seed == 0)
    (tmp_path / "runs" / "learn" / "records" / f"{victim.id}.json").unlink()
    s2 = run_experiment(exp, out=tmp_path, stream=open(os.devnull, "w"))
    assert s2.ran == 1 and FITS == [("E1", 100), ("E1", 100)]
    again = next(r for r in load_records(tmp_path / "runs" / "learn" / "records") if r.id == victim.id)
    assert again.manifest.model == "loaded from cache"
    assert again.metrics["coverage"] == victim.metrics["coverage"]


def test_refused_combination_is_skipped_with_reason(tmp_path, monkeypatch):
    class FourOnly(ToyLearner):
        name = "four_only"
        learns = False

        def __init__(self, config: Any, seed: int = 0, **params: Any):
            if config.actions != 4:
                raise ValueError("only the 4-action set")
            super().__init__(config, seed, **params)

    monkeypatch.setitem(PLANNERS._entries, "four_only", "x:y")  # type: ignore[attr-defined]
    monkeypatch.setitem(PLANNERS._cache, "four_only", FourOnly)  # type: ignore[attr-defined]
    exp = load_experiment(write(tmp_path, 'name = "skip"\ntest_maps = ["E1"]\nactions = [4, 8]\nepisodes = 1\n'
                                          '[planners.four_only]\nbudgets = [1]\n'))
    s = run_experiment(exp, out=tmp_path, stream=open(os.devnull, "w"))
    recs = {r.cell.actions: r for r in load_records(tmp_path / "runs" / "skip" / "records")}
    assert s.ok and recs[4].status == "ok"
    assert recs[8].status == "skipped" and recs[8].reason == "only the 4-action set"


# ---- backends ----------------------------------------------------------------------------------------
def test_pool_backend_matches_inline(tmp_path):
    exp = load_experiment(write(tmp_path, SMALL))
    devnull = open(os.devnull, "w")
    run_experiment(exp, out=tmp_path / "inline", jobs=1, stream=devnull)
    s = run_experiment(exp, out=tmp_path / "pool", jobs=2, stream=devnull)
    assert s.ok and s.ran == 8

    def cov(d: Path) -> dict[str, float]:
        return {r.id: r.metrics["coverage"] for r in load_records(d / "runs" / "small" / "records")}

    assert cov(tmp_path / "inline") == cov(tmp_path / "pool")
    recs = load_records(tmp_path / "pool" / "runs" / "small" / "records")
    assert {r.manifest.threads for r in recs} == {max(1, (os.cpu_count() or 1) // 2)}
    assert len({r.manifest.pid for r in recs}) >= 1 and all(r.manifest.pid != os.getpid() for r in recs)


def test_ray_backend_on_a_local_instance(tmp_path):
    pytest.importorskip("ray")
    exp = load_experiment(write(tmp_path, 'name = "ray"\ntest_maps = ["E1", "E2"]\nseeds = [0, 1]\nepisodes = 1\n'
                                          '[planners.random]\n[planners.greedy]\n'))
    devnull = open(os.devnull, "w")
    s = run_experiment(exp, out=tmp_path / "ray", jobs=2, backend="ray", stream=devnull,
                       ray_init={"num_cpus": 2, "object_store_memory": 80 * 1024 * 1024})
    assert s.ok and s.ran == 8
    run_experiment(exp, out=tmp_path / "local", jobs=1, stream=devnull)
    ray_recs = {r.id: r for r in load_records(tmp_path / "ray" / "runs" / "ray" / "records")}
    local = {r.id: r for r in load_records(tmp_path / "local" / "runs" / "ray" / "records")}
    assert ray_recs.keys() == local.keys()
    assert all(ray_recs[k].metrics["coverage"] == local[k].metrics["coverage"] for k in local)
    assert {r.manifest.backend for r in ray_recs.values()} == {"ray"}


def test_ray_backend_joins_a_running_cluster_by_address(tmp_path):
    """`uavbench run --backend ray --address ADDR` (a subprocess) joins a Ray instance started here."""
    ray = pytest.importorskip("ray")
    exp = write(tmp_path, 'name = "addr"\ntest_maps = ["E1"]\nseeds = [0, 1]\nepisodes = 1\n[planners.greedy]\n')
    ctx = ray.init(num_cpus=2, include_dashboard=False, object_store_memory=80 * 1024 * 1024,
                   configure_logging=False, log_to_driver=False)
    try:
        res = subprocess.run([sys.executable, "-m", "bench", "run", str(exp), "--out", str(tmp_path), "--backend",
                              "ray", "--address", ctx.address_info["address"], "--jobs", "2"], cwd=REPO,
                             capture_output=True, text=True, timeout=120)
    finally:
        ray.shutdown()
    assert res.returncode == 0, res.stderr[-2000:]
    recs = load_records(tmp_path / "runs" / "addr" / "records")
    assert len(recs) == 2 and {r.manifest.backend for r in recs} == {"ray"}
