"""A study -> its experiments: the study file's (``base``) and one per variant, run as one."""

from __future__ import annotations

import copy
import dataclasses
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from bench.experiment import EXPERIMENTS_DIR, Experiment, parse_experiment
from bench.studies.definitions import STUDIES, Study, StudyError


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
    from planners.settings import defaults_of

    resolved = {spec.variant or spec.name: spec for spec in out[0][1].planners}
    for v in study.variants:
        table = data.get("planners", {}).get(v.planner)
        if table is None or v.planner not in resolved:
            raise StudyError(f"{path}: variant {v.label!r} changes planner {v.planner!r}, which the file lacks")
        spec = resolved[v.planner]  # its recipe (if it names one) resolved: the variant changes those settings
        base = {**defaults_of(PLANNERS[spec.name].Settings), **spec.settings}
        if all(base.get(k) == val for k, val in v.settings.items()):
            continue
        d = copy.deepcopy(data)
        table = {k: val for k, val in table.items() if k != "recipe"}
        d["planners"] = {v.planner: {**table, "settings": {**spec.settings, **v.settings}, "env": dict(spec.env)}}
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
