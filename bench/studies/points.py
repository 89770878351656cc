"""A study's records -> flat points (one per cell) -> series of mean and 95% CI over seeds per figure."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bench.results.aggregate import mean_ci
from bench.results.record import Record
from bench.results.store import load_records, records_path
from bench.studies.definitions import CURVE_BINS, PERCENT, Fig, Study
from bench.studies.variants import experiments
from planners.provenance import REPO

_SHAPES: dict[str, tuple[int, int]] = {}


def _map_shape(ref: str) -> tuple[int, int]:
    if ref not in _SHAPES:
        from envs.maps import load_map

        for cand in (ref, str(REPO / ref)):  # a relative path in a record is relative to the repository
            try:
                _SHAPES[ref] = load_map(cand).shape
                break
            except (ValueError, OSError):
                _SHAPES[ref] = (0, 0)
    return _SHAPES[ref]


def points(study: Study, out: str | Path, path: Path | None = None) -> tuple[list[dict[str, Any]], list[Record]]:
    """The study's finished records as flat points (one per cell), and the records themselves.

    Records of cells no longer in the study (an old budget, say) are left out, as in ``uavbench report``."""
    exps = experiments(study, path)
    groups: dict[str, set[str]] = {}
    labels: dict[str, str] = {}
    for group, exp in exps:
        for c in exp.cells():
            groups.setdefault(c.config_hash, set()).add(group)
            if group != "base" and c.config_hash not in labels:
                v = next(v for v in study.variants if v.group == group and all(
                    c.settings.get(k) == val for k, val in v.settings.items()))
                labels[c.config_hash] = v.label
    rec_dir = records_path(out, exps[0][1].name)
    recs = [r for r in load_records(rec_dir) if r.config_hash in groups] if rec_dir.is_dir() else []
    pts = [_point(r, groups[r.config_hash], labels) for r in recs if r.ok]
    return pts, recs


def _point(r: Record, g: set[str], labels: dict[str, str]) -> dict[str, Any]:
    """A finished record as a flat point: its cell, its metrics (floats) and what the figures draw."""
    from planners import PLANNERS
    from planners.settings import defaults_of

    c = r.cell
    settings = {**defaults_of(PLANNERS[c.planner].Settings), **(c.settings or {})}
    label = c.label if "base" in g else f"{c.label} ({labels.get(r.config_hash, '?')})"
    h, w = _map_shape(c.test_map)
    p: dict[str, Any] = {
        "planner": c.planner, "label": label, "learns": c.learns, "offline": c.offline,
        "train_map": c.train_map, "test_map": Path(c.test_map).stem, "uavs": c.uavs,
        "actions": c.actions, "reward": c.reward, "budget": c.budget, "seed": c.seed,
        "groups": g, "settings": settings, "budget_unit": c.budget_unit, "map_cells": h * w,
        "base_label": c.label,
        "series_reward": f"{c.label}, {c.reward}" if c.learns else c.label,
    }
    for k, v in (r.metrics or {}).items():
        p[k] = float(v)
    p["collisions"] = p.get("collisions_obstacle", 0.0) + p.get("collisions_uav", 0.0)
    p["once_s"] = p.get("plan_s", 0.0) + p.get("fit_s", 0.0)
    p["plans"] = p["once_s"] > 0  # a planner that spends time before it flies
    p["trained_steps"] = r.trained_steps
    p["curve"] = r.curve
    return p


def curve_points(metric: str, pts: list[dict[str, Any]], bins: int = CURVE_BINS) -> list[dict[str, Any]]:
    """One point per (record, span of training) from the records' training curves, at ``train_steps`` = the
    span's end: for an episode metric (``curve:episode_return``, ``curve:coverage``) the episode-weighted mean
    over the rollouts that ended in the span; for ``curve:wall_s`` the clock at the span's last rollout. The
    spans divide the longest training of the points into ``bins`` equal parts, so that seeds (whose episodes
    end in different rollouts) meet at the same x."""
    key = metric.split(":", 1)[1]
    longest = max((t for p in pts for t in p["curve"].get("timesteps", [])), default=0)
    if longest <= 0:
        return []
    width = longest / bins
    out = []
    for p in pts:
        c = p["curve"]
        vals = c.get(key, [])
        weights = c.get("episodes", [1] * len(vals)) if key != "wall_s" else [1] * len(vals)
        acc: dict[int, list[float]] = {}
        for t, n, v in zip(c.get("timesteps", []), weights, vals, strict=False):
            if v is None or not n:
                continue
            b = min(bins, max(1, math.ceil(t / width - 1e-9)))
            a = acc.setdefault(b, [0.0, 0.0])
            if key == "wall_s":
                a[:] = [float(v), 1.0]  # rollouts come in order: the last one of the span
            else:
                a[0] += n * v
                a[1] += n
        for b, (total, n) in acc.items():
            out.append({**p, "train_steps": int(round(b * width)), metric: total / n})
    return out


def matches(fig: Fig, p: dict[str, Any]) -> bool:
    """Whether the point is one ``fig`` draws: it matches one of ``fig.where`` (all of its fields equal)."""
    return not fig.where or any(all(p.get(k) == v for k, v in cond.items()) for cond in fig.where)


def _x_of(fig: Fig, p: dict[str, Any]) -> Any:
    if fig.x.startswith("setting:"):
        return p["settings"].get(fig.x.split(":", 1)[1])
    return p[fig.x]


@dataclass
class Series:
    panel: Any
    name: str
    learns: bool
    xs: list[Any] = field(default_factory=list)
    stats: list[tuple[float, float, list[int]]] = field(default_factory=list)  # mean, ci, seeds
    budgets: set[str] = field(default_factory=set)
    full: list[float] = field(default_factory=list)  # full-coverage rate of every point's records

    def full_note(self) -> str:
        """Steps are censored at the step limit when coverage is not full: say how often it was."""
        vals = [v for v in self.full if not math.isnan(v)]
        return f" [{100 * sum(vals) / len(vals):.0f}% of episodes full]" if vals else ""


def table(fig: Fig, pts: list[dict[str, Any]]) -> list[Series]:
    """Mean and 95% CI over seeds of ``fig.metric`` per (panel, series, x)."""
    if fig.metric.startswith("curve:"):
        pts = curve_points(fig.metric, [p for p in pts if p["learns"]])
    keep = [p for p in pts if ("base" in p["groups"] or p["groups"] & set(fig.groups))
            and matches(fig, p) and fig.metric in p and _x_of(fig, p) is not None]
    if fig.x == "budget":
        keep = [p for p in keep if p["learns"]]
    # axes that vary among the points but are not drawn (x, panel, series) go into the series name, so
    # that no point mixes two settings of the same seed
    drawn = {fig.x, fig.panels, fig.series}
    by_point: dict[tuple[Any, Any, Any], list[dict[str, Any]]] = {}
    for p in keep:
        by_point.setdefault((p[fig.series], p[fig.panels] if fig.panels else "", _x_of(fig, p)), []).append(p)
    extra: dict[Any, list[str]] = {p[fig.series]: [] for p in keep}
    for (sv, _, _), ps in by_point.items():  # an axis that takes two values at one point of a series
        for a in _AXES:
            if a not in drawn and a not in extra[sv] and len({_axis(p, a) for p in ps}) > 1:
                extra[sv].append(a)
    cells: dict[tuple[Any, str, Any], list[dict[str, Any]]] = {}
    for p in keep:
        panel = p[fig.panels] if fig.panels else ""
        name = ", ".join([str(p[fig.series]), *(f"{a}={_axis(p, a)}" for a in extra[p[fig.series]])])
        cells.setdefault((panel, name, _x_of(fig, p)), []).append(p)
    series: dict[tuple[Any, str], Series] = {}
    for (panel, name, x), ps in cells.items():
        s = series.setdefault((panel, name), Series(panel, name, bool(ps[0]["learns"])))
        s.full.extend(float(q.get("full_coverage_rate", math.nan)) for q in ps)
        vals = [float(q[fig.metric]) * (100 if fig.metric in PERCENT else 1) for q in ps]
        mean, ci = mean_ci(vals)
        s.xs.append(x)
        s.stats.append((mean, ci, sorted(q["seed"] for q in ps)))
        for q in ps:
            s.budgets.add("default" if q["budget"] is None else f"{q['budget']:,} {q['budget_unit']}")
    for s in series.values():
        order = sorted(range(len(s.xs)), key=lambda i: sortable(s.xs[i]))
        s.xs, s.stats = [s.xs[i] for i in order], [s.stats[i] for i in order]
    return sorted(series.values(), key=lambda s: (sortable(s.panel), not s.learns, s.name))


_AXES = ("train_map", "test_map", "uavs", "actions", "reward", "budget")


def _axis(p: dict[str, Any], a: str) -> Any:
    return p[a] if a != "budget" or p[a] is None else f"{p[a]:,}"


def sortable(v: Any) -> tuple[int, Any]:
    """A key that sorts numbers before text (an axis may hold both)."""
    return (0, v) if isinstance(v, int | float) else (1, str(v))
