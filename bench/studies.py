"""The paper's studies (Figs 5-20) and two of ours: run them, then draw each as a PNG with its data as CSV.

A study is an experiment file ``bench/experiments/study_*.toml`` (the ordinary schema, runnable with
``uavbench run``) plus an entry of :data:`STUDIES` here that says

- which **variants** to run beside the file's planners: the same planner table with some settings changed
  (PPO decentralized, one value of a one-factor sweep, PPO with a new generated map every episode). An experiment
  holds one table per planner, so each variant is expanded into an experiment of its own with the *same
  name*: all of a study's records share one folder, and a variant cell equal to a base cell (the centre of
  a sweep) has the same config hash and runs once;
- which **figures** to draw from the records: what is on x and y, one line (or bar) per what, one panel per
  what, the paper's statement, and the expected direction, from which the one-line summary is written.

Outputs, under ``OUT`` (default ``results/``)::

    OUT/runs/STUDY/records/*.json          the runner's records (``uavbench studies run``)
    OUT/figures/figNN_*.png, .csv          every figure and its data: mean and 95% CI over seeds per point
    OUT/STUDIES.md                         one section per study: provenance, and one line per figure

Every value is the mean over seeds of each seed's mean over its evaluation episodes, with the half-width of
the 95% Student-t confidence interval over seeds (:func:`bench.report.mean_ci`); every line is written from
the records (nothing typed in), and says the budget. Files are written atomically (temporary file, rename).

Commands::

    uavbench studies list                          studies, their cells, trainings and estimated cost
    uavbench studies run [STUDY ...] [--jobs N]    run (resumable: finished cells are skipped)
    uavbench studies figures [STUDY ...]           figures, CSVs and STUDIES.md from the records
    uavbench studies maps                          (re)write the generated map files the studies use
    uavbench genmap --size 16 --seed 3 --out FILE  one random connected map (envs.maps.random_map)

``python -m bench.studies ARGS`` is ``uavbench studies ARGS``.
"""

from __future__ import annotations

import argparse
import copy
import csv
import dataclasses
import io
import math
import sys
import textwrap
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bench import cli
from bench.atomic import atomic_write, write_bytes, write_text
from bench.experiment import EXPERIMENTS_DIR, Experiment, ExperimentError, parse_experiment
from bench.report import mean_ci, refresh_studies_section
from bench.results.provenance import REPO
from bench.runner import load_records, records_path
from bench.runner_cli import add_run_args

MAPS_DIR = EXPERIMENTS_DIR / "maps"
#: generated maps the studies use: (file name, height, width, seed); `uavbench studies maps` rewrites them
MAPS: tuple[tuple[str, int, int, int], ...] = (
    # held out: seeds no training names (per-episode maps draw theirs from 2^31)
    ("random12x12_s1001.txt", 12, 12, 1001), ("random12x12_s1002.txt", 12, 12, 1002),
    ("random12x12_s1003.txt", 12, 12, 1003), ("random16x16_s1004.txt", 16, 16, 1004),
    # time against map size
    ("random8x8_s7.txt", 8, 8, 7), ("random12x12_s7.txt", 12, 12, 7), ("random16x16_s7.txt", 16, 16, 7),
    ("random24x24_s7.txt", 24, 24, 7), ("random32x32_s7.txt", 32, 32, 7),
)

#: agent-steps per second per worker (1 torch thread, 2 jobs on the 2-core machine): the median fit rate of
#: the study records of 2026-12-13 (ppo 2,750, recurrent_ppo 2,060; a2c and pg scaled from paper.toml's
#: ratios), rounded down; only for `studies list` estimates
RATES = {"ppo": 2500.0, "a2c": 4000.0, "pg": 3000.0, "recurrent_ppo": 1800.0}
#: the recipe's network (15x15 window, 8-16-16 CNN; docs/rl.md) trains ~2x faster per agent-step: session 5's
#: rerun of study_learning, study_lstm and study_uavs with it took 22.5 min with 2 jobs, evaluation included,
#: where :data:`RATES` estimated 43 min of training alone
RECIPE_SPEEDUP = 2.0


def _rate(planner: str, settings: dict[str, Any]) -> float:
    small = int(settings.get("ego_radius", 11)) <= 7 and list(settings.get("channels", [16, 32, 32])) == [8, 16, 16]
    return RATES.get(planner, 500.0) * (RECIPE_SPEEDUP if small else 1.0)

METRIC_LABELS = {
    "coverage": "coverage %", "steps": "steps to full coverage\n(censored at the step limit)",
    "episode_return": "evaluation reward\n(episode return, all UAVs)",
    "collisions": "collisions per episode\n(obstacle + UAV, all UAVs)", "fit_s": "training time (s)",
    "decision_ms": "time per joint decision (ms)", "once_s": "planning + preparation time per plan (s)",
    "full_coverage_rate": "full-coverage episodes %",
    "curve:episode_return": "training reward\n(episode return, all UAVs)",
    "curve:coverage": "training coverage %", "curve:wall_s": "training time (s)",
}
PERCENT = {"coverage", "full_coverage_rate", "curve:coverage"}
#: a ``curve:`` metric is read from the training curve in the record (``info["curve"]``, one entry per rollout
#: in which episodes ended), binned over the training into this many equal spans of agent-steps
CURVE_BINS = 12


class StudyError(ValueError):
    """A study that cannot be run or drawn; one line."""


# ---- what a study is ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Variant:
    """A planner table of the study file run again with ``settings`` changed (``group`` names the set)."""

    group: str
    planner: str
    settings: dict[str, Any]
    label: str


@dataclass(frozen=True)
class Fig:
    """One figure: ``metric`` against ``x``, one series per ``series``, one panel per ``panels``."""

    stem: str
    paper: str
    title: str
    metric: str
    x: str
    series: str = "label"
    panels: str | None = None
    kind: str = "line"  # line (with a 95% CI band) or bar (with 95% CI error bars)
    groups: tuple[str, ...] = ()  # variant groups drawn beside the base runs
    where: Callable[[dict[str, Any]], bool] | None = None
    claim: str = ""  # what the paper says (its figures carry no numbers)
    expect: str | None = None  # rises | falls: the paper's direction along x, for learner series
    logx: bool = False
    logy: bool = False


@dataclass(frozen=True)
class Study:
    name: str
    figures: tuple[Fig, ...]
    variants: tuple[Variant, ...] = ()
    file: str = ""  # the study file, when it is not bench/experiments/NAME.toml

    @property
    def path(self) -> Path:
        return Path(self.file) if self.file else EXPERIMENTS_DIR / f"{self.name}.toml"


def _learner(p: dict[str, Any]) -> bool:
    return bool(p["learns"])


def _sweep(setting: str, values: Sequence[Any]) -> tuple[Variant, ...]:
    return tuple(Variant(setting, "ppo", {setting: v}, f"{setting}={v}") for v in values)


SWEEPS: dict[str, tuple[Any, ...]] = {
    "ent_coef": (0.0, 0.003, 0.03, 0.1), "clip_range": (0.1, 0.3, 0.4),
    "learning_rate": (1e-4, 2e-4, 1e-3, 2e-3), "gamma": (0.9, 0.95, 0.999),
    "batch_size": (256, 512, 3072), "n_steps": (16, 32, 128, 256),
}
_SWEEP_FIGS = (("fig14", "ent_coef", "Fig 14", "entropy coefficient"),
               ("fig15", "clip_range", "Fig 15", "clip range"),
               ("fig16", "learning_rate", "Fig 16", "learning rate"),
               ("fig17", "gamma", "Fig 17", "discount factor"),
               ("fig18a", "batch_size", "Fig 18", "minibatch size"),
               ("fig18b", "n_steps", "Fig 18", "horizon (n_steps per copy and rollout)"))
_SWEEP_CLAIM = ("the paper shows the effect of the {what} on PPO's reward during training and states the "
                "trade-off, without numbers or a best value")

STUDIES: dict[str, Study] = {s.name: s for s in (
    Study("study_uavs", (
        Fig("fig05_coverage_vs_uavs", "Fig 5", "Coverage against the number of UAVs (E1)", "coverage", "uavs",
            where=lambda p: p["test_map"] == "E1",
            claim="efficiency rises towards 100% with more UAVs", expect="rises"),
        Fig("fig11_steps_vs_uavs", "Fig 11", "Steps against the number of UAVs", "steps", "uavs",
            panels="test_map", claim="more UAVs finish the search in fewer steps", expect="falls"),
        Fig("fig12_reward_vs_uavs", "Fig 12", "Evaluation reward against the number of UAVs (PPO)",
            "episode_return", "uavs", panels="test_map", where=lambda p: p["planner"] == "ppo",
            claim="the mean reward usually rises with more UAVs", expect="rises"),
        Fig("fig13_coverage_vs_uavs_maps", "Fig 13", "Coverage against the number of UAVs on E1, E2, E3",
            "coverage", "uavs", panels="test_map",
            claim="coverage rises with the UAVs and is lower on E2 and E3 than on E1", expect="rises"),
        Fig("fig20_lstm_reward_vs_uavs", "Fig 20", "Evaluation reward of PPO + LSTM against the number of UAVs",
            "episode_return", "uavs", panels="test_map", where=lambda p: p["planner"] == "recurrent_ppo",
            claim="the LSTM policy's reward against the UAVs (reward rises with more UAVs)", expect="rises"),
    )),
    Study("study_rewards", (
        Fig("fig06_collisions_vs_uavs_rewards", "Fig 6", "Collisions against the number of UAVs per reward (E1)",
            "collisions", "uavs", series="series_reward",
            where=lambda p: p["learns"] or p["reward"] == "T3",  # the random planner ignores the reward
            claim="T2 and T3 need fewer corrections (collisions) than T1: they carry a collision penalty"),
    )),
    Study("study_learning", (
        Fig("fig07_learning_curves", "Fig 7", "Learning curves on E1: training reward against agent-steps",
            "curve:episode_return", "train_steps",
            claim="A3C reaches a higher reward than PPO; PPO reaches a large reward very early", expect="rises"),
        Fig("fig07b_learning_coverage", "Fig 7", "Learning curves on E1: training coverage against agent-steps",
            "curve:coverage", "train_steps", claim="(companion of Fig 7: coverage instead of reward)",
            expect="rises"),
        Fig("fig07c_final_evaluation", "Fig 7", "After training: evaluation coverage on E1 (deterministic policy)",
            "coverage", "test_map", kind="bar", claim="(companion of Fig 7: the trained policies, evaluated)"),
    )),
    Study("study_actions", (
        Fig("fig08_actions_reward", "Fig 8", "Evaluation reward per action set (E1, 3 UAVs)", "episode_return",
            "actions", kind="bar", where=_learner,
            claim="more actions lower the mean reward; hovering (5) is penalised, so 4 actions score best"),
        Fig("fig08b_actions_coverage", "Fig 8", "Coverage per action set (E1, 3 UAVs)", "coverage", "actions",
            kind="bar", claim="(companion of Fig 8: coverage, every planner)"),
    )),
    Study("study_modes", (
        Fig("fig09_modes_reward", "Fig 9", "Centralized vs decentralized training: training reward",
            "curve:episode_return", "train_steps", groups=("mode",),
            claim="centralized training learns slower at first but ends with a good reward", expect="rises"),
        Fig("fig10_modes_time", "Fig 10", "Centralized vs decentralized training: training time",
            "curve:wall_s", "train_steps", groups=("mode",),
            claim="centralized training is slower in the short term (more data per update)"),
        Fig("fig09b_modes_evaluation", "Fig 9", "Centralized vs decentralized: evaluation coverage after training",
            "coverage", "test_map", kind="bar", groups=("mode",),
            claim="(companion of Fig 9: the trained policies, evaluated)"),
    ), variants=(Variant("mode", "ppo", {"mode": "decentralized"}, "decentralized"),)),
    Study("study_ppo_sweeps", tuple(
        Fig(f"{num}_ppo_{setting}", paper, f"PPO: evaluation reward on E1 against the {what}", "episode_return",
            f"setting:{setting}", series="base_label", groups=(setting,),
            where=lambda p: p["planner"] == "ppo", logx=setting in ("learning_rate", "batch_size", "n_steps"),
            claim=_SWEEP_CLAIM.format(what=what))
        for num, setting, paper, what in _SWEEP_FIGS),
        variants=tuple(v for s, vals in SWEEPS.items() for v in _sweep(s, vals))),
    Study("study_lstm", (
        Fig("fig19_lstm_vs_cnn_steps", "Fig 19", "Coverage time: LSTM vs CNN in the actor", "steps", "test_map",
            kind="bar", claim="the LSTM shortens the coverage time on E1 and E2, not on the complex E3"),
        Fig("fig19b_lstm_vs_cnn_coverage", "Fig 19", "Coverage: LSTM vs CNN in the actor", "coverage",
            "test_map", kind="bar", claim="(companion of Fig 19: coverage)"),
    )),
    Study("study_heldout", (
        Fig("heldout_coverage", "beyond the paper", "Coverage on maps no policy trained on", "coverage",
            "test_map", kind="bar", groups=("augment",),
            claim="(not in the paper: it tests only on E2 and E3 after training on E1)"),
    ), variants=(Variant("augment", "ppo", {"episode_maps": ["random:10-24", "maze:10-24", "rooms:12-24"]},
                         "+ a new generated map every episode"),)),
    Study("study_scaling", (
        Fig("scaling_decision_time", "beyond the paper", "Time per joint decision against map size",
            "decision_ms", "map_cells", panels="uavs", logx=True, logy=True,
            claim="(not in the paper: it times 3 UAVs on the 12x12 E1 only)", expect="rises"),
        Fig("scaling_plan_time", "beyond the paper", "Planning time of the non-learners against map size",
            "once_s", "map_cells", panels="uavs", logx=True, logy=True,
            where=lambda p: not p["learns"] and p["once_s"] > 0,
            claim="(not in the paper: Tables 4 and 5 time 3 UAVs on E1 only)", expect="rises"),
    )),
)}


# ---- studies -> experiments ---------------------------------------------------------------------------
def resolve_study(ref: str) -> Study:
    """A study by name (``study_uavs`` or ``uavs``) or by file path; a file with no entry gets no figures."""
    p = Path(ref)
    name = p.stem if p.suffix == ".toml" else ref
    if not name.startswith("study_"):
        name = f"study_{name}"
    if name in STUDIES:
        return STUDIES[name]
    if p.suffix == ".toml" and p.exists():
        return Study(p.stem, (), file=str(p))
    if (EXPERIMENTS_DIR / f"{name}.toml").exists():
        return Study(name, ())
    raise StudyError(f"{ref}: no such study (known: {', '.join(STUDIES)})")


def experiments(study: Study, path: Path | None = None) -> list[tuple[str, Experiment]]:
    """The study file's experiment (group ``base``) and one experiment per variant, all with the file's
    name (one records folder). A variant whose settings change nothing is left out (its cells are base cells)."""
    path = path or study.path
    if not path.exists():
        raise StudyError(f"{path}: no such study file")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise StudyError(f"{path}: not valid TOML: {exc}") from None
    out = [("base", parse_experiment(data, source=str(path)))]
    from planners import PLANNERS

    for v in study.variants:
        table = data.get("planners", {}).get(v.planner)
        if table is None:
            raise StudyError(f"{path}: variant {v.label!r} changes planner {v.planner!r}, which the file lacks")
        base = {**PLANNERS[v.planner].defaults, **table.get("settings", {})}
        if all(base.get(k) == val for k, val in v.settings.items()):
            continue
        d = copy.deepcopy(data)
        d["planners"] = {v.planner: {**table, "settings": {**table.get("settings", {}), **v.settings}}}
        out.append((v.group, parse_experiment(d, source=f"{path} (variant {v.label})")))
    return out


@dataclass(frozen=True)
class StudyRun(Experiment):
    """All of a study's experiments (base and variants) as one run: the union of their cells, so that the
    runner's workers are shared across variants (no idle worker at the end of each variant)."""

    parts: tuple[Experiment, ...] = ()

    def cells(self) -> list[Any]:
        from planners import PLANNERS

        seen: dict[str, Any] = {}
        for exp in self.parts:
            for c in exp.cells():
                seen.setdefault(c.config_hash, c)
        rank = {s: i for i, s in enumerate(self.seeds)}
        return sorted(seen.values(), key=lambda c: (PLANNERS[c.planner].learns,
                                                    rank.get(c.seed, 0) if PLANNERS[c.planner].learns else 0))


def combined(study: Study, path: Path | None = None) -> StudyRun:
    """The experiment ``uavbench studies run`` runs: every cell of the study once."""
    parts = [exp for _, exp in experiments(study, path)]
    base = parts[0]
    return StudyRun(**{f.name: getattr(base, f.name) for f in dataclasses.fields(base)}, parts=tuple(parts))


def estimate(study: Study, path: Path | None = None, run: StudyRun | None = None) -> dict[str, Any]:
    """Cells, trainings and training agent-steps of a study (per planner), and its estimated worker-seconds
    of training at :data:`RATES` (x :data:`RECIPE_SPEEDUP` for the recipe's network; evaluation and non-learners
    not counted)."""
    from planners import PLANNERS

    cells = {c.config_hash: c for c in (run or combined(study, path)).cells()}
    trainings: dict[str, int] = {}
    steps: dict[str, int] = {}
    seen: set[str] = set()
    worker_s = 0.0
    for c in cells.values():
        if not PLANNERS[c.planner].learns or c.train_hash in seen:
            continue
        seen.add(c.train_hash)
        trainings[c.planner] = trainings.get(c.planner, 0) + 1
        steps[c.planner] = steps.get(c.planner, 0) + int(c.budget or 100_000)
        worker_s += int(c.budget or 100_000) / _rate(c.planner, c.settings)
    return {"cells": len(cells), "trainings": trainings, "agent_steps": steps, "worker_s": worker_s}


# ---- records -> points --------------------------------------------------------------------------------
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


def points(study: Study, out: str | Path, path: Path | None = None) -> tuple[list[dict[str, Any]], list[dict]]:
    """The study's finished records as flat points (one per cell), and the records themselves.

    Records of cells no longer in the study (an old budget, say) are left out, as in ``uavbench report``."""
    from planners import PLANNERS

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
    recs = [r for r in load_records(rec_dir) if r.get("config_hash") in groups] if rec_dir.is_dir() else []
    pts = []
    for r in recs:
        if r.get("status") != "ok":
            continue
        c, m = r["cell"], r["metrics"]
        g = groups[r["config_hash"]]
        settings = {**PLANNERS[c["planner"]].defaults, **c["settings"]}
        label = c["label"] if "base" in g else f"{c['label']} ({labels.get(r['config_hash'], '?')})"
        h, w = _map_shape(c["test_map"])
        p: dict[str, Any] = {
            "planner": c["planner"], "label": label, "learns": c["learns"], "offline": c["offline"],
            "train_map": c["train_map"], "test_map": Path(c["test_map"]).stem, "uavs": c["uavs"],
            "actions": c["actions"], "reward": c["reward"], "budget": c["budget"], "seed": c["seed"],
            "groups": g, "settings": settings, "budget_unit": c["budget_unit"], "map_cells": h * w,
            "base_label": c["label"],
            "series_reward": f"{c['label']}, {c['reward']}" if c["learns"] else c["label"],
        }
        for k, v in m.items():
            p[k] = float(v)
        p["collisions"] = p.get("collisions_obstacle", 0.0) + p.get("collisions_uav", 0.0)
        p["once_s"] = p.get("plan_s", 0.0) + p.get("fit_s", 0.0)
        p["trained_steps"] = r.get("info", {}).get("trained_steps")
        p["curve"] = r.get("info", {}).get("curve") or {}
        pts.append(p)
    return pts, recs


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
            and (fig.where is None or fig.where(p)) and fig.metric in p and _x_of(fig, p) is not None]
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
        order = sorted(range(len(s.xs)), key=lambda i: _sortable(s.xs[i]))
        s.xs, s.stats = [s.xs[i] for i in order], [s.stats[i] for i in order]
    return sorted(series.values(), key=lambda s: (_sortable(s.panel), not s.learns, s.name))


_AXES = ("train_map", "test_map", "uavs", "actions", "reward", "budget")


def _axis(p: dict[str, Any], a: str) -> Any:
    return p[a] if a != "budget" or p[a] is None else f"{p[a]:,}"


def _sortable(v: Any) -> tuple[int, Any]:
    return (0, v) if isinstance(v, int | float) else (1, str(v))


# ---- writing (atomically, bench.atomic) -------------------------------------------------------------
def write_csv(fig: Fig, rows: list[Series], path: Path) -> Path:
    def w(fh: Any) -> None:
        out = csv.writer(fh, lineterminator="\n")
        out.writerow(["figure", "paper", "panel", "series", "x", "metric", "mean", "ci95", "n_seeds", "seeds",
                      "budget"])
        for s in rows:
            for x, (mean, ci, seeds) in zip(s.xs, s.stats, strict=True):
                out.writerow([fig.stem, fig.paper, s.panel, s.name, x, fig.metric, _num(mean), _num(ci),
                              len(seeds), " ".join(map(str, seeds)), "; ".join(sorted(s.budgets))])

    return atomic_write(path, w)


def _num(v: float) -> str:
    return "" if math.isnan(v) else f"{v:.6g}"


def draw(fig: Fig, rows: list[Series], path: Path, provenance: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = list(dict.fromkeys(s.panel for s in rows)) or [""]
    f, axes = plt.subplots(1, len(panels), figsize=(max(8.0, 4.8 * len(panels) + 1), 4.2), squeeze=False)
    names = list(dict.fromkeys(s.name for s in rows))
    colours = {n: f"C{i % 10}" for i, n in enumerate(names)}
    for ax, panel in zip(axes[0], panels, strict=True):
        here = [s for s in rows if s.panel == panel]
        if fig.kind == "bar":
            cats = list(dict.fromkeys(x for s in here for x in s.xs))
            cats.sort(key=_sortable)
            width = 0.8 / max(1, len(here))
            for i, s in enumerate(here):
                xs = [cats.index(x) + (i - (len(here) - 1) / 2) * width for x in s.xs]
                ax.bar(xs, [m for m, _, _ in s.stats], width, color=colours[s.name], label=s.name,
                       yerr=[0 if math.isnan(c) else c for _, c, _ in s.stats], capsize=2)
            ax.set_xticks(range(len(cats)), [str(c) for c in cats])
        else:
            for s in here:
                xs = [float(x) for x in s.xs]
                ms = [m for m, _, _ in s.stats]
                cs = [0.0 if math.isnan(c) else c for _, c, _ in s.stats]
                ax.plot(xs, ms, "o-" if s.learns else "s--", color=colours[s.name], label=s.name, ms=4)
                lo = [max(m - c, m / 10) if fig.logy else m - c for m, c in zip(ms, cs, strict=True)]
                ax.fill_between(xs, lo,
                                [m + c for m, c in zip(ms, cs, strict=True)], color=colours[s.name], alpha=0.15)
            if fig.logx:
                ax.set_xscale("log")
            ticks = sorted({float(x) for s in here for x in s.xs})
            if len(ticks) <= 10:
                ax.set_xticks(ticks, [_tick(t) for t in ticks])
                ax.minorticks_off()
        if fig.metric in PERCENT:
            ax.set_ylim(0, 105)
        if fig.logy:
            ax.set_yscale("log")
        ax.set_xlabel(_x_label(fig))
        ax.set_ylabel(METRIC_LABELS.get(fig.metric, fig.metric))
        if fig.panels:
            ax.set_title(f"{fig.panels.replace('_', ' ')} = {panel}", fontsize=9)
        ax.grid(alpha=0.3)
    handles, labels = axes[0][0].get_legend_handles_labels()
    for ax in axes[0][1:]:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    ncol = min(4, max(1, len(labels)))
    nrow = -(-len(labels) // ncol)
    bottom = 0.04 + 0.045 * nrow
    f.set_figheight(4.2 + 0.25 * nrow)
    f.legend(handles, labels, fontsize=7, loc="lower center", ncol=ncol, bbox_to_anchor=(0.5, 0.03))
    f.suptitle(textwrap.fill(f"{fig.paper}: {fig.title} (mean ± 95% CI over seeds)", 100), fontsize=10)
    f.text(0.01, 0.005, provenance, fontsize=6, va="bottom")
    f.tight_layout(rect=(0, bottom, 1, 0.95))
    buf = io.BytesIO()
    f.savefig(buf, format="png", dpi=110)
    plt.close(f)
    return write_bytes(path, buf.getvalue())


def _tick(v: float) -> str:
    return f"{int(v):,}" if v == int(v) and abs(v) >= 1 else f"{v:g}"


def _x_label(fig: Fig) -> str:
    if fig.x.startswith("setting:"):
        return fig.x.split(":", 1)[1]
    return {"uavs": "UAVs", "budget": "training agent-steps", "train_steps": "training agent-steps",
            "actions": "action set", "test_map": "map",
            "map_cells": "map cells (H x W)"}.get(fig.x, fig.x)


# ---- the one line per figure --------------------------------------------------------------------------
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
            cats = sorted({x for s in here for x in s.xs}, key=_sortable)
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
        parts.append(f"{where}{s.name} {shown}, {_fmt(m0)}±{_fmt(c0)} → {_fmt(m1)}±{_fmt(c1)} ({_x_label(fig)} "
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
            last = max((s.xs[-1] for s in here), key=_sortable)
            at = sorted(((s.stats[-1], s.name) for s in here if s.xs[-1] == last), key=lambda t: -t[0][0])
            if len(at) >= 2:
                where = f" ({_panel(fig, panel)})" if fig.panels else ""
                verdict += (f" At {_x_label(fig)} {last}{where}, highest first: " +
                            ", ".join(f"{name} {_fmt(m)}±{_fmt(c)}" for (m, c, _), name in at) + ".")
    budget = f" Learner budget: {'; '.join(budgets)}." if budgets else ""
    metric = METRIC_LABELS.get(fig.metric, fig.metric).replace("\n", " ")
    return (f"**{fig.paper}** `{fig.stem}` ({metric}, up to {n} seeds): "
            f"{'; '.join(parts)}. Paper: {fig.claim}.{verdict}{budget}")


# ---- a study's figures, CSVs and section of STUDIES.md ------------------------------------------------
def provenance(recs: list[dict[str, Any]]) -> dict[str, str]:
    ok = [r for r in recs if r.get("status") == "ok"]
    commits = sorted({(r["manifest"]["git"].get("commit") or "?")[:10] + (" (dirty)" if r["manifest"]["git"].get(
        "dirty") else "") for r in ok})
    machines = sorted({f"{r['manifest']['machine'].get('cpu', '?')} ({r['manifest']['machine'].get('cores', '?')} "
                       f"cores)" for r in ok})
    starts = sorted(r["manifest"].get("started", "") for r in ok)
    ends = sorted(r["manifest"].get("finished", "") for r in ok)
    seeds = sorted({r["cell"]["seed"] for r in ok})
    return {"records": f"{len(ok)} finished ({len(recs) - len(ok)} skipped)", "seeds": str(seeds),
            "commit": ", ".join(commits) or "?", "hardware": "; ".join(machines) or "?",
            "span": f"{starts[0] if starts else '?'} to {ends[-1] if ends else '?'} UTC",
            "episodes": "/".join(sorted({str(r['cell']['episodes']) for r in ok})) or "?"}


def write_study(study: Study, out: str | Path = "results", path: Path | None = None) -> list[Path]:
    """Every figure of ``study`` (PNG + CSV under OUT/figures/) and its section of OUT/STUDIES.md."""
    out = Path(out)
    pts, recs = points(study, out, path)
    if not pts:
        raise StudyError(f"{study.name}: no finished records under {records_path(out, study.name)} "
                         f"(run `uavbench studies run {study.name} --out {out}` first)")
    prov = provenance(recs)
    line = f"{study.name}: {prov['records']} records, seeds {prov['seeds']}, {prov['hardware']}, {prov['span']}"
    written: list[Path] = []
    lines = [f"## {study.name}", "",
             f"From `{(path or study.path).name}`{' and its variants in bench/studies.py' if study.variants else ''}"
             f": {prov['records']} records in `runs/{study.name}/records/`, seeds {prov['seeds']}, "
             f"{prov['episodes']} evaluation episodes per seed; measured {prov['span']} on {prov['hardware']}, "
             f"git {prov['commit']}.", ""]
    skipped = sorted({f"{r['cell']['planner']}: {r.get('reason', '')}" for r in recs if r.get("status") == "skipped"})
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
        lines.append("- (no figures are defined for this study in bench/studies.py)")
    lines.append("")
    written.append(update_section(out / "STUDIES.md", study.name, "\n".join(lines)))
    rep = refresh_studies_section(out)
    if rep is not None:
        written.append(rep)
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


# ---- maps ---------------------------------------------------------------------------------------------
def generate_map(size: int, seed: int, out: str | Path, width: int | None = None, obstacles: float = 0.2,
                 nfz: float = 0.03, starts: int = 8, kind: str = "random") -> Path:
    """Write :func:`envs.maps.random_map` (``kind="random"``) or :func:`envs.maps.maze_map` (``"maze"``;
    ``obstacles`` is unused) as a map file, atomically; the same arguments give the same file."""
    from envs.maps import MAX_SIDE, MIN_SIDE, maze_map, parse_map, random_map

    width = width or size
    for what, v in (("size", size), ("width", width)):
        if not MIN_SIDE <= v <= MAX_SIDE:
            raise StudyError(f"--{what} {v}: must be in {MIN_SIDE}..{MAX_SIDE}")
    if not (0 <= obstacles < 1 and 0 <= nfz < 1 and obstacles + nfz < 1):
        raise StudyError(f"densities --obstacles {obstacles} --nfz {nfz}: each in [0, 1), sum below 1")
    if starts < 0:
        raise StudyError(f"--starts {starts}: must be >= 0")
    if seed < 0:
        raise StudyError(f"--seed {seed}: must be >= 0")
    if kind == "maze":
        gm = maze_map(size, width, seed, nfz_density=nfz, n_starts=starts)
    else:
        gm = random_map(size, width, seed, obstacle_density=obstacles, nfz_density=nfz, n_starts=starts)
    text = gm.to_text()
    parse_map(text, source=str(out))  # the file must load
    return write_text(out, text)


def write_maps(directory: Path = MAPS_DIR) -> list[Path]:
    return [generate_map(h, seed, directory / name, width=w) for name, h, w, seed in MAPS]


# ---- command line -------------------------------------------------------------------------------------
def _studies(names: Sequence[str]) -> list[Study]:
    return [resolve_study(n) for n in names] if names else list(STUDIES.values())


def cmd_studies(args: argparse.Namespace) -> int:
    try:
        return _cmd(args)
    except (StudyError, ExperimentError) as exc:
        raise cli.UsageError(str(exc)) from None


def _cmd(args: argparse.Namespace) -> int:
    if args.action == "maps":
        for p in write_maps():
            print(f"wrote {p}")
        return 0
    studies = _studies(args.studies)
    if args.action == "list":
        total = 0.0
        for s in studies:
            e = estimate(s)
            total += e["worker_s"]
            steps = ", ".join(f"{p} {e['trainings'][p]} x {e['agent_steps'][p] // e['trainings'][p]:,}"
                              for p in e["trainings"]) or "none"
            print(f"{s.name}\t{e['cells']} cells\ttrainings: {steps}\t~{e['worker_s'] / 60:.0f} worker-min of "
                  f"training\tfigures: {', '.join(f.stem for f in s.figures) or '-'}")
        print(f"total ~{total / 60:.0f} worker-min of training (~{total / 120:.0f} min with 2 jobs; evaluation "
              f"and non-learners not counted; rates {RATES} agent-steps/s, x{RECIPE_SPEEDUP} for the recipe's network)")
        return 0
    if args.action == "run":
        from bench.runner import run_experiment

        runs = [combined(s) for s in studies]  # check every study before anything runs
        failed = 0
        for run in runs:
            res = run_experiment(run, out=args.out, jobs=args.jobs, backend=args.backend, address=args.address,
                                 threads=args.threads)
            failed += len(res.failed)
        return 1 if failed else 0
    # figures
    explicit = bool(args.studies)
    for s in studies:
        try:
            paths = write_study(s, args.out)
        except StudyError as exc:
            if explicit:
                raise
            print(f"uavbench studies: skipping {s.name}: {exc}", file=sys.stderr)
            continue
        for p in paths:
            print(f"wrote {p}")
    return 0


def cmd_genmap(args: argparse.Namespace) -> int:
    try:
        p = generate_map(args.size, args.seed, args.out, width=args.width, obstacles=args.obstacles, nfz=args.nfz,
                         starts=args.starts, kind=args.kind)
    except StudyError as exc:
        raise cli.UsageError(str(exc)) from None
    print(f"wrote {p}")
    return 0


def register(sub: Any) -> None:
    s = sub.add_parser("studies", help="the paper's studies (Figs 5-20): list, run, figures, maps")
    s.add_argument("action", choices=("list", "run", "figures", "maps"))
    s.add_argument("studies", nargs="*", metavar="STUDY", help=f"study names (default all: {', '.join(STUDIES)})")
    add_run_args(s, "records in OUT/runs/STUDY/, figures in OUT/figures/")
    s.set_defaults(func=cmd_studies)

    g = sub.add_parser("genmap", help="write a random connected map (same seed, same map)")
    g.add_argument("--size", type=int, required=True, help="height (and width unless --width)")
    g.add_argument("--width", type=int, help="width (default: --size)")
    g.add_argument("--seed", type=int, required=True)
    g.add_argument("--kind", choices=("random", "maze"), default="random",
                   help="random obstacles (default) or a maze of one-cell corridors, like E3")
    g.add_argument("--obstacles", type=float, default=0.2, help="obstacle density (default 0.2; random only)")
    g.add_argument("--nfz", type=float, default=0.03, help="no-fly-zone density (default 0.03)")
    g.add_argument("--starts", type=int, default=8, help="start cells (default 8)")
    g.add_argument("--out", required=True, help="map file to write")
    g.set_defaults(func=cmd_genmap)


if __name__ != "__main__" and register not in cli.EXTRA_COMMANDS:  # `python -m` imports bench.studies anew
    cli.EXTRA_COMMANDS.append(register)


def main(argv: Sequence[str] | None = None) -> int:
    return cli.main(["studies", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(main())
