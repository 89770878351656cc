"""``darp``: a balanced partition grown from seeds + one coverage walk per part, flown without UAV
collisions; full coverage on the built-in and generated maps; large maps with many UAVs in seconds."""

import numpy as np
import pytest

from bench.evaluate import evaluate
from envs import EnvConfig, Scenario
from envs.graph import MoveGraph as Graph
from envs.graph import label
from envs.maps import random_map
from planners import make_planner
from planners.darp import grow_regions, region_walk, spread_seeds


def _flown(cfg, seed=0):
    planner = make_planner("darp", cfg, seed=seed)
    return planner, evaluate(planner, episodes=1, seed=0).episodes[0]


@pytest.mark.parametrize("map_name", ["E1", "E2", "E3", "random:20:20:3", "maze:21:21:2", "rooms:24:24:1"])
@pytest.mark.parametrize(("uavs", "actions"), [(3, 4), (5, 5), (8, 8)])
def test_full_coverage_without_uav_collisions(map_name, uavs, actions):
    _, res = _flown(EnvConfig(map=map_name, n_uavs=uavs, actions=actions))
    assert res.coverage == 1.0
    assert res.collisions_uav == 0


def test_parts_are_disjoint_connected_and_balanced():
    sc = Scenario(EnvConfig(map="random:32:32:4", n_uavs=6))
    g = Graph(sc)
    starts = sc.fixed_starts
    seeds = spread_seeds(g, starts, 6)
    owner, sizes = grow_regions(g, seeds, np.ones(6))
    assert (owner[sc.coverable] >= 0).all()  # every coverable cell has an owner
    assert sizes.sum() == sc.n_coverable
    assert sizes.max() - sizes.min() <= 0.2 * sizes.mean()
    for u in range(6):
        mine = owner == u
        _, d = label(g, seeds[u], mine)  # the part is connected through its own cells
        assert (d[mine] >= 0).all()
        walk = region_walk(g, owner, u, int(seeds[u]))
        assert mine[walk].all()  # a walk never leaves its part
        seen = np.zeros(sc.HW + 1, bool)
        seen[sc.footprint[np.append(walk, seeds[u])].ravel()] = True
        assert seen[: sc.HW][mine & sc.coverable].all()


def test_same_plan_for_every_seed_and_run():
    cfg = EnvConfig(map="rooms:24:24:2", n_uavs=4)
    plans = [make_planner("darp", cfg, seed=s).plan(Scenario(cfg).fixed_starts) for s in (0, 0, 7)]
    assert all(np.array_equal(plans[0], p) for p in plans[1:])


def test_random_starts_and_footprint():
    cfg = EnvConfig(map="random:24:24:5", n_uavs=5, starts="random", footprint=(3, 3))
    _, res = _flown(cfg)
    assert res.coverage == 1.0 and res.collisions_uav == 0


def test_large_map_many_uavs(tmp_path):
    path = tmp_path / "big.txt"
    path.write_text(random_map(96, 96, 3, n_starts=32).to_text())
    planner, res = _flown(EnvConfig(map=str(path), n_uavs=32))
    assert res.coverage == 1.0 and res.collisions_uav == 0
    assert res.makespan_ratio < 2.5
    assert planner.timings.plan_s < 60
