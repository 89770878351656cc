"""The plug-in's own test: it covers a built-in map, with the same flights for the same seed."""

from uavbench_nearest import NearestPlanner

from bench.evaluate import evaluate
from envs.config import EnvConfig
from planners import PLANNERS


def test_covers_e1() -> None:
    res = evaluate(NearestPlanner(EnvConfig(map="E1", n_uavs=3)), episodes=2, seed=0)
    assert all(e.coverage == 1.0 for e in res.episodes)
    again = evaluate(NearestPlanner(EnvConfig(map="E1", n_uavs=3)), episodes=2, seed=0)
    assert [e.steps for e in res.episodes] == [e.steps for e in again.episodes]


def test_settings_are_typed() -> None:
    planner = NearestPlanner(EnvConfig(map="E2", n_uavs=3), claim=False)
    assert planner.settings.claim is False and planner.settings.avoid_nfz is True


def test_registered_by_entry_point() -> None:  # true once the package is installed (pip install -e .)
    assert PLANNERS["nearest"] is NearestPlanner
