"""Tours on blocks: past the table budget the tour planners group targets into blocks; every target
is in one connected block, the plans cover everything without UAV collisions, 256x256 maps are not refused."""

import numpy as np
import pytest

from bench.evaluate import evaluate
from envs import EnvConfig, Scenario
from planners import make_planner, tours
from planners.blocks import Blocks, components
from planners.tours import TourModel, first_idle_ok


@pytest.fixture
def small_budget(monkeypatch):
    monkeypatch.setattr(tours.limits, "BLOCK_TABLE_BYTES", 40_000)  # forces blocks on a 24x24 map


def test_blocks_partition_the_targets(small_budget):
    sc = Scenario(EnvConfig(map="rooms:24:24:1", n_uavs=4))
    tm = TourModel(sc, sc.fixed_starts)
    b = tm.blocks
    assert isinstance(b, Blocks) and b.k >= 2
    assert tours.node_bytes(sc, tm.N) <= tours.limits.BLOCK_TABLE_BYTES
    assert tours.node_bytes(sc, components(sc, b.cells, b.k - 1)[1]) > tours.limits.BLOCK_TABLE_BYTES or b.k == 2
    assert (b.block_of[b.cells] >= 0).all() and (b.block_of[b.block_of >= 0] < tm.N).all()
    assert np.array_equal(b.block_of[b.reps], np.arange(tm.N))  # each centre lies in its own block
    r, c = np.divmod(b.cells, sc.W)
    for k in range(tm.N):  # a block lies in one tile
        mine = b.block_of[b.cells] == k
        assert len(set(zip(r[mine] // b.k, c[mine] // b.k, strict=True))) == 1


@pytest.mark.parametrize("planner", ["ga", "moead", "boustrophedon"])
@pytest.mark.parametrize(("map_name", "uavs", "actions"), [("rooms:24:24:1", 4, 4), ("maze:21:21:3", 6, 8),
                                                          ("random:24:24:2", 8, 5)])
def test_block_plans_cover_everything(small_budget, planner, map_name, uavs, actions):
    cfg = EnvConfig(map=map_name, n_uavs=uavs, actions=actions, i_max=600)  # coarse blocks, 5 generations
    params = {"generations": 5} if planner in ("ga", "moead") else {}
    p = make_planner(planner, cfg, **params)
    res = evaluate(p, episodes=1)
    e = res.episodes[0]
    assert e.coverage == 1.0 and e.collisions_uav == 0 and e.collisions_obstacle == 0
    plan = p.plan(p.scenario.fixed_starts)
    assert first_idle_ok(plan)
    again = make_planner(planner, cfg, **params).plan(p.scenario.fixed_starts)
    assert np.array_equal(plan, again)  # same seed, same plan


def test_256_maps_fit_the_tour_planners():
    sc = Scenario(EnvConfig(map="random:256:256:1", n_uavs=8))
    assert tours.node_bytes(sc, sc.n_coverable) > tours.limits.MAX_TABLE_BYTES  # one node per cell would not fit
    assert tours.table_bytes(sc) <= tours.limits.BLOCK_TABLE_BYTES  # blocks do
    tours.check_size(sc, "ga")


@pytest.mark.parametrize("planner", ["ga", "moead"])
def test_search_on_blocks_never_slower_than_darps_partition(small_budget, planner):
    cfg = EnvConfig(map="random:24:24:2", n_uavs=6, i_max=600)
    p = make_planner(planner, cfg, generations=5)
    starts = p.scenario.fixed_starts
    tm = TourModel(p.scenario, starts)
    anchor = tm.normalise(tm.blocks.partition_genome(tm))
    assert sorted(anchor[anchor < tm.N].tolist()) == list(range(tm.N))  # every block once
    base = tours.schedule(tm, tm.decode(anchor)).full_step
    e = evaluate(p, episodes=1).episodes[0]
    assert e.full_coverage and e.steps <= base
    darp = evaluate(make_planner("darp", cfg), episodes=1).episodes[0]
    assert e.steps <= darp.steps  # darp's own walks of the anchor are flown when they are sooner
    assert p.info["flown"] in ("darp's walks of the anchor", "the search's best")
