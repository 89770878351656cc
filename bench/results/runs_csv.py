"""``tables/runs.csv``: one row per record, committed where the records are not, and read back as records.

:func:`write_runs_csv` writes every record (every seed of every cell, skipped ones included) as one row;
:func:`load_runs_csv` rebuilds :class:`~bench.results.record.Record` from such a table (the per-run means,
trained steps and the manifest as far as the table holds them; no episodes).
"""

from __future__ import annotations

import contextlib
import csv
import io
import math
from pathlib import Path
from typing import Any

from bench import stats as st
from bench.experiment.model import RUN_FIELDS, run_key
from bench.results.metrics import AGGREGATED
from bench.results.record import Manifest, Record, RunCell, budget_unit
from planners.atomic import atomic_write

#: the run's identity first (:data:`~bench.experiment.model.RUN_FIELDS`; the variant's column stays where the
#: tables have always had it), then its metrics and its manifest
RUNS_COLUMNS = ["id", "status", *(k for k in RUN_FIELDS if k != "variant"), *AGGREGATED, "trained_steps",
                "group_wall_s", "group_cpu_s", "threads", "jobs", "backend", "git_commit", "git_dirty", "started",
                "finished", "config_hash", "reason", "quality", "label", "variant", "budget_unit", "cpu", "cores",
                "torch"]


def num(v: float) -> str:
    """A number as a table cell: 6 significant digits, empty for nan."""
    return "" if math.isnan(v) else f"{v:.6g}"


def _opt(v: Any) -> Any:
    return "" if v is None else v


def _row(r: Record) -> list[Any]:
    c, m, man = r.cell, r.metrics or {}, r.manifest
    row: list[Any] = [r.id, r.status, c.planner, c.train_map or "", c.test_map, c.uavs, c.actions, c.reward,
                      _opt(c.budget), c.seed, c.episodes]
    row += [num(float(m[k])) if k in m else "" for k in AGGREGATED]
    row += [_opt(r.trained_steps), num(_nan(man.group_wall_s)), num(_nan(man.group_cpu_s)), _opt(man.threads),
            _opt(man.jobs), _opt(man.backend), man.git.get("commit") or "", man.git.get("dirty"),
            _opt(man.started), _opt(man.finished), r.config_hash, r.reason or ""]
    quality = st.record_scores(r)["quality"] if r.ok else math.nan
    machine = man.machine or {}
    row += [num(quality), c.label, c.variant or "", c.budget_unit, machine.get("cpu") or "",
            machine.get("cores") or "", (man.packages or {}).get("torch") or ""]
    return row


def _nan(v: float | None) -> float:
    return math.nan if v is None else v


def write_runs_csv(records: list[Record], path: Path) -> Path:
    """One row per record (every seed of every cell, skipped ones included): what the tables aggregate."""

    def write(fh: Any) -> None:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(RUNS_COLUMNS)
        for r in sorted(records, key=lambda r: r.id):
            w.writerow(_row(r))

    return atomic_write(path, write)


def _stated(row: dict[str, str]) -> dict[str, Any]:
    """What a runs.csv row says of its run's identity, typed as the record's cell holds it."""
    out: dict[str, Any] = {}
    for key, types in RUN_FIELDS.items():
        text = row.get(key) or ""
        if int in types:
            out[key] = _opt_int(text) if type(None) in types else int(text)
        else:
            out[key] = text or (None if type(None) in types else "")
    return out


def _opt_int(v: str | None) -> int | None:
    return None if v in ("", None) else int(float(v))  # type: ignore[arg-type]


def _experiment_cells(experiment: str | None) -> tuple[dict[str, Any], dict[tuple[Any, ...], Any]]:
    """The experiment file's cells by config hash and by the fields a runs.csv row states."""
    from bench.experiment import load_experiment

    if experiment is None:
        return {}, {}
    try:
        with contextlib.redirect_stderr(io.StringIO()):
            exp_cells = load_experiment(experiment).cells()
    except ValueError:
        exp_cells = []
    return {c.config_hash: c for c in exp_cells}, {run_key(c.key()): c for c in exp_cells}


def _cell(row: dict[str, str], known: Any) -> RunCell:
    from planners import PLANNERS
    from planners.plugins import PluginError

    try:
        cls = PLANNERS[row["planner"]] if row["planner"] in PLANNERS else None
    except PluginError:  # a broken plug-in: runs.csv says what the report needs
        cls = None
    train_map = row["train_map"] or None
    key = known.key() if known is not None else {}
    learns = bool(cls.learns) if cls is not None else train_map is not None
    unit = row.get("budget_unit") or (budget_unit(cls, known) if cls is not None and known is not None
                                      else ("agent-steps" if learns else "planner units"))
    return RunCell(planner=row["planner"], train_map=train_map, test_map=row["test_map"], uavs=int(row["uavs"]),
                   actions=int(row["actions"]), reward=row["reward"], seed=int(row["seed"]),
                   budget=_opt_int(row["budget"]), episodes=int(row["episodes"]),
                   label=row.get("label") or (cls.label if cls is not None else "") or row["planner"],
                   learns=learns, offline=bool(cls.offline) if cls is not None else False,
                   budget_unit=unit, recurrent=bool(cls.recurrent) if cls is not None else False,
                   settings=key.get("settings"), env=key.get("env"), variant=row.get("variant") or None)


def _manifest(row: dict[str, str]) -> Manifest:
    return Manifest(git={"commit": row["git_commit"] or None, "dirty": row["git_dirty"] == "True"},
                    started=row["started"], finished=row["finished"], backend=row["backend"],
                    jobs=_opt_int(row["jobs"]), threads=_opt_int(row["threads"]),
                    group_wall_s=float(row["group_wall_s"] or "nan"), group_cpu_s=float(row["group_cpu_s"] or "nan"),
                    machine={"cpu": row.get("cpu") or None, "cores": _opt_int(row.get("cores"))},
                    packages={"torch": row.get("torch") or None})


def load_runs_csv(path: str | Path, experiment: str | None = None) -> list[Record]:
    """Records rebuilt from a ``runs.csv``: cell, per-run metrics, trained steps and the manifest as far as
    the table holds them (no episodes); capabilities (and labels, budget units where older tables lack
    those columns) from the planner registry and the experiment file's cell of the same config hash."""
    cells, by_fields = _experiment_cells(experiment)
    recs = []
    with Path(path).open(newline="") as fh:
        for row in csv.DictReader(fh):
            stated = _stated(row)
            known = cells.get(row["config_hash"])
            # a hash written under an older definition of it (before map contents were hashed, say): the cell
            # of the same planner, maps, UAVs, actions, reward, budget, seed and episodes
            matched = known is None and run_key(stated) in by_fields
            known = known or by_fields.get(run_key(stated))
            metrics = {k: float(row[k]) for k in (*AGGREGATED, "quality") if row.get(k) not in ("", None)}
            info = {"trained_steps": _opt_int(row["trained_steps"])} if row.get("trained_steps") else {}
            recs.append(Record(id=row["id"], status=row["status"], config_hash=row["config_hash"],
                               cell=_cell(row, known), manifest=_manifest(row), metrics=metrics, info=info,
                               source="runs.csv", matched_by_fields=True if matched else None,
                               reason=row.get("reason") or None))
    return recs
