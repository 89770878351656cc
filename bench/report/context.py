"""What every table of a report states beside its numbers: the interval, the budgets, the hardware."""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from bench.results.aggregate import Provenance, Row, summarise, unique
from bench.results.record import Record


@dataclass
class Context:
    """The records of one report, their rows and how they were read."""

    experiment: str
    records: list[Record]
    rows: list[Row]
    planner_order: list[str]
    declared: list[str]
    stale: int = 0
    stats: str = "t"
    source: str = "records"  # or "runs.csv": the committed table of runs, where the records are not on disk
    matched: int = 0  # runs.csv rows matched to their cells by fields: their hashes follow an older definition

    @property
    def interval_words(self) -> str:
        if self.stats == "t":
            return "mean ± half-width of the 95% Student-t interval over runs"
        return "mean [95% bootstrap percentile interval] over runs"

    @property
    def ok(self) -> list[Record]:
        return [r for r in self.records if r.ok]

    @functools.cached_property
    def provenance(self) -> Provenance:
        return summarise(self.records)

    @property
    def train_maps(self) -> list[str]:
        return unique(r.train_map for r in self.rows if r.learns and r.train_map) or ["E1"]

    @property
    def test_maps(self) -> list[str]:
        return unique(r.test_map for r in self.rows)

    @property
    def episodes(self) -> str:
        return "/".join(str(e) for e in self.provenance.episodes) or "?"

    @property
    def vary_setting(self) -> bool:
        return len({r.setting for r in self.rows}) > 1

    def budget_line(self, learners: bool = False, offline: bool = False) -> str:
        parts = []
        for r in self.rows:
            if (learners and not r.learns) or (offline and not r.offline):
                continue
            text = f"{r.label}: {r.budget_text()}"
            if text not in parts:
                parts.append(text)
        return "Budget: " + ("; ".join(parts) if parts else "—") + "."

    def hardware_line(self) -> str:
        unknown = "not in runs.csv" if self.source == "runs.csv" else "?"
        p = self.provenance
        return (f"Hardware: {'; '.join(p.machines) or unknown}; run with {'; '.join(p.runs) or '?'}; CPU only "
                f"(torch {', '.join(p.torch) or unknown}).")


def order(rows: list[Row], planner_order: Sequence[str]) -> list[Row]:
    """Learners first, then offline planners, then the others; each in the experiment file's order."""
    rank = {p: i for i, p in enumerate(planner_order)}

    def key(r: Row) -> tuple[Any, ...]:
        kind = 0 if r.learns else (1 if r.offline else 2)
        return (kind, rank.get(r.planner, len(rank)), r.planner, r.variant, r.setting, r.budget or 0, r.train_map or "",
                r.test_map)

    return sorted(rows, key=key)


#: the quality score in words, as the tables' captions state it
QUALITY_WORDS = ("LB / steps when coverage is full, else coverage x LB / i_max (LB: the makespan lower bound "
                 "of the starts, i_max: the step limit), per episode, in [0, 1]; 1 is full coverage in LB steps.")
