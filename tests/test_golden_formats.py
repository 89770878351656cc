"""Golden files of the result formats: records, runs.csv, the report's tables, REPORT.md and the export.

``tests/golden/tiny.toml`` (non-learners, 2 seeds, E1 and E2: seconds) is run and reported in a temporary
folder; every record, table and REPORT.md is compared with ``tests/golden/out/`` after masking what depends
on the clock or the machine (timings, the manifest's provenance, hardware lines). The golden files were
written by the code before its restructure into envs, planners and bench, so this test proves the formats
did not change.

Regenerate (only when a format changes on purpose)::

    uavbench run tests/golden/tiny.toml --out /tmp/g --jobs 1 && uavbench report tests/golden/tiny.toml --out /tmp/g
    uavbench export tests/golden/tiny.toml --results /tmp/g
    python tests/test_golden_formats.py /tmp/g
"""

from __future__ import annotations

import csv
import io
import json
import re
import sys
from pathlib import Path

GOLDEN = Path(__file__).parent / "golden"
REPO = GOLDEN.parents[1]
EXPERIMENT = GOLDEN / "tiny.toml"
MASK = "<masked>"
#: metrics and info fields measured by the clock
_TIMED = ("decision_ms", "plan_s", "fit_s")
#: manifest fields that do not depend on the clock, the machine or the checkout
_MANIFEST_KEPT = ("config_hash", "seed", "budget", "backend", "jobs")
_CSV_TIMED = re.compile(r"(^|_)(ms|s|wall|cpu|seconds|time|started|finished)($|_)|decision|fit|plan_s|commit|"
                        r"git|threads|cores|torch|training|train_steps_per_s")
_MD_TIMED = re.compile(r"\((ms|s)\)|time|Training|Decision|Planning")
_MD_LINES = re.compile(r"^(- )?(Hardware:|Measured between)")


def _record(text: str) -> str:
    d = json.loads(text)
    d.pop("timings", None)
    d["manifest"] = {k: v for k, v in d.get("manifest", {}).items() if k in _MANIFEST_KEPT}
    for k in _TIMED:
        if k in d.get("metrics", {}):
            d["metrics"][k] = MASK
    return json.dumps(d, indent=1, sort_keys=True) + "\n"


def _csv(text: str) -> str:
    rows = list(csv.reader(io.StringIO(text)))
    if not rows:
        return ""
    timed = {i for i, h in enumerate(rows[0]) if _CSV_TIMED.search(h)}
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(rows[0])
    for r in rows[1:]:
        w.writerow([MASK if i in timed else v for i, v in enumerate(r)])
    return buf.getvalue()


def _markdown(text: str) -> str:
    out: list[str] = []
    timed: set[int] | None = None  # the masked columns of the table being read (None: not in a table)
    for line in text.splitlines():
        if not line.startswith("|"):
            timed = None
            out.append(MASK if _MD_LINES.search(line) else line)
            continue
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if timed is None:  # the header
            timed = {i for i, c in enumerate(cells) if _MD_TIMED.search(c)}
            out.append(line)
        elif set(line) <= set("|-: "):
            out.append(line)
        else:
            out.append("| " + " | ".join(MASK if i in timed else c for i, c in enumerate(cells)) + " |")
    return "\n".join(out) + "\n"


def normalised(out: Path) -> dict[str, str]:
    """Relative path -> masked content of every record, table and REPORT.md under ``out``."""
    files: dict[str, str] = {}
    for p in sorted((out / "runs" / "tiny" / "records").glob("*.json")):
        files[f"records/{p.name}"] = _record(p.read_text())
    for p in sorted((out / "tables").glob("*")):
        files[f"tables/{p.name}"] = _csv(p.read_text()) if p.suffix == ".csv" else _markdown(p.read_text())
    # the report names the experiment file by its absolute path: the checkout's place is not a format
    files["REPORT.md"] = _markdown((out / "REPORT.md").read_text().replace(str(REPO), "<repo>"))
    export = out / "export" / "tiny.marl-eval.json"
    if export.exists():  # per-episode values and names only: nothing to mask
        files["export/tiny.marl-eval.json"] = export.read_text()
    return files


def write_golden(out: Path) -> None:
    dest = GOLDEN / "out"
    for rel, text in normalised(out).items():
        (dest / rel).parent.mkdir(parents=True, exist_ok=True)
        (dest / rel).write_text(text)


def test_formats_match_the_golden_files(tmp_path: Path) -> None:
    from bench.cli import main

    assert main(["run", str(EXPERIMENT), "--out", str(tmp_path), "--jobs", "1"]) == 0
    assert main(["report", str(EXPERIMENT), "--out", str(tmp_path)]) == 0
    assert main(["export", str(EXPERIMENT), "--results", str(tmp_path)]) == 0
    got = normalised(tmp_path)
    want = {str(p.relative_to(GOLDEN / "out")): p.read_text() for p in sorted((GOLDEN / "out").rglob("*"))
            if p.is_file()}
    assert sorted(got) == sorted(want)
    for rel in want:
        assert got[rel] == want[rel], rel


if __name__ == "__main__":
    write_golden(Path(sys.argv[1]))
