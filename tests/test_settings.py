"""Typed planner settings: one frozen dataclass per planner, checked once and read as the planner's value."""

from dataclasses import FrozenInstanceError, dataclass

import pytest

from envs.config import EnvConfig
from planners import PLANNERS, make_planner
from planners.base import Planner
from planners.settings import PlannerSettings, Setting, defaults_of, describe, ranges_of, search_space, setting


@dataclass(frozen=True)
class _Toy(PlannerSettings):
    gain: float = setting(1.0, "how much", 0.0, 10.0)
    names: list[str] = setting([], "some names", items=Setting(kind=str))
    cap: float = setting(5.0, "at least the gain", 0.0, 10.0)

    def validate(self) -> None:
        if self.gain > self.cap:
            raise ValueError(f"gain must be at most cap, got {self.gain} > {self.cap}")


class _Typed(Planner):
    name = "typed"
    Settings = _Toy
    settings: _Toy

    def _act(self, sim, state):  # pragma: no cover - never flown
        raise NotImplementedError


def test_typed_settings_give_defaults_ranges_and_docs():
    assert defaults_of(_Toy) == {"gain": 1.0, "names": [], "cap": 5.0}
    assert ranges_of(_Toy) == {"gain": Setting(0.0, 10.0), "names": Setting(items=Setting(kind=str)),
                               "cap": Setting(0.0, 10.0)}
    info = {s.name: s for s in describe(_Typed)}
    assert info["gain"].type == "float" and info["gain"].doc == "how much"
    assert info["gain"].range.text() == ">= 0 and <= 10"
    with pytest.raises(ValueError, match="planner 'typed': gain must be >= 0 and <= 10"):
        _Typed.check_settings({"gain": 11.0})
    with pytest.raises(ValueError, match="unknown setting"):
        _Typed.check_settings({"bias": 1})


def test_the_settings_are_the_value_the_planner_reads():
    p = _Typed(EnvConfig(map="E1"), gain=2.0)
    assert isinstance(p.settings, _Toy) and p.settings.gain == 2.0 and p.settings.names == []
    assert p.given == {"gain": 2.0}
    with pytest.raises(FrozenInstanceError):
        p.settings.gain = 3.0  # type: ignore[misc]
    assert p.settings.updated(gain=3.0).gain == 3.0 and p.settings.gain == 2.0
    assert p.transfer(EnvConfig(map="E2")).settings == p.settings


def test_cross_field_rules_are_checked_once_in_the_dataclass():
    with pytest.raises(ValueError, match=r"^planner 'typed': gain must be at most cap, got 6.0 > 5.0$"):
        _Typed(EnvConfig(map="E1"), gain=6.0)
    with pytest.raises(ValueError, match="gain must be at most cap"):
        _Typed(EnvConfig(map="E1")).settings.updated(cap=0.5)  # a copy is checked as a new one is
    with pytest.raises(ValueError, match=r"^planner 'ga': tournament must lie in 1..population, got 40$"):
        make_planner("ga", EnvConfig(map="E1"), population=8, tournament=40)
    with pytest.raises(ValueError, match=r"n_neighbors must lie in 2..6 \(the number of subproblems\)"):
        make_planner("moead", EnvConfig(map="E1"), n_partitions=2, n_neighbors=10)


def test_dict_settings_are_refused():
    with pytest.raises(TypeError, match="declare Settings"):
        type("Dicts", (Planner,), {"defaults": {"gain": 1.0}, "_act": lambda *a: None})
    with pytest.raises(TypeError, match="declare Settings"):
        type("Old", (Planner,), {"settings": _Toy, "_act": lambda *a: None})


def test_every_planner_documents_its_settings():
    for name in PLANNERS:
        cls = PLANNERS[name]
        for s in describe(cls):
            assert s.name in defaults_of(cls.Settings)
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
