"""`uavbench run --backend ray` on a cluster of several Ray nodes (tests/cluster.py): the nodes run in folders
of their own, with other files under the user's map names, so a worker that opened a user's path would read
the wrong map (or none) and one that wrote under ``--out`` would write into its own folder; the records must
equal an in-process run's. A worker node killed (its raylet, SIGKILL) while its group runs: the group runs
again elsewhere and every record is written once."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from bench.run.local_cluster import LocalCluster, free_port
from bench.run.scaling import same_part

pytest.importorskip("ray")
pytestmark = pytest.mark.timeout(240)

MAP = "S.....\nS.#...\nS.#.N.\n......\n..##..\n......\n"
DECOY = "S.......\nS.......\nS.......\n........\n"  # what a worker finds under the user's map name
TINY = """name = "tiny"
train_maps = ["mine.txt"]
test_maps = ["mine.txt", "E2"]
seeds = [0, 1]
episodes = 1
[planners.greedy]
[planners.random]
[planners.ppo]
budgets = [256]
settings = { n_copies = 2, n_steps = 32, batch_size = 64 }
"""
#: groups of a few seconds each, so that a node is killed while its group runs
LONG = """name = "long"
test_maps = ["mine.txt", "E2"]
seeds = [0, 1]
episodes = 1
[planners.ga]
budgets = [1500]
"""


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LocalCluster]:
    root = tmp_path_factory.mktemp("cluster")
    c = LocalCluster(root / "nodes")
    try:
        c.start("head", head=True)
        c.start("node1")
        for name in ("head", "node1"):
            (c.root / name / "mine.txt").write_text(DECOY)
        yield c
    finally:
        c.close()


def _user(tmp_path: Path) -> Path:
    user = tmp_path / "user"
    user.mkdir()
    (user / "mine.txt").write_text(MAP)
    (user / "tiny.toml").write_text(TINY)
    (user / "long.toml").write_text(LONG)
    return user


def _run(user: Path, env: dict[str, str], *args: str, timeout: float = 180) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "bench", "run", *args, "--threads", "1"], cwd=user, env=env,
                          capture_output=True, text=True, timeout=timeout)


def _in_process(user: Path, name: str, monkeypatch: pytest.MonkeyPatch) -> dict[str, dict[str, Any]]:
    """The experiment run here, in this process, from the user's folder: the records to equal."""
    from bench.experiment import load_experiment
    from bench.run import run_experiment

    monkeypatch.chdir(user)
    with open(os.devnull, "w") as devnull:
        assert run_experiment(load_experiment(f"{name}.toml"), out="local", jobs=1, threads=1, stream=devnull).ok
    return _records(user / "local" / "runs" / name / "records")


def _records(folder: Path) -> dict[str, dict[str, Any]]:
    return {p.stem: json.loads(p.read_text()) for p in sorted(folder.glob("*.json"))}


def test_a_two_node_cluster_writes_the_records_of_an_in_process_run(cluster: LocalCluster, tmp_path: Path,
                                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    user = _user(tmp_path)
    res = _run(user, cluster.env, "tiny.toml", "--out", "out", "--backend", "ray", "--address", cluster.address,
               "--jobs", "2")
    assert res.returncode == 0, res.stderr[-3000:]
    assert "ray: 2 nodes" in res.stderr and "CPUs in use" in res.stderr
    got = _records(user / "out" / "runs" / "tiny" / "records")
    want = _in_process(user, "tiny", monkeypatch)
    assert len(got) == 12 and got.keys() == want.keys()
    assert {k: same_part(v) for k, v in got.items()} == {k: same_part(v) for k, v in want.items()}
    assert len({r["manifest"]["node"] for r in got.values()}) == 2  # both nodes ran groups
    assert all("node" not in r["manifest"] for r in want.values())
    # the driver wrote the trained models where the records say; no node wrote into its own folder
    models = user / "out" / "runs" / "tiny" / "models"
    ppo = [r for r in got.values() if r["cell"]["planner"] == "ppo"]
    assert all(r["manifest"]["model"] == f"saved to out/runs/tiny/models/{r['train_hash']}.zip" for r in ppo)
    assert sorted(p.name for p in models.glob("*.zip")) == sorted({f"{r['train_hash']}.zip" for r in ppo})
    assert not any((cluster.root / n / d).exists() for n in ("head", "node1") for d in ("out", "local"))

    # a rerun of the learners: each loads its model from the driver's cache, sent to the worker as bytes
    for name in [k for k in got if k.startswith("ppo")]:
        (user / "out" / "runs" / "tiny" / "records" / f"{name}.json").unlink()
    again = _run(user, cluster.env, "tiny.toml", "--out", "out", "--backend", "ray", "--address", cluster.address)
    assert again.returncode == 0, again.stderr[-3000:]
    assert "4 to run in 2 groups" in again.stderr
    rerun = _records(user / "out" / "runs" / "tiny" / "records")
    for r in (rerun[k] for k in rerun if k.startswith("ppo")):  # a loaded model's record names its file
        assert r["manifest"]["model"] == "loaded from cache"
        assert r["info"].pop("model") == f"out/runs/tiny/models/{r['train_hash']}.zip"
        assert r["info"].pop("model_timesteps") == r["info"]["trained_steps"]
    assert {k: same_part(v) for k, v in rerun.items()} == {k: same_part(v) for k, v in want.items()}


def test_a_node_lost_while_its_group_runs_costs_no_record(cluster: LocalCluster, tmp_path: Path,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    user = _user(tmp_path)
    extra = cluster.start("node2")
    (cluster.root / "node2" / "mine.txt").write_text(DECOY)
    driver = subprocess.Popen([sys.executable, "-m", "bench", "run", "long.toml", "--out", "out", "--backend", "ray",
                               "--address", cluster.address, "--threads", "1"], cwd=user, env=cluster.env,
                              stderr=subprocess.PIPE, text=True)
    assert driver.stderr is not None
    lines: list[str] = []
    for line in driver.stderr:  # three groups start, one on each node: kill node2 while they run
        lines.append(line)
        if sum("] start " in x for x in lines) == 3:
            break
    time.sleep(1.0)
    os.kill(cluster.raylet(extra), signal.SIGKILL)
    lines += list(driver.stderr)
    assert driver.wait(timeout=180) == 0, "".join(lines)[-3000:]
    text = "".join(lines)
    assert text.count("] done  ") == 4 and "FAILED" not in text  # every group once, none failed
    got = _records(user / "out" / "runs" / "long" / "records")
    want = _in_process(user, "long", monkeypatch)
    assert len(got) == 4
    # three groups ran at once, one on each node; node2's was lost with it and ran again on another node
    assert "ray: 3 nodes" in text and len({r["manifest"]["node"] for r in got.values()}) == 2
    assert {k: same_part(v) for k, v in got.items()} == {k: same_part(v) for k, v in want.items()}


def test_no_cluster_at_the_address_is_one_line_and_exit_2(tmp_path: Path) -> None:
    user = _user(tmp_path)
    t0 = time.monotonic()
    res = _run(user, dict(os.environ), "tiny.toml", "--out", "out", "--backend", "ray", "--address",
               f"127.0.0.1:{free_port()}", timeout=60)
    assert res.returncode == 2 and time.monotonic() - t0 < 45
    last = res.stderr.strip().splitlines()
    assert len(last) == 1 and "no Ray cluster answers at" in last[0] and "ray start --head" in last[0], res.stderr
    assert not (user / "out" / "runs" / "tiny" / "records").exists() or not any(
        (user / "out" / "runs" / "tiny" / "records").iterdir())
