"""A run's progress: cells done, what runs now and an estimate of the time left, one line per event."""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from typing import TextIO

from bench.run.groups import Group


@dataclass
class Progress:
    """Cells done, what runs now and an estimate of the time left, printed one line per event."""

    total: int
    done: int = 0
    jobs: int = 1
    stream: TextIO = field(default_factory=lambda: sys.stderr)
    where: str = ""  #: where the groups run (a cluster's nodes and CPUs in use), set by the backend loop
    t0: float = field(default_factory=time.perf_counter)
    _cell_s: dict[str, list[float]] = field(default_factory=dict)
    _pending: dict[str, int] = field(default_factory=dict)

    def plan(self, groups: list[Group]) -> None:
        for g in groups:
            self._pending[g.head.planner] = self._pending.get(g.head.planner, 0) + len(g.cells)

    def start(self, group: Group) -> None:
        self._say(f"start {group.describe()}")

    def finish(self, group: Group, seconds: float, note: str = "") -> None:
        n = len(group.cells)
        self.done += n
        self._pending[group.head.planner] -= n
        self._cell_s.setdefault(group.head.planner, []).extend([seconds / n] * n)
        self._say(f"done  {group.describe()} in {seconds:.1f}s{note}")

    def time_left(self) -> tuple[float, int]:
        """Seconds left for the cells of planners already timed (their mean cell time x cells left /
        workers), and the number of cells left of planners not timed yet (no honest guess for those)."""
        work, untimed = 0.0, 0
        for p, n in self._pending.items():
            if p in self._cell_s:
                work += n * sum(self._cell_s[p]) / len(self._cell_s[p])
            else:
                untimed += n
        return work / max(1, self.jobs), untimed

    def _say(self, msg: str) -> None:
        left, untimed = self.time_left()
        eta = f"~{hms(left)} left" if self._cell_s else "time left unknown"
        if untimed and self._cell_s:
            eta += f" + {untimed} untimed cells"
        where = f"; {self.where}" if self.where else ""
        print(f"[{self.done}/{self.total} cells, {hms(time.perf_counter() - self.t0)} elapsed, {eta}{where}] {msg}",
              file=self.stream, flush=True)


def hms(s: float) -> str:
    s = int(s)
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"
