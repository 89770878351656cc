"""A run's record: one planner on one (train ->) test map with one seed, as the runner writes it.

:class:`Record` is what every reader of results gets (the reports, the studies, ``check``, the export), with
attribute access; :meth:`Record.to_json` gives the JSON object of a record file and :meth:`Record.from_json`
reads one back, so the files of earlier runs load unchanged. A field left ``None`` (``reason`` of a
finished run, ``absolute`` without ``$UAVBENCH_ABSOLUTE``, ...) is absent from the file; the few that are
written as ``null`` (``train_hash`` of a non-learner, ``train_map``, ``budget``) say so below. Keys a
version of uavbench did not know are kept in ``extra`` and written back.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, ClassVar

SCHEMA = 1
#: a record's ``status``: evaluated, refused by the planner (with a ``reason``), or failed
STATUSES = ("ok", "skipped", "failed")


class _JsonObject:
    """A dataclass read from and written to a JSON object: its fields by name, unknown keys kept in
    ``extra``; a field left None is not written unless it is one of ``NULLABLE``."""

    NULLABLE: ClassVar[frozenset[str]] = frozenset()
    extra: dict[str, Any]

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            if f.name == "extra":
                continue
            v = getattr(self, f.name)
            if v is None and f.name not in self.NULLABLE:
                continue
            out[f.name] = v.to_json() if isinstance(v, _JsonObject) else v
        out.update(self.extra)
        return out

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> Any:
        names = {f.name for f in dataclasses.fields(cls)} - {"extra"}  # type: ignore[arg-type]
        known = {k: v for k, v in d.items() if k in names}
        return cls(**known, extra={k: v for k, v in d.items() if k not in names})  # type: ignore[call-arg]


@dataclass
class RunCell(_JsonObject):
    """What defines the run (the experiment's cell, as hashed) and what the planner is."""

    planner: str
    train_map: str | None  #: written as null for a planner that does not learn
    test_map: str
    uavs: int
    actions: int
    reward: str
    seed: int
    budget: int | None  #: written as null: the planner's default
    episodes: int
    label: str
    learns: bool
    offline: bool
    budget_unit: str
    recurrent: bool | None = None
    settings: dict[str, Any] | None = None
    env: dict[str, Any] | None = None
    variant: str | None = None  #: the experiment's name of a second row of one planner
    extra: dict[str, Any] = field(default_factory=dict)  #: the maps' hashes, ...

    NULLABLE: ClassVar[frozenset[str]] = frozenset({"train_map", "budget"})

    @property
    def name(self) -> str:
        """The experiment's name of the row: its variant's, else the planner's."""
        return self.variant or self.planner


@dataclass
class Manifest(_JsonObject):
    """How, where and when the run was made (the provenance stated beside its numbers)."""

    git: dict[str, Any]  #: ``commit``, ``dirty``
    config_hash: str | None = None
    seed: int | None = None
    budget: int | None = None  #: written as null: the planner's default
    started: str | None = None
    finished: str | None = None
    packages: dict[str, Any] | None = None
    machine: dict[str, Any] | None = None  #: ``cpu``, ``cores``, ``python``, ``numpy``, ``platform``, ``host``
    pid: int | None = None
    backend: str | None = None
    jobs: int | None = None
    threads: int | None = None
    group_wall_s: float | None = None
    group_cpu_s: float | None = None
    wall_s: float | None = None
    model: str | None = None  #: where a learner's model was saved to or loaded from
    node: str | None = None  #: the Ray node that ran it (``--backend ray``; none for a local run)
    extra: dict[str, Any] = field(default_factory=dict)

    NULLABLE: ClassVar[frozenset[str]] = frozenset({"budget"})

    @property
    def commit_text(self) -> str:
        """The commit's first 10 characters, `` (dirty)`` when tracked files differed from it."""
        return (self.git.get("commit") or "?")[:10] + (" (dirty)" if self.git.get("dirty") else "")

    @property
    def machine_text(self) -> str | None:
        """``CPU (N cores)``; None where the record states no CPU."""
        m = self.machine or {}
        return f"{m['cpu']} ({m.get('cores', '?')} cores)" if m.get("cpu") else None

    @property
    def run_text(self) -> str:
        """``backend, J jobs x T threads`` (as the report states how the runs were made)."""
        return f"{self.backend}, {self.jobs} jobs x {self.threads} threads"


@dataclass
class Record(_JsonObject):
    """One run's record (``OUT/runs/NAME/records/ID.json``)."""

    id: str
    status: str
    config_hash: str
    cell: RunCell
    manifest: Manifest
    schema: int | None = None
    experiment: str | None = None
    train_hash: str | None = None  #: written as null for a planner that does not learn
    metrics: dict[str, float] | None = None  #: the means over the evaluation episodes (status ok)
    episodes: list[dict[str, Any]] | None = None  #: one object per episode (``EPISODE_KEYS``)
    timings: dict[str, float] | None = None  #: fit_s, eval_wall_s, eval_cpu_s, n_decisions, n_plans
    info: dict[str, Any] | None = None  #: the planner's own information (training curve, trained steps, ...)
    reason: str | None = None  #: why a planner refused the cell (status skipped)
    absolute: dict[str, Any] | None = None  #: the final policy re-evaluated with more episodes (``$UAVBENCH_ABSOLUTE``)
    source: str | None = None  #: "runs.csv": rebuilt from the table of runs, not read from a record file
    matched_by_fields: bool | None = None  #: (runs.csv) matched to its cell by fields, its hash being older
    extra: dict[str, Any] = field(default_factory=dict)

    NULLABLE: ClassVar[frozenset[str]] = frozenset({"train_hash"})

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> Record:
        """A record from a record file's object (checked first by :func:`bench.results.store.check_record`);
        :meth:`to_json` gives that object back."""
        return super().from_json({**d, "cell": RunCell.from_json(d["cell"]),
                                  "manifest": Manifest.from_json(d["manifest"])})

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def trained_steps(self) -> Any:
        """The agent-steps a learner trained (its ``info``), None where not stated."""
        return (self.info or {}).get("trained_steps")

    @property
    def curve(self) -> dict[str, Any]:
        """A learner's training curve (``info["curve"]``; empty where there is none)."""
        return (self.info or {}).get("curve") or {}


def budget_unit(cls: Any, c: Any) -> str:
    """What a budget counts: the planner's ``budget_unit`` attribute, else the experiment's, else a default."""
    unit = getattr(cls, "budget_unit", None) or c.budget_unit
    return unit or ("agent-steps" if cls.learns else "planner units")
