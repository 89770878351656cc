"""Declared waits: ``WAIT`` holds a UAV where a stay is possible and is counted in ``waits``, not as
an obstacle collision; where no stay is possible it is a blocked move; the planners' holds are waits, so
their obstacle collisions are crashes only."""

import numpy as np
import pytest

from bench.evaluate import evaluate
from envs import IDLE, WAIT, EnvConfig, Scenario, rollout
from envs.sim import CoverageSim
from planners import make_planner

OPEN = "\n".join(["S....", "S....", "S....", ".....", "....."]) + "\n"  # (2, 2) touches no wall


@pytest.fixture
def open_map(tmp_path):
    path = tmp_path / "open.txt"
    path.write_text(OPEN)
    return str(path)


@pytest.mark.parametrize("backend", ["numpy", "numba"])
@pytest.mark.parametrize("actions", [4, 5, 8])
def test_wait_is_a_hold_where_a_stay_is_possible(open_map, backend, actions):
    sim = CoverageSim(EnvConfig(map=open_map, n_uavs=3, actions=actions), 1, backend=backend)
    sim.reset(starts=np.array([0, 12, 10]))  # UAV 0 in a corner, UAV 1 in the open, UAV 2 on the border
    sim.step(np.array([[WAIT, WAIT, WAIT]]))
    m = sim.episode_metrics()
    assert sim.pos[0].tolist() == [0, 12, 10]
    if actions == 5:  # a hover: every UAV can hold
        assert m.waits == 3 and m.collisions_obstacle == 0
    else:  # nothing next to (2, 2) can hold it: that WAIT is a blocked move, a collision
        assert m.waits == 2 and m.collisions_obstacle == 1
    assert m.collisions_uav == 0


def test_wait_costs_and_rewards_as_a_hover():
    cfg = EnvConfig(map="E1", n_uavs=3, actions=5)
    hover = [a for a in range(5) if Scenario(cfg).action_hover[a]][0]
    runs = []
    for a in (hover, WAIT):
        sim = CoverageSim(cfg, 1)
        sim.reset()
        sim.step(np.array([[a, 2, IDLE]]))
        runs.append(sim.episode_metrics())
    assert runs[0].energy == runs[1].energy and runs[0].episode_return == runs[1].episode_return
    assert (runs[0].waits, runs[1].waits) == (0, 1)


def test_rollout_takes_wait():
    m = rollout(EnvConfig(map="E1", n_uavs=3), np.array([[WAIT, 2], [WAIT, 2], [WAIT, 2]]))
    assert m.waits == 3 and m.collisions_obstacle == 0
    with pytest.raises(ValueError, match="-2"):
        rollout(EnvConfig(map="E1", n_uavs=3), np.full((3, 2), -3))


@pytest.mark.parametrize("planner", ["ga", "boustrophedon", "darp", "greedy"])
@pytest.mark.parametrize("map_name", ["E3", "rooms:16:16:2"])
def test_planners_wait_without_crashing(planner, map_name):
    cfg = EnvConfig(map=map_name, n_uavs=8, actions=4)
    params = {"generations": 5} if planner == "ga" else {}
    res = evaluate(make_planner(planner, cfg, **params), episodes=1)
    e = res.episodes[0]
    assert e.collisions_obstacle == 0 and e.collisions_uav == 0
    assert e.coverage == 1.0
    if (planner, map_name) in (("ga", "E3"), ("greedy", "E3"), ("darp", "rooms:16:16:2")):
        assert e.waits > 0  # they hold in these crowded tasks: waits, where bumps were counted as collisions


def test_summary_has_waits():
    res = evaluate(make_planner("greedy", EnvConfig(map="E3", n_uavs=8)), episodes=1)
    assert res.summary()["waits"] == 4
