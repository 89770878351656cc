"""Experiments as files: the TOML schema, its validation, and the cells an experiment expands to.

An experiment is a product of axes (BenchMARL's ``Benchmark(algorithms, tasks, seeds)``)::

    name        = "paper"                     # names the records folder
    description = "what it reproduces"
    episodes    = 5                           # evaluation episodes per cell
    train_maps  = ["E1"]                      # learners train here ...
    test_maps   = ["E1", "E2", "E3"]          # ... and every planner is evaluated here
    uavs        = [3]
    actions     = [4]                         # 4, 5 or 8
    rewards     = ["shaped"]                  # T1, T2, T3, shaped
    seeds       = [0, 1, 2, 3, 4]
    skip_unregistered = false                 # true: warn and skip planners not in the registry
    unreachable = "error"                     # "ignore": cells no UAV reaches are not coverable (counted)

    [env]                                     # optional: more EnvConfig fields for every cell
    i_max = 200

    [planners.ppo]                            # one table per planner (registry name)
    budgets  = [60000]                        # agent-steps for learners, the planner's unit otherwise
    budget_unit = "agent-steps"               # optional: what the budget counts, for the tables
    settings = { n_copies = 8 }               # planner settings (checked against its defaults)
    env      = { starts = "random" }          # optional EnvConfig overrides for this planner

    [planners.ppo_paper]                      # a variant: a registered planner under another name,
    planner  = "ppo"                          # one more row with its own settings and label
    label    = "PPO (paper's observation)"

Cells: for every planner, ``train_maps x test_maps x uavs x actions x rewards x seeds x budgets``.
Learners are trained once per (train map, uavs, actions, reward, seed, budget) and then transferred to
every test map; non-learners have no train map and run per test map. Everything is checked before any
work starts: an unknown key, a wrong type, a missing map or planner, a negative budget, a planner setting
its planner refuses (checked by building the planner, exactly as ``--set`` is), an empty or repeated list
entry, an experiment too large to run raise :class:`ExperimentError` (a ``ValueError`` whose message is one
line), which the CLI turns into exit 2.

A cell's config hash covers the *content* of its maps (:func:`envs.maps.map_digest`), not only their names:
editing a map file reruns the cells that use it, and trains their learners again.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import sys
import tomllib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

EXPERIMENTS_DIR = Path(__file__).parent / "experiments"
DEFAULT_EXPERIMENT = "paper"
MAX_FILE_BYTES = 1 << 20
"""The largest experiment file read (the built-in ones are a few kB)."""
MAX_CELLS = 100_000
"""Larger experiments are refused outright: their cells, groups and records would not fit (issue 16)."""
CONFIRM_CELLS = 5_000
CONFIRM_AGENT_STEPS = 10**9
"""``uavbench run`` asks for ``--yes`` above this many cells or learner agent-steps of training (the
built-in experiments stay below: ``paper_full`` has 270 cells and ~3.9e7 agent-steps)."""
NAME_MAX = 100
SEED_MAX = 2**32 - 1
MAX_EPISODES = 100_000


class ExperimentError(ValueError):
    """An experiment file that cannot be run; the message is one line naming the file and the key."""


# ---- schema -------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PlannerSpec:
    """One ``[planners.NAME]`` table."""

    name: str
    """Registry name (``uavbench planners`` lists them)."""
    budgets: tuple[int | None, ...] = (None,)
    """Budgets to run; ``None`` (no ``budgets`` key) is the planner's own default. Learners: agent-steps."""
    settings: dict[str, Any] = field(default_factory=dict)
    """Planner settings, passed as keyword arguments to the planner's constructor."""
    env: dict[str, Any] = field(default_factory=dict)
    """EnvConfig overrides for this planner only (on top of the experiment's ``[env]``)."""
    budget_unit: str = ""
    """What the budget counts, for the tables (when the planner class does not say it itself)."""
    variant: str = ""
    """The table's own name when it runs a registered planner under another name (``[planners.ppo_paper]``
    with ``planner = "ppo"``): one more row of the same planner with other settings; empty otherwise."""
    label: str = ""
    """The row's label in the tables (default: the planner's label)."""


@dataclass(frozen=True)
class Experiment:
    """A whole experiment file, validated."""

    name: str
    """Names the records folder: ``OUT/records/NAME/``."""
    planners: tuple[PlannerSpec, ...]
    """The planners, in file order (table rows follow it)."""
    test_maps: tuple[str, ...]
    """Maps every planner is evaluated on (built-in names or paths)."""
    train_maps: tuple[str, ...] = ("E1",)
    """Maps learners are trained on (ignored by planners that do not learn)."""
    uavs: tuple[int, ...] = (3,)
    """UAV counts."""
    actions: tuple[int, ...] = (4,)
    """Action sets (4, 5 or 8)."""
    rewards: tuple[str, ...] = ("shaped",)
    """Reward kinds (T1, T2, T3, shaped)."""
    seeds: tuple[int, ...] = (0,)
    """Seeds: each seeds the planner (training included) and its evaluation episodes."""
    episodes: int = 5
    """Evaluation episodes per cell."""
    env: dict[str, Any] = field(default_factory=dict)
    """More EnvConfig fields for every cell (``i_max``, ``footprint``, ``view``, ...)."""
    description: str = ""
    """What the experiment is for (shown in the report)."""
    skip_unregistered: bool = False
    """Warn about and skip planners that are not registered, instead of refusing to run."""
    source: str = ""
    """The file it was read from."""
    skipped: tuple[str, ...] = ()
    """Planners left out because they are not registered (``skip_unregistered``)."""

    def cells(self) -> list[Cell]:
        """Every run of the experiment, in the order the runner starts them (see below)."""
        from planners import PLANNERS

        out: list[Cell] = []
        for spec in self.planners:
            learns = PLANNERS[spec.name].learns
            train_maps: tuple[str | None, ...] = self.train_maps if learns else (None,)
            for budget in spec.budgets:
                for train in train_maps:
                    for u in self.uavs:
                        for a in self.actions:
                            for r in self.rewards:
                                for s in self.seeds:
                                    for test in self.test_maps:
                                        out.append(Cell(spec.name, train, test, u, a, r, s, budget, self.episodes,
                                                        dict(spec.settings), {**self.env, **spec.env},
                                                        spec.budget_unit, spec.variant, spec.label))
        # non-learners first (seconds each), then the learners seed by seed: any prefix of a run, e.g.
        # what finished before a kill, is then a balanced subset (every planner, the first k seeds)
        seed_rank = {s: i for i, s in enumerate(self.seeds)}
        return sorted(out, key=lambda c: (PLANNERS[c.planner].learns,
                                          seed_rank[c.seed] if PLANNERS[c.planner].learns else 0))

    def n_cells(self) -> int:
        """How many cells :meth:`cells` gives, counted without building them."""
        from planners import PLANNERS

        shared = len(self.uavs) * len(self.actions) * len(self.rewards) * len(self.seeds) * len(self.test_maps)
        return sum(len(s.budgets) * (len(self.train_maps) if PLANNERS[s.name].learns else 1) * shared
                   for s in self.planners)

    def size(self) -> dict[str, int]:
        """What a run costs before it starts: cells, trainings and the learners' agent-steps of training (a
        default budget counts as 100,000, the learners' default)."""
        from planners import PLANNERS

        per = len(self.uavs) * len(self.actions) * len(self.rewards) * len(self.seeds)
        trainings = steps = 0
        for s in self.planners:
            if PLANNERS[s.name].learns:
                trainings += len(s.budgets) * len(self.train_maps) * per
                steps += sum(100_000 if b is None else b for b in s.budgets) * len(self.train_maps) * per
        return {"cells": self.n_cells(), "trainings": trainings, "agent_steps": steps}

    def confirm_needed(self) -> str | None:
        """Why this experiment is large enough to need ``--yes`` (None: it is not)."""
        size = self.size()
        if size["cells"] > CONFIRM_CELLS or size["agent_steps"] > CONFIRM_AGENT_STEPS:
            hours = size["agent_steps"] / 700 / 3600  # PPO's measured throughput on one core (README)
            return (f"{self.source or self.name}: {size['cells']:,} cells, {size['trainings']:,} trainings of "
                    f"{size['agent_steps']:,} agent-steps in all (~{hours:,.0f} core-hours at 700 agent-steps/s); "
                    f"above {CONFIRM_CELLS:,} cells or {CONFIRM_AGENT_STEPS:,} agent-steps, pass --yes to run it")
        return None

    def budget_of(self, planner: str) -> tuple[int | None, ...]:
        for spec in self.planners:
            if (spec.variant or spec.name) == planner:
                return spec.budgets
        return ()


@dataclass(frozen=True)
class Cell:
    """One run: a planner on one test map (trained on ``train_map`` if it learns) with one seed."""

    planner: str
    train_map: str | None
    test_map: str
    uavs: int
    actions: int
    reward: str
    seed: int
    budget: int | None
    episodes: int
    settings: dict[str, Any] = field(default_factory=dict)
    env: dict[str, Any] = field(default_factory=dict)
    budget_unit: str = ""
    variant: str = ""
    label: str = ""

    def key(self) -> dict[str, Any]:
        k = asdict(self)
        del k["budget_unit"], k["label"]  # documentation only: not part of what defines the run
        if not self.variant:
            del k["variant"]  # the hash of a plain planner's run stays what it was before variants
        # the maps' content, not only their names: an edited map file is another run (and another training)
        k["test_map_sha"] = _map_sha(self.test_map)
        k["train_map_sha"] = _map_sha(self.train_map) if self.train_map else None
        model = self.settings.get("pretrained")
        if isinstance(model, str) and model:  # a replaced model file is another run
            from planners.rl.sb3_planners import pretrained_path

            path = pretrained_path(model)
            k["pretrained_sha"] = hashlib.sha256(path.read_bytes()).hexdigest()[:16] if path.is_file() else None
        extra = self.settings.get("train_maps")
        if isinstance(extra, list) and extra:
            k["train_maps_sha"] = [_map_sha(m, missing_ok=True) for m in extra]
        return k

    @property
    def config_hash(self) -> str:
        """Hash of everything that defines the run: a finished record with this hash is not rerun."""
        return _hash(self.key())

    @property
    def train_key(self) -> dict[str, Any]:
        """What one training depends on: cells with equal ``train_key`` share one trained model."""
        k = self.key()
        del k["test_map"], k["episodes"], k["test_map_sha"]
        return k

    @property
    def train_hash(self) -> str:
        return _hash(self.train_key)

    @property
    def run_id(self) -> str:
        """A file name a person can read (CleanRL style), ending in the config hash."""
        train = f"{_stem(self.train_map)}-" if self.train_map else ""
        budget = "bdefault" if self.budget is None else f"b{self.budget}"
        return (f"{self.planner}__{train}{_stem(self.test_map)}__u{self.uavs}a{self.actions}__{self.reward}"
                f"__{budget}__s{self.seed}__{self.config_hash[:10]}")

    def env_config(self, map_name: str):  # type: ignore[no-untyped-def]
        from envs.config import EnvConfig

        kw = dict(self.env)
        kw["reward"] = {**kw.get("reward", {}), "kind": self.reward}  # the reward axis sets the kind
        return EnvConfig(map=map_name, n_uavs=self.uavs, actions=self.actions, **kw)

    def describe(self) -> str:
        train = f"{self.train_map}->" if self.train_map else ""
        budget = "default" if self.budget is None else str(self.budget)
        return (f"{self.planner} {train}{self.test_map} uavs={self.uavs} actions={self.actions} "
                f"reward={self.reward} budget={budget} seed={self.seed}")


def _hash(obj: Any) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:16]


_SHA_CACHE: dict[tuple[Any, ...], str] = {}


def _map_sha(ref: str, missing_ok: bool = False) -> str:
    """The content digest of a map reference (cached per file state, so a run of many cells reads each map
    once, and an edit is seen). ``missing_ok``: a reference that does not load (a generator range of
    ``train_maps``, whose name fixes its content) hashes as its name."""
    from envs.maps import GENERATORS, MapError, map_digest, map_file_of

    if map_file_of(ref).split(":", 1)[0] in GENERATORS:
        return f"ref:{ref}"  # generated from the reference alone: the name is the content
    try:
        st = os.stat(map_file_of(ref))
        key: tuple[Any, ...] = (ref, st.st_mtime_ns, st.st_size, st.st_ino)
    except (OSError, ValueError):
        key = (ref,)  # a built-in name
    if key not in _SHA_CACHE:
        try:
            _SHA_CACHE[key] = map_digest(ref)
        except MapError:
            if not missing_ok:
                raise
            return f"ref:{ref}"
    return _SHA_CACHE[key]


def _stem(map_ref: str | None) -> str:
    # a file name has at most 255 bytes: long map names are cut (the config hash at the end keeps it unique)
    return Path(map_ref).stem[:40] if map_ref else "-"


# ---- reading and checking -----------------------------------------------------------------------------
_TOP: dict[str, type] = {
    "name": str, "description": str, "episodes": int, "train_maps": list, "test_maps": list, "uavs": list,
    "actions": list, "rewards": list, "seeds": list, "skip_unregistered": bool, "env": dict, "planners": dict,
    "unreachable": str}
_PLANNER: dict[str, type] = {"budgets": list, "settings": dict, "env": dict, "budget_unit": str, "planner": str,
                             "label": str}
_ENV_FIELDS = {"footprint", "i_max", "view", "ego_radius", "starts", "reward", "energy", "sensing"}


def resolve(ref: str | Path | None) -> Path:
    """An experiment reference: a path, or a name in ``bench/experiments/`` (``quick`` -> ``quick.toml``)."""
    ref = str(ref) if ref is not None else DEFAULT_EXPERIMENT
    if not ref or "\x00" in ref:
        raise ExperimentError(f"{ref!r}: not an experiment name or path")
    p = Path(ref)
    if _exists(p):
        return p
    named = EXPERIMENTS_DIR / (ref if ref.endswith(".toml") else f"{ref}.toml")
    if "/" not in ref and _exists(named):
        return named
    known = ", ".join(sorted(q.stem for q in EXPERIMENTS_DIR.glob("*.toml")))
    raise ExperimentError(f"{ref}: no such experiment file (built-in: {known})")


def load_experiment(ref: str | Path | None = None) -> Experiment:
    """Read and check an experiment file (a path or a built-in name); raise :class:`ExperimentError`."""
    from envs.maps import FileRefused, read_regular_file

    path = resolve(ref)
    try:
        raw = read_regular_file(path, MAX_FILE_BYTES, "experiment file (.toml)")
    except FileRefused as exc:
        raise ExperimentError(f"{path}: {exc}") from None
    except OSError as exc:
        raise ExperimentError(f"{path}: cannot read: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ExperimentError(f"{path}: not UTF-8 text (bad byte at offset {exc.start})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ExperimentError(f"{path}: not valid TOML: {exc}") from None
    except RecursionError:
        raise ExperimentError(f"{path}: not valid TOML: nested too deeply") from None
    return parse_experiment(data, source=str(path))


def _exists(p: Path) -> bool:
    try:
        return p.exists()
    except (OSError, ValueError):  # a name too long for the filesystem is no file
        return False


def parse_experiment(data: dict[str, Any], source: str = "<experiment>") -> Experiment:
    """Check a parsed TOML document and build the :class:`Experiment`."""

    def fail(msg: str) -> ExperimentError:
        return ExperimentError(f"{source}: {msg}")

    _check_keys(data, _TOP, "the top level", fail)
    for key in ("name", "test_maps", "planners"):
        if key not in data:
            raise fail(f"missing key {key!r}")

    name = data["name"]
    # the name is a folder name (OUT/runs/NAME): a path separator, a dot file or 300 characters are refused
    if not re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9_.-]*", name) or len(name) > NAME_MAX:
        raise fail(f"name {name[:60]!r}{'...' if len(name) > 60 else ''}: use letters, digits, '.', - and _ only, "
                   f"at most {NAME_MAX} characters, not starting with '.' or '-'")
    lists: dict[str, tuple[Any, ...]] = {}
    for key, typ in (("train_maps", str), ("test_maps", str), ("uavs", int), ("actions", int),
                     ("rewards", str), ("seeds", int)):
        if key in data:
            lists[key] = _check_list(data[key], typ, key, fail)
            if not lists[key]:
                raise fail(f"{key} is empty")
            _check_unique(lists[key], key, fail)
    episodes = data.get("episodes", 5)
    if not 1 <= episodes <= MAX_EPISODES:
        raise fail(f"episodes must be in 1..{MAX_EPISODES:,}, got {episodes}")
    for u in lists.get("uavs", ()):
        if not 1 <= u <= 64:
            raise fail(f"uavs: {u} is not in 1..64")
    for a in lists.get("actions", ()):
        if a not in (4, 5, 8):
            raise fail(f"actions: {a} is not one of 4, 5, 8")
    for r in lists.get("rewards", ()):
        if r not in ("T1", "T2", "T3", "shaped"):
            raise fail(f"rewards: {r!r} is not one of T1, T2, T3, shaped")
    seeds = lists.get("seeds", (0,))
    bad = [s for s in seeds if not 0 <= s <= SEED_MAX]
    if bad:
        raise fail(f"seeds must be in 0..{SEED_MAX}, got {bad[0]}")
    env = data.get("env", {})
    _check_env(env, "[env]", fail)
    # unreachable = "ignore": every map is its reachable part (``reachable:REF``, envs.maps.with_unreachable)
    from envs.maps import UNREACHABLE_RULES, with_unreachable

    unreachable = data.get("unreachable", "error")
    if unreachable not in UNREACHABLE_RULES:
        raise fail(f"unreachable must be one of {', '.join(map(repr, UNREACHABLE_RULES))}, got {unreachable!r}")
    for key in ("train_maps", "test_maps"):
        if key in lists:
            lists[key] = tuple(with_unreachable(m, unreachable) for m in lists[key])

    # maps: every one must load (MapError has a one-line message naming file, line and reason)
    from envs.maps import MapError, load_map

    for key in ("train_maps", "test_maps"):
        for ref in lists.get(key, ()):
            try:
                load_map(ref)
            except MapError as exc:
                raise fail(f"{key}: {exc}") from None
            except OSError as exc:
                raise fail(f"{key}: map {ref!r}: {exc.strerror or exc}") from None

    # planners
    from planners import PLANNERS

    if not data["planners"]:
        raise fail("[planners] is empty: name at least one planner")
    specs, skipped = [], []
    skip = data.get("skip_unregistered", False)
    for pname, table in data["planners"].items():
        where = f"[planners.{pname}]"
        if not isinstance(table, dict):
            raise fail(f"{where} must be a table, got {type(table).__name__}")
        _check_keys(table, _PLANNER, where, fail)
        variant = pname if table.get("planner", pname) != pname else ""
        if variant and not re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9_.+-]*", variant):
            raise fail(f"{where}: a variant's name uses letters, digits, '.', '+', - and _ only")
        pname = table.get("planner", pname)
        if variant and variant in PLANNERS:
            raise fail(f"{where}: a variant may not take a registered planner's name")
        if pname not in PLANNERS:
            if skip:
                skipped.append(pname)
                continue
            raise fail(f"unknown planner {pname!r} (registered: {', '.join(PLANNERS)})")
        try:
            cls = PLANNERS[pname]
        except ImportError as exc:  # registered, but its module (or a dependency) does not import
            if skip:
                skipped.append(f"{pname} (import failed: {exc})")
                continue
            raise fail(f"planner {pname!r} is registered but does not import: {exc}") from None
        budgets: tuple[int | None, ...] = (None,)
        if "budgets" in table:
            budgets = _check_list(table["budgets"], int, f"{where} budgets", fail)
            if not budgets:
                raise fail(f"{where} budgets is empty (leave the key out for the planner's default)")
            _check_unique(budgets, f"{where} budgets", fail)
            for b in budgets:
                try:
                    cls.check_budget(b)
                except ValueError as exc:
                    raise fail(f"{where} budgets: {exc}") from None
        settings = table.get("settings", {})
        unknown = sorted(set(settings) - set(cls.defaults))
        if unknown:
            known = ", ".join(sorted(cls.defaults)) or "none"
            raise fail(f"{where} settings: unknown setting(s) {', '.join(unknown)} for {pname!r} (known: {known})")
        try:
            cls.check_settings(settings)
        except ValueError as exc:
            raise fail(f"{where} settings: {exc}") from None
        penv = table.get("env", {})
        _check_env(penv, f"{where} env", fail)
        specs.append(PlannerSpec(pname, budgets, dict(settings), dict(penv), table.get("budget_unit", ""), variant,
                                 table.get("label", "")))
    if skipped:
        msg = (f"{source}: skipping planner(s) not available yet: {', '.join(skipped)} "
               f"(registered: {', '.join(PLANNERS)})")
        print(f"uavbench: warning: {msg}", file=sys.stderr)
    if not specs:
        raise fail("no registered planner left to run")

    exp = Experiment(name=name, planners=tuple(specs), test_maps=lists["test_maps"],
                     train_maps=lists.get("train_maps", ("E1",)), uavs=lists.get("uavs", (3,)),
                     actions=lists.get("actions", (4,)), rewards=lists.get("rewards", ("shaped",)),
                     seeds=seeds, episodes=episodes, env=dict(env), description=data.get("description", ""),
                     skip_unregistered=skip, source=source, skipped=tuple(skipped))
    for key in ("train_maps", "test_maps", "uavs", "actions", "rewards"):
        if not getattr(exp, key):
            raise fail(f"{key} is empty")
    n = exp.n_cells()
    if n > MAX_CELLS:
        raise fail(f"{n:,} cells, more than the {MAX_CELLS:,} one experiment may have (split it into several)")
    # every combination must make a valid EnvConfig (footprint, i_max, view, ...) before anything runs, and the
    # planner is built as ``--set`` builds it (no training, no plan): settings it refuses for every combination
    # are refused here; a refusal of some combinations only (4 actions but not 8) gives skipped records
    for spec in exp.planners:
        cls = PLANNERS[spec.name]
        task_map = exp.train_maps[0] if cls.learns else exp.test_maps[0]
        refusal, built = None, False
        for u in exp.uavs:
            for a in exp.actions:
                for r in exp.rewards:
                    probe = Cell(spec.name, None, task_map, u, a, r, 0, None, 1, dict(spec.settings),
                                 {**exp.env, **spec.env})
                    try:
                        cfg = probe.env_config(task_map)
                    except (TypeError, ValueError) as exc:
                        raise fail(f"[planners.{spec.variant or spec.name}] env: {exc}") from None
                    if not cls.supports_sensing(cfg.sensing):  # an unknown map for an offline planner: its
                        cfg = cfg.replace(sensing="known")  # cells are skipped records with the reason
                    try:
                        cls(cfg, seed=0, **spec.settings)
                        built = True
                    except MapError:
                        built = True  # more UAVs than the map's start cells: a skipped record, as before
                    except (TypeError, ValueError) as exc:
                        refusal = refusal or exc
        if refusal is not None and not built:
            raise fail(f"[planners.{spec.variant or spec.name}] settings: {refusal}")
    return exp


def _check_keys(table: dict[str, Any], schema: dict[str, type], where: str, fail: Any) -> None:
    for key, value in table.items():
        if key not in schema:
            raise fail(f"unknown key {key!r} in {where} (known: {', '.join(sorted(schema))})")
        typ = schema[key]
        if not _is(value, typ):
            raise fail(f"{key!r} in {where} must be {_typename(typ)}, got {type(value).__name__} {value!r}")


def _check_unique(values: tuple[Any, ...], key: str, fail: Any) -> None:
    seen: set[Any] = set()
    for v in values:
        if v in seen:  # counted twice and run once before: refuse, so the count is what runs
            raise fail(f"{key}: {v!r} is listed twice")
        seen.add(v)


def _check_list(value: list[Any], typ: type, key: str, fail: Any) -> tuple[Any, ...]:
    for v in value:
        if not _is(v, typ):
            raise fail(f"{key} must be a list of {_PLURAL[typ]}, got {type(v).__name__} {v!r}")
    return tuple(value)


def _check_env(env: dict[str, Any], where: str, fail: Any) -> None:
    for key in env:
        if key in ("map", "n_uavs", "actions"):
            raise fail(f"{where}: {key!r} is an axis of the experiment; set it with the top-level lists")
        if key not in _ENV_FIELDS:
            raise fail(f"unknown key {key!r} in {where} (known: {', '.join(sorted(_ENV_FIELDS))})")
        if key in ("reward", "energy") and not isinstance(env[key], dict):
            raise fail(f"{where}: {key!r} must be a table ([env.{key}]) of its constants, got "
                       f"{type(env[key]).__name__} {env[key]!r} (the reward kind is the top-level 'rewards' list)")


def _is(value: Any, typ: type) -> bool:
    if typ is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if typ is float:
        return isinstance(value, int | float) and not isinstance(value, bool)
    return isinstance(value, typ)


_PLURAL = {str: "strings", int: "integers"}


def _typename(typ: type) -> str:
    return {str: "a string", int: "an integer", bool: "true or false", list: "a list", dict: "a table"}.get(
        typ, typ.__name__)
