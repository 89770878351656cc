"""The exact minimum makespan (planners/exact/) on maps small enough to check by hand."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from envs.config import EnvConfig
from envs.maps import parse_map
from envs.sim import Scenario
from planners.exact import check_witness, collision_free, feasible, have_cpsat, lower_bound, min_makespan, parity_bound

needs_ortools = pytest.mark.skipif(not have_cpsat(), reason="ortools missing")
BACKENDS = ["highs", pytest.param("cpsat", marks=needs_ortools), pytest.param("walks", marks=needs_ortools)]

# a corridor with the UAV third from the left: 2 steps to the left end, back 2, then 3 to the right end
CORRIDOR = "..S...\n######\n######\n######\n"
# an open 4x4 map: one UAV in a corner needs a Hamiltonian path (15 steps)
OPEN1 = "S...\n....\n....\n....\n"
# two UAVs in opposite corners: 7 new cells each, so at least 7 steps, and two snakes of 4x2 do it
OPEN2 = "S...\n....\n....\n...S\n"
# a 4x4 map whose one UAV starts in the middle of the left column, a 2x2 block in the middle
RING = "....\nS##.\n.##.\n....\n"
# three dead ends: the left column (3 cells below the start), and two arms at (1, 2): (1, 3) and (2, 2); one
# UAV goes down the column and back (6 moves), right to (1, 2) (3), into one arm and back (2), into the other
# (1): 12 steps for 8 targets
POCKET = "S..#\n.#..\n.#.#\n.###\n"


def scenario(text: str, uavs: int, actions: int = 4) -> Scenario:
    return Scenario(EnvConfig(map="E1", n_uavs=uavs, actions=actions), grid=parse_map(text, "t"))


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("text, uavs, optimum", [(CORRIDOR, 1, 7), (OPEN1, 1, 15), (OPEN2, 2, 7), (RING, 1, 11),
                                                      (POCKET, 1, 12)])
def test_minimum_by_hand(text, uavs, optimum, backend):
    sc = scenario(text, uavs)
    res = min_makespan(sc, sc.fixed_starts, time_limit=30, backend=backend)
    assert res.optimal and res.lower == res.upper == optimum and res.gap == 0.0
    assert [h["status"] for h in res.horizons] == ["infeasible"] * (optimum - lower_bound(sc, sc.fixed_starts)) \
        + ["feasible"]
    assert res.paths is not None and check_witness(sc, sc.fixed_starts, res.paths) == optimum


def test_bounds_by_hand():
    # the corridor: 5 cells to cover, the farthest 3 steps away: the simulator's bound is 5; parity: 2 cells of
    # the start's colour (floor(T/2) >= 2) and 3 of the other (ceil(T/2) >= 3): T >= 5
    sc = scenario(CORRIDOR, 1)
    assert sc.lower_bound(sc.fixed_starts) == 5 and parity_bound(sc, sc.fixed_starts) == 5
    # the 4x4 map from a corner: 15 cells, 7 of the start's colour and 8 of the other: T >= 15 either way
    sc = scenario(OPEN1, 1)
    assert parity_bound(sc, sc.fixed_starts) == 15
    # a 4x5 map from a corner: 19 cells, 9 of the start's colour, 10 of the other: ceil(T/2) >= 10, T >= 19;
    # from the middle of the top row the same count; the colour bound says nothing with 8 actions
    sc = scenario("S....\n.....\n.....\n.....\n", 1)
    assert parity_bound(sc, sc.fixed_starts) == 19
    assert parity_bound(scenario("S....\n.....\n.....\n.....\n", 1, actions=8), np.array([0])) == 1


def test_parity_bound_is_tighter_where_colours_are_unbalanced():
    # 4x4 with two UAVs on the same colour (cells 0 and 2): the other colour has 8 targets, 2 UAVs give
    # ceil(T/2) each: T >= 7; the start colour has 6 targets: floor(T/2) * 2 >= 6: T >= 6
    sc = scenario("S.S.\n....\n....\n....\n", 2)
    assert parity_bound(sc, sc.fixed_starts) == 7


@pytest.mark.parametrize("backend", BACKENDS)
def test_infeasible_and_time_limit(backend):
    sc = scenario(OPEN1, 1)
    status, paths, _ = feasible(sc, sc.fixed_starts, 14, time_limit=30, backend=backend)
    assert status == "infeasible" and paths is None


@needs_ortools
def test_walks_and_time_expanded_models_agree():
    # the two OR-Tools models and HiGHS decide the same horizons: two UAVs in a pocketed map, one UAV in the
    # corridor (revisits needed), 8 actions on the ring (diagonal moves)
    cases = [(scenario(POCKET, 1), range(8, 13)), (scenario(CORRIDOR, 1), range(5, 9)),
             (scenario(RING, 1, actions=8), range(6, 11)), (scenario(OPEN2, 2), range(6, 9))]
    for sc, horizons in cases:
        for T in horizons:
            got = {b: feasible(sc, sc.fixed_starts, T, time_limit=30, backend=b)[0]
                   for b in ("walks", "cpsat", "highs")}
            assert len(set(got.values())) == 1, (T, got)


@pytest.mark.slow  # ~30 s; the cached table's witnesses for E1 and E2 are checked without a solver below
@needs_ortools
def test_walks_model_decides_E1_and_E2_at_their_bounds():
    # the walks model's point: the time-expanded model left E1 at 41 and E2 at 38 undecided in 600 s
    for ref, T in (("E1", 41), ("E2", 38)):
        sc = Scenario(EnvConfig(map=ref, n_uavs=3, actions=4))
        status, paths, _ = feasible(sc, sc.fixed_starts, T, time_limit=120, backend="walks")
        assert status == "feasible" and check_witness(sc, sc.fixed_starts, paths) == T
        assert lower_bound(sc, sc.fixed_starts) == T  # so T is the minimum


def test_collision_free():
    assert collision_free([[0, 1, 2], [5, 4, 3]])
    assert not collision_free([[0, 1, 2], [2, 1, 0]])  # both on cell 1 at step 1
    assert not collision_free([[0, 1], [1, 0]])  # a swap
    assert not collision_free([[0, 1], [2, 3, 1]])  # the first has landed on 1


def test_witness_checker_refuses_bad_plans():
    sc = scenario(CORRIDOR, 1)
    start = int(sc.fixed_starts[0])
    with pytest.raises(AssertionError, match="no move"):
        check_witness(sc, sc.fixed_starts, [[start, start + 3]])
    with pytest.raises(AssertionError, match="uncovered"):
        check_witness(sc, sc.fixed_starts, [[start, start - 1, start - 2]])


def test_cached_table_is_consistent():
    path = Path(__file__).resolve().parents[1] / "results" / "optimum.json"
    if not path.exists():
        pytest.skip("results/optimum.json not written yet")
    doc = json.loads(path.read_text())
    for row in doc["results"]:
        sc = Scenario(EnvConfig(map=row["map"], n_uavs=row["n_uavs"], actions=row["actions"]))
        assert row["lower"] >= lower_bound(sc, sc.fixed_starts)
        if row["upper"] is not None:
            assert row["lower"] <= row["upper"] <= min(row["planner_steps"].values())
        assert row["optimal"] == (row["lower"] == row["upper"])
        if row["witness"] is not None:
            assert check_witness(sc, sc.fixed_starts, row["witness"]) == row["upper"]


def test_planbench_reports_the_gap_to_the_best_bound():
    from bench.speed import plan_tables as planbench

    bounds = planbench.best_bounds()
    if ("E3", 3) not in bounds:
        pytest.skip("results/optimum.json not written yet")
    rec = {"planner": "ga", "map": "E3", "n_uavs": 3, "plan_s": 0.1, "plan_cpu_s": 0.1, "coverage": 1.0,
           "makespan_ratio": 1.2, "steps": 2 * bounds[("E3", 3)]["lower"], "lower_bound": 29, "collisions_uav": 0,
           "collisions_obstacle": 0, "n_evals": 1, "decision_ms": 0.0}
    (row,) = planbench.summarize_main([rec, dict(rec)])
    assert row["steps_over_bound_mean"] == 2.0 and row["bound_is_optimum"] == bounds[("E3", 3)]["optimal"]
    assert "2.000 (" in planbench.render_main([row])


def test_optimum_command_refuses_a_bad_task_in_one_line(tmp_path, capsys):
    from bench.cli import main

    out = tmp_path / "o.json"
    assert main(["optimum", "--maps", "E1", "nosuch:1", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nosuch:1" in err[0] and not out.exists()  # checked before any work
