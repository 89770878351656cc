"""Typed planner settings: one dataclass per planner, a type, default, range and doc per field.

As BenchMARL's algorithm configs, a planner's settings are a frozen dataclass (:class:`PlannerSettings`) whose
fields are declared with :func:`setting`; the doc and the range of each field are readable at runtime
(:func:`describe`), so experiment validation, ``--set``, stored models, ``uavbench tune`` and ``uavbench
planners NAME`` read the one declaration. An instance is checked when it is built (every field's type and
range, then the dataclass's own cross-field rules, :meth:`PlannerSettings.validate`), and it is what a planner
reads (``self.settings.population``)::

    @dataclass(frozen=True)
    class FrontierSettings(PlannerSettings):
        cost_weight: float = setting(0.25, "weight of the path cost against the gain", lo=0.0, hi=100.0)
        spread: int = setting(6, "cells between two UAVs' targets", lo=0, hi=64)

    class FrontierPlanner(Planner):
        Settings = FrontierSettings          # the type; Planner.__init__ builds self.settings from it
        settings: FrontierSettings
"""

from __future__ import annotations

import copy
import dataclasses
import math
import numbers
from dataclasses import MISSING, Field, dataclass, field, fields
from typing import Any, ClassVar, Self


@dataclass(frozen=True)
class Setting:
    """The range of one planner setting (:func:`ranges_of`); its type is its default's, or ``kind``.

    Numbers must lie in ``lo..hi`` (``lo`` excluded with ``lo_open``: a step size must be > 0); a string one
    of ``choices``; a list ``length[0]..length[1]`` long, each item checked against ``items``."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    choices: tuple[Any, ...] = ()
    items: Setting | None = None
    length: tuple[int, int] | None = None
    kind: type | None = None
    optional: bool = False  #: None is allowed (``strides=None``: the planner's own choice)

    def text(self) -> str:
        """The range in words (``> 0 and <= 1``, ``one of 'ego', 'full'``, ``1..8 items, each >= 1``)."""
        bounds = [f"{'>' if self.lo_open else '>='} {self.lo:g}"] if self.lo is not None else []
        bounds += [f"<= {self.hi:g}"] if self.hi is not None else []
        parts = ["one of " + ", ".join(repr(c) for c in self.choices)] if self.choices else []
        parts += [" and ".join(bounds)] if bounds else []
        parts += [f"{self.length[0]}..{self.length[1]} items"] if self.length is not None else []
        parts += [f"each {self.items.text()}"] if self.items is not None and self.items.text() else []
        parts += ["or null"] if self.optional else []
        return ", ".join(parts)


def _kind_of(default: Any) -> type | None:
    if isinstance(default, bool):
        return bool
    if isinstance(default, numbers.Integral):
        return int
    if isinstance(default, numbers.Real):
        return float
    if isinstance(default, str):
        return str
    if isinstance(default, list | tuple):
        return list
    return None


def check_setting(key: str, value: Any, default: Any, spec: Setting | None) -> str | None:
    """Why ``value`` is refused for the setting ``key`` (None: accepted). The type comes from the default
    (an integer setting takes integers, a float one any finite number, a switch true or false, ...)."""
    kind = spec.kind if spec is not None and spec.kind is not None else _kind_of(default)
    if value is None:
        return None if default is None or (spec is not None and spec.optional) else f"{key} must not be empty (null)"
    why = _check_kind(key, value, kind)
    if why or spec is None:
        return why
    if spec.choices and value not in spec.choices:
        return f"{key} must be one of {', '.join(repr(c) for c in spec.choices)}, got {value!r}"
    if kind in (int, float):
        lo_bad = spec.lo is not None and (value <= spec.lo if spec.lo_open else value < spec.lo)
        if lo_bad or (spec.hi is not None and value > spec.hi):
            lo = "" if spec.lo is None else f"{'>' if spec.lo_open else '>='} {spec.lo:g}"
            hi = "" if spec.hi is None else f"<= {spec.hi:g}" if kind is float else f"<= {int(spec.hi):,}"
            return f"{key} must be {' and '.join(x for x in (lo, hi) if x)}, got {value!r}"
    if kind is list:
        if spec.length is not None and not spec.length[0] <= len(value) <= spec.length[1]:
            return f"{key} must hold {spec.length[0]}..{spec.length[1]} items, got {len(value)}"
        if spec.items is not None:
            for i, v in enumerate(value):
                why = check_setting(f"{key}[{i}]", v, None, spec.items)
                if why:
                    return why
    return None


def _check_kind(key: str, value: Any, kind: type | None) -> str | None:
    if kind is bool and not isinstance(value, bool):
        return f"{key} must be true or false, got {value!r}"
    if kind is int and (isinstance(value, bool) or not isinstance(value, numbers.Integral)):
        return f"{key} must be an integer, got {type(value).__name__} {value!r}"
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            return f"{key} must be a number, got {type(value).__name__} {value!r}"
        if not math.isfinite(value):
            return f"{key} must be a finite number, got {value!r}"
    if kind is str and not isinstance(value, str):
        return f"{key} must be a string, got {type(value).__name__} {value!r}"
    if kind is list and not isinstance(value, list | tuple):
        return f"{key} must be a list, got {type(value).__name__} {value!r}"
    return None


def setting(default: Any, doc: str, lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
            choices: tuple[Any, ...] = (), items: Setting | None = None, length: tuple[int, int] | None = None,
            kind: type | None = None, optional: bool = False) -> Any:
    """A settings dataclass field: its default, its doc (one sentence or two) and its range (the arguments
    of :class:`Setting`; none given: any value of the default's type)."""
    rng = Setting(lo, hi, lo_open, tuple(choices), items, length, kind, optional)
    meta = {"doc": doc, "range": None if rng == Setting() else rng}
    if isinstance(default, list | dict | set):  # a fresh copy per instance, as dataclasses require
        return field(default_factory=lambda: copy.deepcopy(default), metadata=meta)
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class PlannerSettings:
    """Base of the planners' settings dataclasses (fields declared with :func:`setting`).

    Building one checks it: every field's type and range (:func:`check_setting`), then :meth:`validate`; a
    refused value raises ``ValueError`` with one line (the planner adds its name)."""

    #: search space of ``uavbench tune``: setting -> ``("float", lo, hi[, log])``, ``("int", lo, hi)`` or
    #: ``("cat", choices)``; empty: the planner is not tuned
    search_space: ClassVar[dict[str, tuple[Any, ...]]] = {}

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            why = check_setting(f.name, value, _default(f), f.metadata.get("range"))
            if why:
                raise ValueError(why)
            # numpy scalars (a tuner's, a caller's) as Python numbers: what records and model files store as JSON
            if isinstance(value, numbers.Integral) and type(value) not in (int, bool):
                object.__setattr__(self, f.name, int(value))
            elif isinstance(value, numbers.Real) and not isinstance(value, int | float):
                object.__setattr__(self, f.name, float(value))
        self.validate()

    def validate(self) -> None:
        """The rules between fields (a tournament at most the population, a head that needs the ego view):
        raise ``ValueError`` with one line. Every field is in its range already."""

    def updated(self, **changes: Any) -> Self:
        """A copy with ``changes``, checked as a new one is."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """Every setting by name (a deep copy: what a model file or a record stores)."""
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class SettingInfo:
    """One setting as the docs show it."""

    name: str
    type: str
    default: Any
    range: Setting | None
    doc: str


def _default(f: Field[Any]) -> Any:
    if f.default is not MISSING:
        return f.default
    if f.default_factory is not MISSING:
        return f.default_factory()
    raise TypeError(f"setting {f.name!r} has no default")


def defaults_of(settings: type[PlannerSettings]) -> dict[str, Any]:
    """The default of every field, in declaration order."""
    return {f.name: _default(f) for f in fields(settings)}


def ranges_of(settings: type[PlannerSettings]) -> dict[str, Setting]:
    """The range of every field that has one."""
    return {f.name: f.metadata["range"] for f in fields(settings) if f.metadata.get("range") is not None}


def _type_name(t: Any) -> str:
    # under ``from __future__ import annotations`` the field's type is the annotation's text already
    return t if isinstance(t, str) else t.__name__ if isinstance(t, type) else str(t).replace("typing.", "")


def describe(planner: Any) -> list[SettingInfo]:
    """Every setting of a planner class (its ``Settings`` dataclass): its type, default, range and doc."""
    return [SettingInfo(f.name, _type_name(f.type), _default(f), f.metadata.get("range"), f.metadata.get("doc", ""))
            for f in fields(planner.Settings)]


def search_space(planner: Any) -> dict[str, tuple[Any, ...]]:
    """The planner's ``uavbench tune`` search space (empty: not tunable)."""
    return dict(planner.Settings.search_space)
