"""Reading and checking an experiment file: the TOML schema, one refusal line per problem
(:class:`~bench.experiment.model.ExperimentError`), before any work."""

from __future__ import annotations

import re
import sys
import tomllib
from pathlib import Path
from typing import Any

from bench.experiment.model import (
    DEFAULT_EXPERIMENT,
    EXPERIMENTS_DIR,
    MAX_CELLS,
    MAX_EPISODES,
    MAX_FILE_BYTES,
    NAME_MAX,
    SEED_MAX,
    Cell,
    Experiment,
    ExperimentError,
    PlannerSpec,
)
from bench.experiment.recipe_ref import resolve_recipe
from envs.config import MAX_UAVS
from planners.plugins import PluginError
from planners.settings import defaults_of

_TOP: dict[str, type] = {
    "name": str, "description": str, "episodes": int, "train_maps": list, "test_maps": list, "uavs": list,
    "actions": list, "rewards": list, "seeds": list, "skip_unregistered": bool, "env": dict, "planners": dict,
    "unreachable": str}
_PLANNER: dict[str, type] = {"budgets": list, "settings": dict, "env": dict, "budget_unit": str, "planner": str,
                             "label": str, "recipe": str}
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

    data = _planner_list(data, fail)
    _check_keys(data, _TOP, "the top level", fail)
    for key in ("name", "test_maps", "planners"):
        if key not in data:
            raise fail(f"missing key {key!r}")
    name = data["name"]
    # the name is a folder name (OUT/runs/NAME): a path separator, a dot file or 300 characters are refused
    if not re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9_.-]*", name) or len(name) > NAME_MAX:
        raise fail(f"name {name[:60]!r}{'...' if len(name) > 60 else ''}: use letters, digits, '.', - and _ only, "
                   f"at most {NAME_MAX} characters, not starting with '.' or '-'")
    lists = _axes(data, fail)
    episodes = data.get("episodes", 5)
    if not 1 <= episodes <= MAX_EPISODES:
        raise fail(f"episodes must be in 1..{MAX_EPISODES:,}, got {episodes}")
    _check_axis_values(lists, fail)
    seeds = lists.get("seeds", (0,))
    env = data.get("env", {})
    _check_env(env, "[env]", fail)
    _maps(data, lists, fail)
    specs, skipped = _planner_specs(data, source, fail)
    skip = data.get("skip_unregistered", False)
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
    _check_buildable(exp, fail)
    return exp


def _axes(data: dict[str, Any], fail: Any) -> dict[str, tuple[Any, ...]]:
    """The axis lists (maps, UAVs, actions, rewards, seeds), each of the right type, non-empty and unique."""
    lists: dict[str, tuple[Any, ...]] = {}
    for key, typ in (("train_maps", str), ("test_maps", str), ("uavs", int), ("actions", int),
                     ("rewards", str), ("seeds", int)):
        if key in data:
            lists[key] = _check_list(data[key], typ, key, fail)
            if not lists[key]:
                raise fail(f"{key} is empty")
            _check_unique(lists[key], key, fail)
    return lists


def _check_axis_values(lists: dict[str, tuple[Any, ...]], fail: Any) -> None:
    for u in lists.get("uavs", ()):
        if not 1 <= u <= MAX_UAVS:
            raise fail(f"uavs: {u} is not in 1..{MAX_UAVS}")
    for a in lists.get("actions", ()):
        if a not in (4, 5, 8):
            raise fail(f"actions: {a} is not one of 4, 5, 8")
    for r in lists.get("rewards", ()):
        if r not in ("T1", "T2", "T3", "shaped"):
            raise fail(f"rewards: {r!r} is not one of T1, T2, T3, shaped")
    bad = [s for s in lists.get("seeds", (0,)) if not 0 <= s <= SEED_MAX]
    if bad:
        raise fail(f"seeds must be in 0..{SEED_MAX}, got {bad[0]}")


def _maps(data: dict[str, Any], lists: dict[str, tuple[Any, ...]], fail: Any) -> None:
    """Apply ``unreachable`` to the map lists (in place) and load every map (MapError has a one-line message
    naming file, line and reason)."""
    # unreachable = "ignore": every map is its reachable part (``reachable:REF``, envs.maps.with_unreachable)
    from envs.maps import UNREACHABLE_RULES, MapError, load_map, with_unreachable

    unreachable = data.get("unreachable", "error")
    if unreachable not in UNREACHABLE_RULES:
        raise fail(f"unreachable must be one of {', '.join(map(repr, UNREACHABLE_RULES))}, got {unreachable!r}")
    for key in ("train_maps", "test_maps"):
        if key in lists:
            lists[key] = tuple(with_unreachable(m, unreachable) for m in lists[key])
    for key in ("train_maps", "test_maps"):
        for ref in lists.get(key, ()):
            try:
                load_map(ref)
            except MapError as exc:
                raise fail(f"{key}: {exc}") from None
            except OSError as exc:
                raise fail(f"{key}: map {ref!r}: {exc.strerror or exc}") from None


def _planner_list(data: dict[str, Any], fail: Any) -> dict[str, Any]:
    """``planners = ["greedy", "nearest"]``: the short form of a ``[planners.NAME]`` table each, with defaults."""
    names = data.get("planners")
    if not isinstance(names, list):
        return data
    if not all(isinstance(n, str) for n in names):
        raise fail("planners must be a list of planner names or [planners.NAME] tables")
    _check_unique(tuple(names), "planners", fail)
    return {**data, "planners": {n: {} for n in names}}


def _planner_specs(data: dict[str, Any], source: str, fail: Any) -> tuple[list[PlannerSpec], list[str]]:
    """The ``[planners.NAME]`` tables, checked (budgets and settings against the planner's typed settings),
    and the planners skipped (``skip_unregistered``)."""
    from planners import PLANNERS

    if not data["planners"]:
        raise fail("[planners] is empty: name at least one planner")
    specs, skipped = [], []
    skip = data.get("skip_unregistered", False)
    for pname, table in data["planners"].items():
        spec = _planner_spec(pname, table, skip, fail, source)
        if isinstance(spec, str):
            skipped.append(spec)
        else:
            specs.append(spec)
    if skipped:
        msg = (f"{source}: skipping planner(s) not available yet: {', '.join(skipped)} "
               f"(registered: {', '.join(PLANNERS)})")
        print(f"uavbench: warning: {msg}", file=sys.stderr)
    if not specs:
        raise fail("no registered planner left to run")
    return specs, skipped


def _planner_spec(pname: str, table: Any, skip: bool, fail: Any, source: str) -> PlannerSpec | str:
    """One ``[planners.NAME]`` table as a :class:`PlannerSpec`, or the text of a skipped planner."""
    from planners import PLANNERS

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
            return pname
        raise fail(f"unknown planner {pname!r} (registered: {', '.join(PLANNERS)})")
    try:
        cls = PLANNERS[pname]
    except ImportError as exc:  # registered, but its module (or a dependency) does not import
        if skip:
            return f"{pname} (import failed: {exc})"
        raise fail(f"planner {pname!r} is registered but does not import: {exc}") from None
    except PluginError as exc:  # a broken plug-in: its line names the distribution
        if skip:
            return f"{pname} ({exc})"
        raise fail(str(exc)) from None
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
    defaults = defaults_of(cls.Settings)
    settings, penv = resolve_recipe(table, pname, defaults, where, source)
    unknown = sorted(set(settings) - set(defaults))
    if unknown:
        known = ", ".join(sorted(defaults)) or "none"
        raise fail(f"{where} settings: unknown setting(s) {', '.join(unknown)} for {pname!r} (known: {known})")
    try:
        cls.check_settings(settings)
    except ValueError as exc:
        raise fail(f"{where} settings: {exc}") from None
    _check_env(penv, f"{where} env", fail)
    return PlannerSpec(pname, budgets, dict(settings), dict(penv), table.get("budget_unit", ""), variant,
                       table.get("label", ""))


def _check_buildable(exp: Experiment, fail: Any) -> None:
    """Every combination must make a valid EnvConfig (footprint, i_max, view, ...) before anything runs, and
    the planner is built as ``--set`` builds it (no training, no plan): settings it refuses for every
    combination are refused here; a refusal of some combinations only (4 actions but not 8) gives skipped
    records."""
    from envs.maps import MapError
    from planners import PLANNERS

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
