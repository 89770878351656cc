"""Typed planner settings: one dataclass per planner; the dict form still works."""

from dataclasses import dataclass

import pytest

from planners import PLANNERS
from planners.base import Planner
from planners.settings import PlannerSettings, Setting, describe, search_space, setting


@dataclass
class _Toy(PlannerSettings):
    gain: float = setting(1.0, "how much", 0.0, 10.0)
    names: list[str] = setting([], "some names", items=Setting(kind=str))


class _Typed(Planner):
    name = "typed"
    settings = _Toy

    def _act(self, sim, state):  # pragma: no cover - never flown
        raise NotImplementedError


class _Dicts(Planner):
    name = "dicts"
    defaults = {"gain": 1.0}
    ranges = {"gain": Setting(0.0, 10.0)}

    def _act(self, sim, state):  # pragma: no cover - never flown
        raise NotImplementedError


def test_typed_settings_give_defaults_ranges_and_docs():
    assert _Typed.defaults == {"gain": 1.0, "names": []}
    assert _Typed.ranges == {"gain": Setting(0.0, 10.0), "names": Setting(items=Setting(kind=str))}
    info = {s.name: s for s in describe(_Typed)}
    assert info["gain"].type == "float" and info["gain"].doc == "how much"
    assert info["gain"].range.text() == ">= 0 and <= 10"
    with pytest.raises(ValueError, match="gain must be >= 0 and <= 10"):
        _Typed.check_settings({"gain": 11.0})


def test_dict_settings_still_work():
    info = describe(_Dicts)
    assert [(s.name, s.type, s.default, s.doc) for s in info] == [("gain", "float", 1.0, "")]
    with pytest.raises(ValueError, match="unknown setting"):
        _Dicts.check_settings({"bias": 1})


def test_both_forms_at_once_are_refused():
    with pytest.raises(TypeError, match="not both"):
        type("Both", (Planner,), {"settings": _Toy, "defaults": {}, "_act": lambda *a: None})


def test_every_planner_documents_its_settings():
    for name in PLANNERS:
        cls = PLANNERS[name]
        for s in describe(cls):
            assert s.name in cls.defaults
            if cls.settings is not None:
                assert s.doc, f"{name}.{s.name} has no doc"


def test_search_spaces_lie_in_the_ranges():
    """Every tuned setting exists and its sampled values are in its range (a trial never fails on them)."""
    for name in PLANNERS:
        cls = PLANNERS[name]
        for key, spec in search_space(cls).items():
            values = spec[1] if spec[0] == "cat" else [spec[1], spec[2]]
            for v in values:
                cls.check_settings({key: v})
        assert bool(search_space(cls)) == cls.learns
