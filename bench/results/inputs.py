"""What a report or an export reads: an experiment's current records, from their folder or from runs.csv."""

from __future__ import annotations

import contextlib
import io
from dataclasses import dataclass
from pathlib import Path

from bench.results.record import Record
from bench.results.runs_csv import load_runs_csv
from bench.results.store import load_records, records_path


@dataclass
class Inputs:
    """What a report or an export reads: the current records, how many stale ones were left out, from where."""

    records: list[Record]
    stale: int
    source: Path
    from_csv: bool

    @property
    def matched_by_fields(self) -> int:
        return sum(1 for r in self.records if r.matched_by_fields)


def current_hashes(experiment: str) -> set[str] | None:
    """Config hashes of the experiment file as it is now (None if it does not load): records of cells the
    file no longer has (an old budget, say) stay on disk for resuming but are left out of the report."""
    from bench.experiment import load_experiment

    try:
        with contextlib.redirect_stderr(io.StringIO()):
            return {c.config_hash for c in load_experiment(experiment).cells()}
    except ValueError:
        return None


def read_inputs(experiment: str, out: str | Path = "results", records: str | Path | None = None,
                current: bool = True) -> Inputs:
    """``OUT/runs/EXPERIMENT/records`` (or ``records``: a folder of records or a ``runs.csv``; without either,
    ``OUT/tables/runs.csv``), less the records of cells the experiment file no longer has (unless
    ``current`` is false: a bundle's records are those that were current when it was written)."""
    out = Path(out)
    src = Path(records) if records else records_path(out, experiment)
    from_csv = src.is_file() and src.suffix == ".csv"
    if not records and not src.is_dir() and (out / "tables" / "runs.csv").is_file():
        src, from_csv = out / "tables" / "runs.csv", True  # the records are not committed; their table is
    if from_csv:
        recs = load_runs_csv(src, experiment)
    elif src.is_dir():
        recs = load_records(src)
    else:
        raise ValueError(f"{src}: no records (run `uavbench run {experiment} --out {out}` first)")
    hashes = current_hashes(experiment) if current else None
    stale = [r for r in recs if hashes is not None and r.config_hash not in hashes and not r.matched_by_fields]
    gone = {id(r) for r in stale}
    recs = [r for r in recs if id(r) not in gone]
    if not any(r.ok for r in recs):
        raise ValueError(f"{src}: no finished records")
    return Inputs(recs, len(stale), src, from_csv)
