"""The one line per figure: what the data shows per series, beside the paper's statement."""

from __future__ import annotations

import math
from typing import Any

from bench.studies.definitions import METRIC_LABELS, Fig
from bench.studies.plot import x_label
from bench.studies.points import Series, sortable


def _fmt(v: float) -> str:
    if math.isnan(v):
        return "—"
    return f"{v:.3g}" if abs(v) < 1000 else f"{v:,.0f}"


def _trend(s: Series) -> tuple[str, bool]:
    """The direction from the first to the last point along x (rises / falls / same), and whether the change
    is larger than the wider of the two 95% CI half-widths (a 10x rise with wide CIs is still a rise)."""
    (m0, c0, _), (m1, c1, _) = s.stats[0], s.stats[-1]
    tol = max(0.0 if math.isnan(c0) else c0, 0.0 if math.isnan(c1) else c1)
    word = "rises" if m1 > m0 else "falls" if m1 < m0 else "same"
    return word, abs(m1 - m0) > tol


def _panel(fig: Fig, panel: Any) -> str:
    return str(panel) if isinstance(panel, str) else f"{fig.panels}={panel}"


def summary(fig: Fig, rows: list[Series]) -> str:
    """One line: what the data shows per series, and how it compares with the paper's statement."""
    if not rows:
        return f"**{fig.paper}** `{fig.stem}`: no records to draw."
    parts: list[str] = []
    agree: list[str] = []
    weak: list[str] = []  # the paper's direction, but within the CI
    differ: list[str] = []
    if fig.kind == "bar":  # per category, the series side by side (what the bars compare)
        for panel in dict.fromkeys(s.panel for s in rows):
            here = [s for s in rows if s.panel == panel]
            cats = sorted({x for s in here for x in s.xs}, key=sortable)
            for x in cats:
                vals = [(s.name, s.stats[s.xs.index(x)]) for s in here if x in s.xs]
                where = f"{_panel(fig, panel)}, " if fig.panels else ""
                parts.append(f"{where}{x}: " + ", ".join(f"{name} {_fmt(m)}±{_fmt(c)}" for name, (m, c, _) in vals))
            if fig.metric == "steps":
                parts.append("full-coverage episodes: " + ", ".join(f"{s.name}{s.full_note()}" for s in here))
            if len(here) == 1 and len(here[0].xs) > 1:
                s0 = here[0]
                parts.append(f"{s0.name} highest at {s0.xs[max(range(len(s0.xs)), key=lambda i: s0.stats[i][0])]}")
    for s in rows if fig.kind != "bar" else []:
        where = f"{_panel(fig, s.panel)}: " if fig.panels else ""
        if len(s.xs) < 2:
            parts.append(f"{where}{s.name} {s.xs[0]} {_fmt(s.stats[0][0])}±{_fmt(s.stats[0][1])}")
            continue
        t, clear = _trend(s)
        (m0, c0, _), (m1, c1, _) = s.stats[0], s.stats[-1]
        shown = t if clear else f"{t} (within the 95% CI)"
        parts.append(f"{where}{s.name} {shown}, {_fmt(m0)}±{_fmt(c0)} → {_fmt(m1)}±{_fmt(c1)} ({x_label(fig)} "
                     f"{s.xs[0]} → {s.xs[-1]}){s.full_note() if fig.metric == 'steps' else ''}")
        if fig.expect and s.learns:
            if t == fig.expect:
                (agree if clear else weak).append(f"{where}{s.name}")
            else:
                differ.append(f"{where}{s.name}")
    n = max((len(st[2]) for s in rows for st in s.stats), default=0)
    budgets = sorted({b for s in rows if s.learns for b in s.budgets},
                     key=lambda b: (len(b.split()[0]), b))  # 96 before 192 before 1,024
    verdict = ""
    if fig.expect and (agree or weak or differ):
        verdict = (f" Paper's direction ({fig.expect}): " +
                   "; ".join(([f"holds for {', '.join(agree)}"] if agree else []) +
                             ([f"same direction but within the CI for {', '.join(weak)}"] if weak else []) +
                             ([f"does not hold for {', '.join(differ)}"] if differ else [])) + ".")
    if fig.kind == "line":  # learners side by side at the largest x they share
        for panel in dict.fromkeys(s.panel for s in rows):
            here = [s for s in rows if s.learns and s.panel == panel and len(s.xs) > 0]
            if len(here) < 2:
                continue
            last = max((s.xs[-1] for s in here), key=sortable)
            at = sorted(((s.stats[-1], s.name) for s in here if s.xs[-1] == last), key=lambda t: -t[0][0])
            if len(at) >= 2:
                where = f" ({_panel(fig, panel)})" if fig.panels else ""
                verdict += (f" At {x_label(fig)} {last}{where}, highest first: " +
                            ", ".join(f"{name} {_fmt(m)}±{_fmt(c)}" for (m, c, _), name in at) + ".")
    budget = f" Learner budget: {'; '.join(budgets)}." if budgets else ""
    metric = METRIC_LABELS.get(fig.metric, fig.metric).replace("\n", " ")
    return (f"**{fig.paper}** `{fig.stem}` ({metric}, up to {n} seeds): "
            f"{'; '.join(parts)}. Paper: {fig.claim}.{verdict}{budget}")
