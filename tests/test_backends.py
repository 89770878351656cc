"""The runner's one backend loop (bench/run/backends.py): slots, start lines, failures, in-process runs."""

from __future__ import annotations

import io
from collections.abc import Iterable
from typing import Any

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
