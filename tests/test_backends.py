"""The runner's one backend loop (bench/run/backends.py): slots, start lines, failures, in-process runs."""

from __future__ import annotations

import io
from collections.abc import Iterable
from typing import Any

import pytest

from bench.experiment import parse_experiment
from bench.results.record import Record
from bench.run.backends import Backend, InProcess, drive
from bench.run.groups import Group, make_groups
from bench.run.progress import Progress


def _groups() -> list[Group]:
    exp = parse_experiment({"name": "loop", "test_maps": ["E1"], "seeds": [0, 1, 2], "episodes": 1,
                            "planners": {"random": {}}})
    return make_groups(exp, exp.cells())


class _Fake(Backend):
    """Runs nothing: each group's result is an empty list, or the error of the seed named in ``fail``."""

    def __init__(self, slots: int, fail: int | None = None) -> None:
        self.slots, self.fail, self.events, self.entered = slots, fail, [], 0

    def __enter__(self) -> _Fake:
        self.entered += 1
        return self

    def submit(self, group: Group) -> Any:
        self.events.append(("submit", group.head.seed))
        return group.head.seed

    def wait(self, handles: list[Any]) -> Iterable[Any]:
        self.events.append(("wait", len(handles)))
        return handles[:1]

    def result(self, handle: Any) -> list[Record]:
        if handle == self.fail:
            raise RuntimeError(f"seed {handle}\nbroke")
        return []


def test_drive_keeps_to_the_slots_and_reports_a_failure_in_one_line() -> None:
    groups = _groups()
    done: list[tuple[int, Any, str | None]] = []
    backend = _Fake(slots=2, fail=1)
    prog = Progress(total=3, stream=io.StringIO())
    drive(backend, groups, prog, lambda g, recs, s, err: done.append((g.head.seed, recs, err)))
    assert backend.entered == 1
    assert backend.events[:3] == [("submit", 0), ("submit", 1), ("wait", 2)]  # never more than 2 running
    assert max(n for kind, n in backend.events if kind == "wait") == 2
    assert [(seed, err) for seed, _, err in done] == [(0, None), (1, "RuntimeError: broke"), (2, None)]
    assert prog.stream.getvalue().count("start ") == 3


def test_in_process_backend_runs_the_groups_in_turn(tmp_path: Any) -> None:
    groups = _groups()
    got: dict[int, list[Record]] = {}
    prog = Progress(total=3, stream=io.StringIO())
    drive(InProcess(str(tmp_path), 1, io.StringIO()), groups, prog,
          lambda g, recs, s, err: got.__setitem__(g.head.seed, recs or []))
    assert sorted(got) == [0, 1, 2]
    assert all(len(recs) == 1 and recs[0].ok and recs[0].cell.planner == "random" for recs in got.values())


MINE = "S.....\nS.#...\nS.#.N.\n......\n..##..\n......\n"


def test_a_task_carries_its_maps_and_model_and_the_driver_writes_the_model(tmp_path: Any, monkeypatch: Any) -> None:
    """A worker on another machine: the user's map file gone, another working folder; the model it trains
    comes back as bytes and the driver caches it; the rerun's task carries it back and nothing trains."""
    from bench.run.carry import make_task, run_task, settle

    user, elsewhere, models = tmp_path / "user", tmp_path / "elsewhere", tmp_path / "models"
    user.mkdir()
    elsewhere.mkdir()
    (user / "mine.txt").write_text(MINE)
    monkeypatch.chdir(user)
    exp = parse_experiment({"name": "carry", "train_maps": ["mine.txt"], "test_maps": ["mine.txt", "E2"],
                            "seeds": [0], "episodes": 1, "planners": {
                                "greedy": {}, "ppo": {"budgets": [64], "settings": {"n_copies": 1, "n_steps": 22,
                                                                                    "batch_size": 66}}}})
    tasks = [make_task(g, str(models)) for g in make_groups(exp, exp.cells())]
    for t in tasks:  # the user's file by content; built-in maps by name
        names = {m for c in t.group.cells for m in (c.test_map, c.train_map)}
        assert t.maps == ({"mine.txt": MINE.encode()} if "mine.txt" in names else {}) and t.model is None
    (user / "mine.txt").unlink()
    (elsewhere / "mine.txt").write_text("S..\nS..\nS..\n")  # another file under the same name: not read
    monkeypatch.chdir(elsewhere)
    records = [r for t in tasks for r in settle(run_task(t), str(models))]
    assert len(records) == 4 and all(r.ok and r.manifest.node is None for r in records)
    learner = [r for r in records if r.cell.planner == "ppo"]
    saved = models / f"{learner[0].train_hash}.zip"
    assert saved.is_file() and {r.manifest.model for r in learner} == {f"saved to {saved}"}
    assert not list(elsewhere.rglob("*.zip")) and not (elsewhere / "models").exists()

    (user / "mine.txt").write_text(MINE)  # the driver, in the user's folder again
    monkeypatch.chdir(user)
    again = make_task(next(g for g in make_groups(exp, exp.cells()) if g.learns), str(models))
    monkeypatch.chdir(elsewhere)
    assert again.model is not None and again.model.data == saved.read_bytes()
    out = run_task(again)
    assert out.model is None  # loaded, not trained: nothing new to cache
    rerun = settle(out, str(models))
    assert {r.manifest.model for r in rerun} == {"loaded from cache"}
    assert {r.info["model"] for r in rerun} == {str(saved)}
    assert [r.metrics["coverage"] for r in rerun] == [r.metrics["coverage"] for r in learner]


def test_an_address_where_no_cluster_answers_is_one_line() -> None:
    import socket

    from bench.run.backends import cluster_address

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # bound, not listening: refused
        try:
            cluster_address(f"127.0.0.1:{port}", timeout=2)
        except ValueError as exc:
            msg = str(exc)
        else:
            raise AssertionError("no error")
    assert "\n" not in msg and "no Ray cluster answers at" in msg and "ray start --head" in msg


def test_a_task_carries_its_pretrained_model_file(tmp_path: Any, monkeypatch: Any) -> None:
    """A ``pretrained`` model named by a path of the user's: the worker flies the driver's file, and the
    record names that file, as an in-process run's does."""
    import shutil

    from bench.run.carry import make_task, run_task, settle
    from planners.rl.paths import MODEL_DIR

    user, elsewhere = tmp_path / "user", tmp_path / "elsewhere"
    user.mkdir()
    elsewhere.mkdir()
    shutil.copy(MODEL_DIR / "ppo_E1_3uav.zip", user / "mymodel.zip")
    monkeypatch.chdir(user)
    exp = parse_experiment({"name": "pre", "train_maps": ["E1"], "test_maps": ["E1"], "seeds": [0], "episodes": 1,
                            "planners": {"ppo": {"settings": {"pretrained": "mymodel.zip"}}}})
    (task,) = [make_task(g, None) for g in make_groups(exp, exp.cells())]
    assert task.pretrained == {"mymodel.zip": ("mymodel.zip", (user / "mymodel.zip").read_bytes())}
    local = settle(run_task(task), None)
    (user / "mymodel.zip").unlink()
    monkeypatch.chdir(elsewhere)
    away = settle(run_task(task), None)
    assert [r.status for r in away] == ["ok"] and away[0].info["model"] == "mymodel.zip" == local[0].info["model"]
    assert away[0].metrics["coverage"] == local[0].metrics["coverage"] and away[0].config_hash == local[0].config_hash


def test_a_task_carries_the_onnx_policy_file(tmp_path: Any, monkeypatch: Any) -> None:
    """The onnx planner's ``model`` file travels with its task like a ``pretrained`` model."""
    import shutil

    pytest.importorskip("onnxruntime")
    from bench.run.carry import make_task, run_task, settle
    from planners.rl.paths import MODEL_DIR

    user, elsewhere = tmp_path / "user", tmp_path / "elsewhere"
    user.mkdir()
    elsewhere.mkdir()
    shutil.copy(MODEL_DIR / "ppo_E1_3uav.onnx", user / "policy.onnx")
    monkeypatch.chdir(user)
    exp = parse_experiment({"name": "onnx", "test_maps": ["E1"], "seeds": [0], "episodes": 1,
                            "planners": {"onnx": {"settings": {"model": "policy.onnx"}}}})
    (task,) = [make_task(g, None) for g in make_groups(exp, exp.cells())]
    assert set(task.pretrained) == {"policy.onnx"}
    local = settle(run_task(task), None)
    (user / "policy.onnx").unlink()
    monkeypatch.chdir(elsewhere)
    away = settle(run_task(task), None)
    assert [r.status for r in away] == ["ok"] and away[0].info["model"] == "policy.onnx" == local[0].info["model"]
    assert away[0].metrics["coverage"] == local[0].metrics["coverage"] and away[0].config_hash == local[0].config_hash
