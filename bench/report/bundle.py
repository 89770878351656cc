"""``uavbench export --format bundle``: one archive a reviewer takes away, from which ``uavbench report``
rebuilds the same tables on another machine.

The archive (``.tar.gz``, ``.tgz`` or ``.zip``, written atomically) holds one folder, the experiment's name::

    NAME/bundle.json            what is where, the sha256 of every file, the machine and package versions of
                                the export and of the records (their manifests)
    NAME/<experiment>.toml      the experiment file as it is
    NAME/maps/NN-<map>          every map it names: user files as they are, built-in and generated maps as text
    NAME/runs/NAME/records/     the records (absent where the report read runs.csv)
    NAME/tables/, figures/, REPORT.md   the report of these records, written into the bundle by the export

``uavbench report --out NAME`` on the unpacked folder reads ``bundle.json``: the experiment file beside it,
its map files from ``maps/`` (so a map named by an absolute path of the exporting machine resolves), the
records of the bundle, all of them (they were the current ones when it was written).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import tarfile
import tempfile
import zipfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from planners.atomic import atomic_write, dumps, write_text

BUNDLE_FILE = "bundle.json"
SCHEMA = 1
SUFFIXES = (".tar.gz", ".tgz", ".zip")


def _suffix(path: Path) -> str:
    name = path.name.lower()
    for s in SUFFIXES:
        if name.endswith(s):
            return s
    raise ValueError(f"{path}: a bundle is a {', '.join(SUFFIXES)} file")


def _map_refs(exp: Any) -> list[str]:
    """Every map reference the experiment names: its train and test maps, then planners' extra train maps."""
    refs = list(dict.fromkeys([*exp.train_maps, *exp.test_maps]))
    for spec in exp.planners:
        extra = spec.settings.get("train_maps")
        refs += [m for m in extra if isinstance(m, str) and m not in refs] if isinstance(extra, list) else []
    return refs


def _write_maps(exp: Any, root: Path) -> list[dict[str, str]]:
    """The maps' content under ``root/maps/``: one entry per map (its reference, file, kind)."""
    from envs.maps import MapError, load_map, map_file_bytes, map_file_of

    index = []
    for i, ref in enumerate(_map_refs(exp)):
        base = map_file_of(ref)
        stem = Path(base).name.replace(":", "_") or "map"
        try:
            given = map_file_bytes(ref)
            if given is not None:
                name, data, kind = f"{i:02d}-{stem}", given[1], "file"
            else:
                name, kind = f"{i:02d}-{stem}.txt", "builtin" if ":" not in base else "generated"
                data = load_map(base).to_text().encode()
        except MapError:  # a generator range of extra train maps: named by its reference alone
            continue
        (root / "maps").mkdir(exist_ok=True)
        (root / "maps" / name).write_bytes(data)
        index.append({"ref": base, "file": f"maps/{name}", "kind": kind})
    return index


def _measured_on(records: list[Any]) -> list[dict[str, Any]]:
    """The distinct machines and package versions the records state (their manifests)."""
    seen: dict[str, dict[str, Any]] = {}
    for r in records:
        m = r.manifest
        if m is None or not (m.machine or m.packages):
            continue
        entry = {"machine": {k: v for k, v in (m.machine or {}).items() if k != "host"},
                 "packages": m.packages or {}, "git": m.git or {}}
        seen.setdefault(json.dumps(entry, sort_keys=True), entry)
    return list(seen.values())


def write_bundle(experiment: str, out: str | Path, results: str | Path = "results",
                 records: str | Path | None = None) -> tuple[Path, dict[str, Any]]:
    """Write the bundle of ``experiment`` (its records under ``results``) to ``out``; its path and index."""
    from bench.experiment import load_experiment, resolve
    from bench.report import write_report
    from bench.results.inputs import read_inputs
    from bench.results.store import write_record
    from planners.provenance import git_commit, machine, package_versions

    out = Path(out)
    kind = _suffix(out)
    exp_path = resolve(experiment)
    exp = load_experiment(exp_path)
    inp = read_inputs(str(exp_path), results, records)
    with tempfile.TemporaryDirectory(prefix="uavbench-bundle-") as tmp:
        root = Path(tmp) / exp.name
        root.mkdir()
        (root / exp_path.name).write_bytes(exp_path.read_bytes())
        maps = _write_maps(exp, root)
        if inp.from_csv:
            source = root / "tables" / "runs.csv"
            source.parent.mkdir()
            source.write_bytes(inp.source.read_bytes())
        else:
            source = root / "runs" / exp.name / "records"
            for rec in inp.records:
                write_record(source, rec)
        write_report(str(exp_path), out=root, records=source)
        files = {p.relative_to(root).as_posix(): _sha256(p) for p in sorted(root.rglob("*")) if p.is_file()}
        index = {"schema": SCHEMA, "name": exp.name, "experiment": exp_path.name,
                 "records": source.relative_to(root).as_posix(), "maps": maps, "files": files,
                 "exported_on": {"machine": machine(), "packages": package_versions(), "git": git_commit()},
                 "measured_on": _measured_on(inp.records)}
        write_text(root / BUNDLE_FILE, dumps(index, indent=1) + "\n")
        atomic_write(out, lambda fh: _archive(root, fh, kind), binary=True)
    return out, index


def _archive(root: Path, fh: Any, kind: str) -> None:
    paths = sorted(p for p in root.rglob("*") if p.is_file())
    if kind == ".zip":
        with zipfile.ZipFile(fh, "w", zipfile.ZIP_DEFLATED) as z:
            for p in paths:
                z.write(p, f"{root.name}/{p.relative_to(root).as_posix()}")
        return
    with tarfile.open(fileobj=fh, mode="w:gz") as t:
        for p in paths:
            t.add(p, f"{root.name}/{p.relative_to(root).as_posix()}", recursive=False)


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


# ---- reading an unpacked bundle ---------------------------------------------------------------------------
@dataclass
class Bundle:
    """An unpacked bundle: its folder and index."""

    root: Path
    index: dict[str, Any]

    @property
    def experiment(self) -> str:
        return str(self.root / self.index["experiment"])

    @property
    def records(self) -> Path:
        return self.root / self.index["records"]

    def map_files(self) -> dict[str, bytes]:
        """The map files the experiment names, by reference, from the bundle's copies."""
        return {m["ref"]: (self.root / m["file"]).read_bytes() for m in self.index.get("maps", [])
                if m.get("kind") == "file"}


def open_bundle(folder: str | Path) -> Bundle | None:
    """The bundle unpacked in ``folder`` (None: ``folder`` holds no ``bundle.json``); ``ValueError`` (one line)
    when its index is unreadable or a file it lists is missing or changed."""
    root = Path(folder)
    path = root / BUNDLE_FILE
    if not path.is_file():
        return None
    try:
        index = json.loads(path.read_text())
        if index.get("schema") != SCHEMA or not isinstance(index.get("files"), dict):
            raise ValueError(f"schema {index.get('schema')!r}, this uavbench reads {SCHEMA}")
    except (ValueError, AttributeError, OSError) as exc:
        raise ValueError(f"{path}: not a uavbench bundle index: {exc}") from None
    for name, digest in index["files"].items():  # what the report reads; tables and figures it rewrites
        if not (name.startswith(("maps/", "runs/")) or name in (index.get("experiment"), index.get("records"))):
            continue
        f = root / name
        if not f.is_file():
            raise ValueError(f"{path}: {name} is listed but missing from the bundle")
        if _sha256(f) != digest:
            raise ValueError(f"{f}: changed since the bundle was written (sha256 differs)")
    return Bundle(root, index)


@contextmanager
def bundle_maps(bundle: Bundle) -> Iterator[None]:
    """Within the block, the experiment's map files are read from the bundle."""
    from envs.maps import provided_maps

    with provided_maps(bundle.map_files()):
        yield


def cmd_export(args: argparse.Namespace) -> int:
    """``uavbench export``: a bundle here, the other formats in :mod:`bench.export`."""
    from bench import export

    if args.format != "bundle":
        return export.cmd_export(args)
    out = args.out or str(Path(args.results) / "export" / f"{Path(args.experiment).stem}.tar.gz")
    path, index = write_bundle(args.experiment, out, args.results, args.records)
    n_rec = sum(1 for f in index["files"] if f.startswith("runs/"))
    print(f"wrote {path} ({len(index['files']) + 1} files: {n_rec} records, {len(index['maps'])} maps, "
          f"{sum(1 for f in index['files'] if f.startswith('tables/'))} tables, "
          f"{sum(1 for f in index['files'] if f.startswith('figures/'))} figures)")
    return 0


def add_export(e: argparse.ArgumentParser) -> None:
    """``uavbench export``'s options: :func:`bench.export.add_export`'s, with the bundle among the formats."""
    from bench import export

    export.add_export(e, (*export.FORMATS, "bundle"))
    e.set_defaults(func=cmd_export)
