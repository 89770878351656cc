"""STUDIES.md: one section per study (its provenance and one line per figure), and the figures it links."""

from __future__ import annotations

from pathlib import Path

from bench.results.aggregate import summarise
from bench.results.record import Record
from bench.results.store import records_path
from bench.studies.definitions import STUDIES, Study, StudyError
from bench.studies.plot import draw, write_csv
from bench.studies.points import points, table
from bench.studies.summary import summary
from planners.atomic import write_text

_VARIANTS = " and its variants in bench/studies/definitions.py"


def provenance(recs: list[Record]) -> dict[str, str]:
    """What a study's section states: its records, seeds, commits, hardware, span and episodes."""
    p = summarise(recs)
    return {"records": f"{p.finished} finished ({len(recs) - p.finished} skipped)", "seeds": str(p.seeds),
            "commit": ", ".join(sorted(p.commits)) or "?", "hardware": "; ".join(sorted(p.machines)) or "?",
            "span": f"{'?' if p.started is None else p.started} to {'?' if p.ended is None else p.ended} UTC",
            "episodes": "/".join(sorted(str(e) for e in p.episodes)) or "?"}


def write_study(study: Study, out: str | Path = "results", path: Path | None = None) -> list[Path]:
    """Every figure of ``study`` (PNG + CSV under OUT/figures/) and its section of OUT/STUDIES.md (which
    ``uavbench report`` reads into REPORT.md; nothing here writes REPORT.md)."""
    out = Path(out)
    pts, recs = points(study, out, path)
    if not pts:
        raise StudyError(f"{study.name}: no finished records under {records_path(out, study.name)} "
                         f"(run `uavbench studies run {study.name} --out {out}` first)")
    prov = provenance(recs)
    line = f"{study.name}: {prov['records']} records, seeds {prov['seeds']}, {prov['hardware']}, {prov['span']}"
    written: list[Path] = []
    lines = [f"## {study.name}", "",
             f"From `{(path or study.path).name}`{_VARIANTS if study.variants else ''}"
             f": {prov['records']} records in `runs/{study.name}/records/`, seeds {prov['seeds']}, "
             f"{prov['episodes']} evaluation episodes per seed; measured {prov['span']} on {prov['hardware']}, "
             f"git {prov['commit']}.", ""]
    skipped = sorted({f"{r.cell.planner}: {r.reason or ''}" for r in recs if r.status == "skipped"})
    for s in skipped:
        lines.append(f"- skipped: {s}")
    if skipped:
        lines.append("")
    for fig in study.figures:
        rows = table(fig, pts)
        png, data = out / "figures" / f"{fig.stem}.png", out / "figures" / f"{fig.stem}.csv"
        if rows:
            written += [draw(fig, rows, png, line), write_csv(fig, rows, data)]
            lines += [f"- {summary(fig, rows)} [png](figures/{png.name}), [csv](figures/{data.name})"]
        else:
            lines += [f"- {summary(fig, rows)}"]
    if not study.figures:
        lines.append("- (no figures are defined for this study in bench/studies/definitions.py)")
    lines.append("")
    written.append(update_section(out / "STUDIES.md", study.name, "\n".join(lines)))
    return written


_HEAD = ("# The studies (paper Figs 5-20, and beyond)\n\n"
         "Written by `uavbench studies figures` from the run records (`make figures` runs every study, then "
         "this). Each line states what the figure shows, with mean ± 95% CI half-width over seeds, and the "
         "paper's statement beside it; the paper's figures carry no numbers, so only directions can be compared. "
         "Budgets are far below the paper's 1020-minute training, so the learners' levels are not the paper's.\n")


def update_section(path: Path, name: str, body: str) -> Path:
    """Replace (or add) the section of study ``name`` in STUDIES.md, keeping the others, in STUDIES order."""
    sections: dict[str, str] = {}
    if path.exists():
        text = path.read_text()
        for chunk in text.split("<!-- study:")[1:]:
            key, _, rest = chunk.partition(" -->\n")
            sections[key] = rest.split(f"<!-- /study:{key} -->")[0]
    sections[name] = body.rstrip("\n") + "\n"
    order = [n for n in STUDIES if n in sections] + sorted(n for n in sections if n not in STUDIES)
    doc = _HEAD + "".join(f"\n<!-- study:{n} -->\n{sections[n]}<!-- /study:{n} -->\n" for n in order)
    return write_text(path, doc)
