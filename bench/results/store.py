"""The records on disk: one JSON file per run, written atomically, read back with a check of each one.

Layout under ``OUT`` (default ``results/``)::

    OUT/runs/NAME/records/<run id>.json   one record per cell (written atomically: tmp file + rename)
    OUT/runs/NAME/.lock                   held by the one ``uavbench run`` working on the folder

Records are read back through :func:`load_records`, which checks each one's shape: a file that is not a
record (a JSON list, a record without ``config_hash`` or ``cell``, bare ``NaN``) is reported by path and
skipped, never counted. Records are written as strict JSON (non-finite numbers become ``null``).

One run at a time per records folder: the runner holds an ``fcntl`` lock on ``OUT/runs/NAME/.lock``
(:func:`run_lock`) while it works, so a second ``uavbench run`` on the same folder refuses at once (one
line, exit 2) instead of doing the same work and overwriting the first one's records.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any, TextIO

from bench.experiment.model import RUN_FIELDS
from bench.results.record import STATUSES, Record
from planners.atomic import write_text


def write_record(records_dir: Path, rec: Record) -> Path:
    """Write ``rec`` to ``records_dir/ID.json`` atomically, as strict JSON (no bare NaN)."""
    from planners.atomic import dumps

    records_dir.mkdir(parents=True, exist_ok=True)
    path = records_dir / f"{rec.id}.json"
    write_text(path, dumps(rec.to_json(), indent=1, sort_keys=True) + "\n")
    return path


def records_path(out: str | Path, experiment: str) -> Path:
    """Where the records of ``experiment`` (a name, or an experiment file's path) live under ``out``."""
    name = str(experiment)
    if name.endswith(".toml") or "/" in name:  # a file: its records are under the name it declares
        from bench.experiment import load_experiment

        name = load_experiment(name).name
    return Path(out) / "runs" / name / "records"


MAX_RECORD_BYTES = 64 << 20
#: what the runner, the reports and the studies read from a record's ``cell``: key -> accepted types (the run's
#: identity, a variant's name optional, then what the planner is)
_CELL: dict[str, tuple[type, ...]] = {
    **{k: t for k, t in RUN_FIELDS.items() if k != "variant"}, "label": (str,), "learns": (bool,),
    "offline": (bool,), "budget_unit": (str,)}


def refuse_constant(name: str) -> Any:
    raise ValueError(f"bare {name} (not strict JSON)")


def is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def check_record(rec: Any) -> str | None:
    """Why ``rec`` is not a record the reports can count (None: it is one)."""
    if not isinstance(rec, dict):
        return f"holds a JSON {type(rec).__name__}, not a record object"
    for key in ("id", "config_hash", "status"):
        if not isinstance(rec.get(key), str) or not rec.get(key):
            return f"no {key!r} (or not a string)"
    if rec["status"] not in STATUSES:
        return f"status {rec['status']!r} is not one of {', '.join(STATUSES)}"
    cell = rec.get("cell")
    if not isinstance(cell, dict):
        return "no 'cell' object"
    for key, types in _CELL.items():
        v = cell.get(key)
        if key not in cell or not isinstance(v, types) or (isinstance(v, bool) and bool not in types):
            return f"cell {key!r} is missing or not {' or '.join(t.__name__ for t in types)}"
    if not isinstance(cell.get("variant"), RUN_FIELDS["variant"]):
        return "cell 'variant' is not a string"
    if "settings" in cell and not isinstance(cell["settings"], dict):
        return "cell 'settings' is not an object"
    man = rec.get("manifest")
    if not isinstance(man, dict) or not isinstance(man.get("git"), dict):
        return "no 'manifest' object with a 'git' object"
    if rec["status"] == "ok":
        m = rec.get("metrics")
        if not isinstance(m, dict) or not m:
            return "status ok but no 'metrics' object"
        bad = sorted(k for k, v in m.items() if not is_number(v))
        if bad:
            return f"metric {bad[0]!r} is not a finite number ({m[bad[0]]!r})"
        mach = man.get("machine")
        if not isinstance(mach, dict) or "cpu" not in mach or "cores" not in mach:
            return "status ok but no manifest 'machine' (cpu, cores)"
        if not isinstance(man.get("packages"), dict):
            return "status ok but no manifest 'packages'"
    if "info" in rec and not isinstance(rec["info"], dict):
        return "'info' is not an object"
    return None


def load_records(records_dir: Path, stream: TextIO | None = None) -> list[Record]:
    """Every finished record in a folder (half-written temporary files are ignored). A file that is not a
    record (not strict JSON, a list, a record without ``config_hash`` or ``cell``, not a regular file) is
    reported on ``stream`` (stderr) by path and skipped: it is never counted, and its cell is run again."""
    from envs.maps import FileRefused, read_regular_file

    out = []
    for p in sorted(Path(records_dir).glob("*.json")):
        try:
            rec = json.loads(read_regular_file(p, MAX_RECORD_BYTES, "record file").decode("utf-8"),
                             parse_constant=refuse_constant)
            why = check_record(rec)
        except (FileRefused, UnicodeDecodeError, ValueError, RecursionError) as exc:
            why = f"not a JSON record ({str(exc).splitlines()[0][:120]})"
        except OSError as exc:
            why = f"cannot read ({exc.strerror or exc})"
        if why is not None:
            print(f"uavbench: warning: {p}: {why}; skipped", file=stream or sys.stderr)
            continue
        out.append(Record.from_json(rec))
    return out


class RunLocked(ValueError):
    """Another ``uavbench run`` holds the records folder (one line: the CLI exits 2)."""


@contextlib.contextmanager
def run_lock(folder: Path) -> Iterator[Path]:
    """Hold an exclusive lock on ``folder/.lock`` (``fcntl.flock``, released when the process ends, even by
    SIGKILL), or raise :class:`RunLocked` at once if another process holds it."""
    try:
        import fcntl
    except ImportError:  # not POSIX: no lock (the records stay atomic)
        yield folder
        return
    path = folder / ".lock"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(path, os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o644)
    except OSError as exc:
        raise ValueError(f"{folder}: cannot create the records folder ({exc.strerror or exc})") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip() or "?"
            raise RunLocked(f"{folder}: another uavbench run (pid {holder}) is working on these records; wait "
                            f"for it to finish, or use another --out") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield path
    finally:
        os.close(fd)  # releases the lock


def finished_hashes(records_dir: Path, stream: TextIO | None = None) -> set[str]:
    """Config hashes of the records that need no rerun (evaluated, or refused by their planner)."""
    return {r.config_hash for r in load_records(records_dir, stream) if r.status in ("ok", "skipped")}
