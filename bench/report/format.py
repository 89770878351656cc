"""A report's table (markdown and CSV) and its numbers: ``mean ± half`` (t) or ``mean [lo, hi]`` (bootstrap)."""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from bench.results.aggregate import Estimate
from bench.results.runs_csv import num
from planners.atomic import atomic_write, write_text


def _decimals(mean: float, digits: int, fixed: int | None) -> int:
    if fixed is not None:
        return fixed
    mag = math.floor(math.log10(abs(mean))) if mean else 0
    return max(0, digits - 1 - mag)


def fmt(mean: float, ci: float, digits: int = 3, scale: float = 1.0, fixed: int | None = None) -> str:
    """``mean ± ci``: ``fixed`` decimals, or ``digits`` significant digits for the mean (ci to match)."""
    if math.isnan(mean):
        return "—"
    mean, ci = mean * scale, ci * scale
    fixed = _decimals(mean, digits, fixed)
    m = f"{mean:.{fixed}f}"
    return f"{m} ± n/a" if math.isnan(ci) else f"{m} ± {ci:.{fixed}f}"


def fmt_est(e: Estimate, digits: int = 3, scale: float = 1.0, fixed: int | None = None) -> str:
    """``mean ± half`` for a t interval, ``mean [lo, hi]`` for a bootstrap one (same decimals)."""
    if e.half is not None:
        return fmt(e.mean, e.half, digits, scale, fixed)
    if math.isnan(e.mean):
        return "—"
    mean, lo, hi = e.mean * scale, e.lo * scale, e.hi * scale
    fixed = _decimals(mean, digits, fixed)
    m = f"{mean:.{fixed}f}"
    return f"{m} [n/a]" if math.isnan(lo) else f"{m} [{lo:.{fixed}f}, {hi:.{fixed}f}]"


def est_cols(prefix: str, method: str) -> list[str]:
    """CSV columns of one estimate: ``_mean, _ci95`` (t half-width) or ``_mean, _ci95_lo, _ci95_hi``."""
    if method == "t":
        return [f"{prefix}_mean", f"{prefix}_ci95"]
    return [f"{prefix}_mean", f"{prefix}_ci95_lo", f"{prefix}_ci95_hi"]


def est_csv(e: Estimate, scale: float = 1.0) -> list[str]:
    """The CSV cells of one estimate (:func:`est_cols`)."""
    if e.half is not None:
        return [num(scale * e.mean), num(scale * e.half)]
    return [num(scale * e.mean), num(scale * e.lo), num(scale * e.hi)]


def paper_text(v: float | None, fixed: int | None = None) -> str:
    """The paper's figure beside ours (— where it has none)."""
    if v is None:
        return "—"
    return f"{v:.{fixed}f}" if fixed is not None else f"{v:g}"

def paper_num(v: float) -> str:
    """A paper's figure or an agent-steps rate: whole, with thousands separators (— for nan)."""
    return "—" if math.isnan(v) else f"{v:,.0f}"


@dataclass
class Table:
    """One table: markdown cells (``header``, ``rows``), CSV cells (``csv_header``, ``csv_rows``), a caption."""

    name: str
    title: str
    caption: list[str]
    header: list[str]
    rows: list[list[str]]
    csv_header: list[str]
    csv_rows: list[list[Any]]

    def markdown(self) -> str:
        lines = [f"### {self.title}", ""] + [f"{c}  " for c in self.caption] + [""]
        if not self.rows:
            lines.append("_No records for this table yet._")
            return "\n".join(lines) + "\n"
        lines.append("| " + " | ".join(self.header) + " |")
        lines.append("|" + "|".join("---" if i == 0 else "---:" for i in range(len(self.header))) + "|")
        lines += ["| " + " | ".join(r) + " |" for r in self.rows]
        return "\n".join(lines) + "\n"

    def write(self, tables_dir: Path) -> list[Path]:
        md, cs = tables_dir / f"{self.name}.md", tables_dir / f"{self.name}.csv"
        write_text(md, self.markdown())

        def rows(fh: Any) -> None:
            w = csv.writer(fh, lineterminator="\n")
            w.writerow(self.csv_header)
            w.writerows(self.csv_rows)

        atomic_write(cs, rows)
        return [cs, md]
