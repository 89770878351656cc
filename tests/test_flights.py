"""Property test: every offline and classical planner flies what it schedules, on generated maps of every kind,
from 8x8 to 128x128 (256x256 in the slow set), with 1 to 32 UAVs, starts packed side by side, clustered round one
cell or spread, rooms with one-cell doors and mazes: full coverage, no UAV and no obstacle collision, the flown
full-coverage step equal to the planner's ``scheduled_makespan``, and ``ga`` / ``moead`` never slower than
``greedy``. ``greedy`` itself (online, the yardstick) must fly without a collision too.

The step limit is three times the task's default, so that what is tested is the flight rule, not whether a
plan fits the default limit (a separate question: the default limit is checked where the docs promise it).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bench.speed.flights import greedy_metrics, packed_task
from envs.config import EnvConfig
from envs.rollout import rollout
from envs.sim import IDLE, Scenario
from planners import PLANNERS, make_planner
from planners.flight_check import FlightError, retime, valid_flight

#: the planners that compute a whole plan on the known map (offline, not learned)
OFFLINE = [n for n, cls in PLANNERS.items() if cls.offline and not cls.learns]
NOT_SLOWER_THAN_GREEDY = ("ga", "moead")


def task(tmp_path: Path, ref: str, n_uavs: int, packing: str, seed: int = 0) -> EnvConfig:
    """The map ``ref`` with ``n_uavs`` starts placed by ``packing``, the step limit three times the default."""
    return packed_task(tmp_path, ref, n_uavs, packing, seed)


def check_task(cfg: EnvConfig, seed: int, compare_greedy: bool = True) -> None:
    """Every offline planner (and greedy) on the task: the properties of the module docstring."""
    greedy = greedy_metrics(cfg)
    where = f"{cfg.map} ({cfg.n_uavs} UAVs, seed {seed})"
    assert greedy.full_coverage and greedy.collisions_uav == 0 and greedy.collisions_obstacle == 0, \
        f"greedy on {where}: {greedy}"
    for name in OFFLINE:
        planner = make_planner(name, cfg, seed)
        starts = planner.scenario.fixed_starts
        m = rollout(planner.scenario, planner.plan(starts), starts)
        got = (m.coverage, m.collisions_uav, m.collisions_obstacle, m.full_coverage_step)
        assert got == (1.0, 0, 0, planner.info["scheduled_makespan"]), f"{name} on {where}: {got}, {planner.info}"
        if compare_greedy and name in NOT_SLOWER_THAN_GREEDY:
            assert m.full_coverage_step <= greedy.full_coverage_step, f"{name} on {where}: slower than greedy"


FAST = [("random:8:8:1", 1, "top", 0), ("rooms:12:12:2", 3, "cluster", 1), ("maze:16:16:2", 8, "cluster", 1),
        ("rooms:16:16:1", 8, "top", 0), ("random:16:16:3", 32, "cluster", 0), ("maze:24:24:7", 12, "top", 0),
        ("rooms:24:24:2", 32, "cluster", 1), ("maze:32:32:4", 16, "spread", 2)]


@pytest.mark.parametrize(("ref", "n_uavs", "packing", "seed"), FAST)
def test_flown_as_scheduled(tmp_path, ref, n_uavs, packing, seed):
    check_task(task(tmp_path, ref, n_uavs, packing, seed), seed)


@pytest.mark.parametrize(("ref", "n_uavs", "packing", "actions"), [("rooms:16:16:1", 16, "cluster", 5),
                                                                    ("random:16:16:3", 24, "cluster", 8)])
def test_flown_as_scheduled_with_hover_and_diagonals(tmp_path, ref, n_uavs, packing, actions):
    check_task(packed_task(tmp_path, ref, n_uavs, packing, 0, actions=actions), 0)


SLOW = [("rooms:32:32:3", 16, "cluster", 0), ("maze:32:32:4", 32, "top", 1), ("rooms:48:48:5", 32, "cluster", 1),
        ("random:64:64:3", 16, "spread", 0), ("rooms:64:64:1", 16, "top", 0), ("maze:64:64:2", 16, "cluster", 0),
        ("rooms:64:64:4", 32, "cluster", 2), ("random:128:128:1", 16, "top", 0),
        ("rooms:128:128:1", 16, "cluster", 1), ("maze:128:128:1", 8, "top", 0)]


@pytest.mark.slow
@pytest.mark.parametrize(("ref", "n_uavs", "packing", "seed"), SLOW)
def test_flown_as_scheduled_large(tmp_path, ref, n_uavs, packing, seed):
    check_task(task(tmp_path, ref, n_uavs, packing, seed), seed)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["random", "rooms", "maze"])
def test_flown_as_scheduled_256(tmp_path, kind):
    # greedy's episode at this size takes minutes a map; ga and moead fly darp's walks on blocks here
    check_task(task(tmp_path, f"{kind}:256:256:1", 16, "top", 0), 0, compare_greedy=False)


def test_retime_repairs_a_head_on_corridor(tmp_path):
    """Two UAVs planned head-on along a one-cell corridor with a side pocket near one start: as planned they swap cells
    (a collision); re-timed, one waits in the pocket and the flight has no collision."""
    path = tmp_path / "corridor.txt"
    path.write_text("#######\nS.....S\n#####.#\n#######\n")
    sc = Scenario(EnvConfig(map=str(path), n_uavs=2))
    a = [sc.W + c for c in range(sc.W)]
    starts = np.array([a[0], a[-1]])
    acts = retime(sc, starts, [a, a[::-1]])
    assert acts is not None
    m = rollout(sc, acts, starts)
    assert (m.collisions_uav, m.collisions_obstacle, m.full_coverage) == (0, 0, True)


def test_a_plan_that_cannot_be_flown_is_refused(tmp_path):
    """One UAV planned through a one-cell corridor past another that stays where it starts: no collision-free
    timing of those paths exists, so the plan is refused with one line (``FlightError``, a ``ValueError``),
    never flown."""
    path = tmp_path / "corridor.txt"
    path.write_text("######\nS.S...\n######\n######\n")
    sc = Scenario(EnvConfig(map=str(path), n_uavs=2))
    first, second = sc.W, sc.W + 2
    east = next(a for a in range(sc.n_actions) if sc.next_cell[first, a] == first + 1)
    with pytest.raises(FlightError) as err:
        valid_flight(sc, np.array([first, second]), np.array([[east] * 5, [IDLE] * 5]))
    assert "\n" not in str(err.value) and "collides" in str(err.value)


def test_a_run_records_a_plan_it_cannot_fly_as_failed(tmp_path, monkeypatch):
    """In ``uavbench run``, a plan refused by the flight check is a ``failed`` record with the reason, and the
    report is made from the others."""
    import json

    import planners.flight_check as flight_check
    from bench.cli import main

    def refuse(sc, starts, actions, what="plan"):  # type: ignore[no-untyped-def]
        raise FlightError(f"{what}: flown as planned it collides")

    monkeypatch.setattr(flight_check, "valid_flight", refuse)
    exp = tmp_path / "refused.toml"
    exp.write_text('name = "refused"\nepisodes = 1\ntrain_maps = ["E1"]\ntest_maps = ["E1"]\nuavs = [3]\n'
                   'actions = [4]\nrewards = ["shaped"]\nseeds = [0]\n\n[planners.darp]\n\n[planners.greedy]\n')
    main(["run", str(exp), "--out", str(tmp_path / "out"), "--jobs", "1"])
    assert main(["report", str(exp), "--out", str(tmp_path / "out")]) == 0
    recs = [json.loads(p.read_text()) for p in (tmp_path / "out").rglob("records/*.json")]
    got = sorted((r["cell"]["planner"], r["status"], r.get("reason")) for r in recs)
    assert got == [("darp", "failed", "planner 'darp': flown as planned it collides"), ("greedy", "ok", None)]
