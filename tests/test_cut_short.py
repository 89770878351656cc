"""When no flight covers everything by the step limit, the search planners fly the one that covers most: never
less than greedy's own flight, which is among their candidates (planners.tours.flown.Schedule.rank)."""

import pytest

from bench.evaluate import evaluate
from envs import EnvConfig
from planners import make_planner
from planners.tours.flown import Schedule


def test_rank_prefers_full_coverage_then_more_cells():
    def s(full, covered, forced=0):
        return Schedule(actions=None, full_step=full, covered=covered, waits=0, bumps=0, forced=forced)

    assert s(40, 10).rank < s(None, 99).rank < s(None, 50).rank
    assert s(None, 99, forced=1).rank > s(None, 10).rank


@pytest.mark.parametrize("spec", ["random:16:16:3", "maze:16:16:2"])
@pytest.mark.parametrize("name", ["ga", "moead"])
def test_cut_short_the_search_covers_at_least_what_greedy_covers(spec, name):
    cfg = EnvConfig(map=spec, n_uavs=3, i_max=25)  # far too few steps for anyone to cover these maps
    greedy = evaluate(make_planner("greedy", cfg), episodes=1, seed=0).episodes[0]
    flown = evaluate(make_planner(name, cfg, seed=0, generations=10), episodes=1, seed=0).episodes[0]
    assert not greedy.full_coverage and not flown.full_coverage
    assert flown.coverage >= greedy.coverage
