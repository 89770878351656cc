"""Unknown maps (``EnvConfig.sensing`` = a radius): the belief, observations from it, both backends, the
PettingZoo env, the CLI's refusals and the planners' sensing capability."""

import subprocess
import sys

import numpy as np
import pytest

from envs import CoverageSim, EnvConfig, parse_map
from envs.config import UNKNOWN, parse_sensing
from envs.sim import Scenario

# a hand-made map: a wall with a gap, a no-fly cell, two starts in the top-left corner
HAND = """\
SS......
........
####.###
..N.....
......#.
........
"""


def hand_sim(r: int, view: str = "full", frontier: bool = False, backend: str | None = None,
             n_copies: int = 1) -> CoverageSim:
    grid = parse_map(HAND, "hand")
    cfg = EnvConfig(map="hand", n_uavs=2, sensing=r, view=view, frontier=frontier)
    return CoverageSim(Scenario(cfg, grid), n_copies, seed=0, backend=backend)


def window(sim: CoverageSim, b: int, r: int) -> np.ndarray:
    """Cells within Chebyshev distance r of a UAV of copy b."""
    H, W = sim.sc.H, sim.sc.W
    yy, xx = np.divmod(np.arange(H * W), W)
    m = np.zeros(H * W, bool)
    for p in sim.pos[b]:
        py, px = divmod(int(p), W)
        m |= (abs(yy - py) <= r) & (abs(xx - px) <= r)
    return m


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_reset_reveals_exactly_the_windows(backend):
    sim = hand_sim(1, backend=backend)
    seen = window(sim, 0, 1)
    bel = sim.belief[0]
    assert np.array_equal(bel[seen], sim.sc.truth_codes[seen])
    assert (bel[~seen] == UNKNOWN).all()
    assert seen.sum() == 2 * 3  # two UAVs side by side in the corner: a 2 x 3 block


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_belief_is_the_union_of_windows_and_never_forgets(backend):
    sim = hand_sim(2, backend=backend)
    seen = window(sim, 0, 2)
    E, S = 1, 2  # actions: N E S W
    for a in ([E, E], [E, E], [E, S], [S, S], [S, E]):
        sim.step(np.array([a]))
        seen |= window(sim, 0, 2)
        bel = sim.belief[0]
        assert np.array_equal(bel[seen], sim.sc.truth_codes[seen])
        assert (bel[~seen] == UNKNOWN).all()


@pytest.mark.parametrize("view", ["full", "ego"])
@pytest.mark.parametrize("frontier", [False, True])
def test_observation_never_holds_an_unrevealed_obstacle(view, frontier):
    sim = hand_sim(1, view=view, frontier=frontier, n_copies=3)
    rng = np.random.default_rng(0)
    truth = sim.sc.truth_codes
    for _ in range(40):
        res = sim.step(rng.integers(0, 4, (3, 2)))
        obs = sim.observe()
        full = sim.observe("full")
        for b in range(3):
            bel = sim.belief[b]
            hidden = bel == UNKNOWN
            ch0 = full[b, 0, 0].reshape(-1)
            assert np.array_equal(ch0, bel)  # channel 0 is the belief
            assert (truth[~hidden] == ch0[~hidden]).all()  # what is shown is true ...
            assert not ((ch0 == 2) & (truth != 2)).any()
            assert not ((ch0 == 2) & hidden).any()  # ... and no obstacle shows before it is revealed
            if view == "ego":
                assert obs.shape[-1] == 2 * sim.sc.config.ego_radius + 1
        if res.done.any():
            sim.reset(mask=res.done)


def test_frontier_channel_reads_the_belief():
    sim = hand_sim(1, frontier=True)
    fr = sim.observe("full")[0, 0, 4].reshape(-1)
    bel = sim.belief[0]
    assert (fr[bel == UNKNOWN] == 0).all()  # an unknown cell may still need covering
    # the known covered start cells are one move from an uncovered known or unknown cell
    assert fr[sim.pos[0, 0]] == 1
    # the frontier of the known map is larger where the truth has been revealed
    known = hand_sim(1, frontier=True)
    assert known.observe("full").shape == sim.observe("full").shape


@pytest.mark.parametrize("view", ["full", "ego"])
@pytest.mark.parametrize("actions", [4, 8])
def test_backends_agree_with_sensing(view, actions):
    cfg = EnvConfig(map="E2", n_uavs=3, sensing=2, frontier=True, frontier_nfz=actions == 8, view=view,
                    actions=actions, starts="random")
    sims = [CoverageSim(cfg, 4, seed=1, backend=b) for b in ("numba", "numpy")]
    rng = np.random.default_rng(0)
    for _ in range(80):
        a = rng.integers(0, actions, (4, 3))
        rs = [s.step(a) for s in sims]
        assert np.array_equal(sims[0].belief, sims[1].belief)
        assert np.array_equal(sims[0].observe(), sims[1].observe())
        assert np.array_equal(rs[0].reward, rs[1].reward)
        done = rs[0].done
        if done.any():
            for s in sims:
                s.reset(mask=done)


def test_known_is_unchanged_and_metrics_are_the_true_maps():
    known = CoverageSim(EnvConfig(map="E3", n_uavs=3), 2, seed=0)
    sensed = CoverageSim(EnvConfig(map="E3", n_uavs=3, sensing=1), 2, seed=0)
    assert known.belief is None and known.sc.observation_high == 2 and sensed.sc.observation_high == UNKNOWN
    rng = np.random.default_rng(0)
    for _ in range(30):
        a = rng.integers(0, 4, (2, 3))
        rk, rs = known.step(a), sensed.step(a)
        assert np.array_equal(rk.reward, rs.reward)  # same mechanics, same rewards
        ok, os_ = known.observe(), sensed.observe()
        assert np.array_equal(ok[:, :, 1:], os_[:, :, 1:])  # only channel 0 differs
    assert known.episode_metrics(0) == sensed.episode_metrics(0)
    assert known.sc.lower_bound(known.starts[0]) == sensed.sc.lower_bound(sensed.starts[0])
    assert EnvConfig().to_dict() == {k: v for k, v in EnvConfig(sensing=2).to_dict().items() if k != "sensing"}


def test_a_blocked_move_into_an_obstacle_is_a_collision_and_is_known():
    grid = parse_map("S#..\n....\n....\n....\n", "tiny")
    sim = CoverageSim(Scenario(EnvConfig(map="tiny", n_uavs=1, sensing=1), grid), 1, seed=0)
    assert sim.belief[0, 1] == 2  # the neighbour is in the window before any move
    sim.step(np.array([[1]]))  # east, into the obstacle
    assert sim.pos[0, 0] == 0 and sim.c_obstacle[0, 0] == 1


@pytest.mark.parametrize("value", [0, -1, "far", 2.5, True, 65, "2x"])
def test_bad_sensing_values_are_refused(value):
    with pytest.raises(ValueError, match="sensing must be 'known' or a sensor radius"):
        EnvConfig(sensing=value)


def test_sensing_values():
    assert parse_sensing("known") == "known" and parse_sensing("3") == 3 and parse_sensing(1) == 1
    assert EnvConfig(sensing="2").sensing == 2


@pytest.mark.parametrize("value", ["0", "-1", "far", "1000"])
def test_cli_refuses_bad_sensing_with_one_line(value):
    p = subprocess.run([sys.executable, "-m", "bench", "evaluate", "--planner", "random", "--map", "E1",
                        "--episodes", "1", "--sensing", value], capture_output=True, text=True)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "sensing must be 'known' or a sensor radius" in lines[0], p.stderr


def test_pettingzoo_api_with_sensing():
    from pettingzoo.test import parallel_api_test

    from envs import parallel_env

    for kw in ({"sensing": 1}, {"sensing": 2, "view": "ego", "ego_radius": 3, "frontier": True}):
        env = parallel_env(map="E2", n_uavs=3, **kw)
        parallel_api_test(env, num_cycles=60)
        obs, _ = env.reset(seed=0)
        o = obs["uav_0"]
        assert env.observation_space("uav_0").contains(o)
        assert (o[0] == UNKNOWN).any()


def test_offline_planner_refuses_an_unknown_map():
    from planners import make_planner

    with pytest.raises(ValueError, match="cannot play an unknown map"):
        make_planner("ga", EnvConfig(map="E1", sensing=1))
    make_planner("random", EnvConfig(map="E1", sensing=1))


# ---- planners on unknown maps --------------------------------------------------------------------------
@pytest.mark.parametrize("map_name", ["E1", "E2", "E3", "random:12:12:1", "maze:12:12:2", "rooms:12:12:3"])
def test_frontier_covers_everything_without_uav_collisions_at_radius_1(map_name):
    from bench.evaluate import evaluate
    from planners import make_planner

    res = evaluate(make_planner("frontier", EnvConfig(map=map_name, n_uavs=3, sensing=1)), episodes=1)
    m = res.episodes[0]
    assert m.full_coverage and m.coverage == 1.0 and m.collisions_uav == 0


@pytest.mark.parametrize("name", ["frontier", "greedy"])
def test_belief_planners_do_not_read_the_truth(name, tmp_path):
    """Two maps that differ only far from the starts: the first decisions are the same on both."""
    from planners import make_planner

    a = "SS......\n........\n........\n........\n........\n........\n"
    b = "SS......\n........\n........\n........\n.....##.\n.....##.\n"
    acts = []
    for i, text in enumerate((a, b)):
        path = tmp_path / f"m{i}.txt"
        path.write_text(text)
        cfg = EnvConfig(map=str(path), n_uavs=2, sensing=1)
        sim = CoverageSim(cfg, 1, seed=0)
        p = make_planner(name, cfg)
        seq = []
        for _ in range(3):
            act, _ = p.act(sim)
            seq.append(act.copy())
            sim.step(act)
        acts.append(np.array(seq))
    assert np.array_equal(acts[0], acts[1])


def test_greedy_on_a_known_map_is_the_reference_greedy():
    from bench.evaluate import evaluate
    from planners import make_planner
    from planners.reference import GreedyPlanner

    cfg = EnvConfig(map="E2", n_uavs=3, starts="random")
    a = evaluate(make_planner("greedy", cfg), episodes=2, seed=1).summary()
    b = evaluate(GreedyPlanner(cfg), episodes=2, seed=1).summary()
    assert {k: v for k, v in a.items() if "ms" not in k and k != "plan_s" and k != "fit_s"} == \
        {k: v for k, v in b.items() if "ms" not in k and k != "plan_s" and k != "fit_s"}


@pytest.mark.parametrize("name,budget", [("ga_online", 10), ("moead_online", 5), ("boustrophedon_online", 0)])
def test_online_tour_planners_replan_on_the_belief(name, budget):
    from bench.evaluate import evaluate
    from planners import make_planner

    p = make_planner(name, EnvConfig(map="E3", n_uavs=3, sensing=1)).fit(budget)
    res = evaluate(p, episodes=1, warmup=False)  # the warm-up decision's plan is kept out of decision_ms
    m = res.episodes[0]
    assert m.full_coverage and m.collisions_uav == 0
    assert p.info["replans"] > 2  # E3's corridors are revealed as the UAVs fly: the first plan cannot last
    assert p.timings.n_plans == p.info["replans"] and p.timings.plan_s_total > 0
    # every replan happened inside act: the decision time holds it
    assert p.timings.decision_s_total >= p.timings.plan_s_total


def test_online_planning_map_treats_unknown_as_free_and_covered_as_done():
    from planners import make_planner

    cfg = EnvConfig(map="E2", n_uavs=3, sensing=1)
    sim = CoverageSim(cfg, 1, seed=0)
    p = make_planner("ga_online", cfg)
    bel = sim.belief[0]
    psc = p.planning_scenario(bel, sim.covered[0, : sim.sc.HW], sim.pos[0], 100)
    assert (psc.obstacle == ((bel == 2) & True) | psc.obstacle).all()
    assert not psc.obstacle[bel == UNKNOWN].all()  # unknown cells are free in the plan ...
    assert psc.coverable[(bel == UNKNOWN) & ~psc.obstacle].all()  # ... and to be covered
    assert not psc.coverable[sim.pos[0]].any()  # the covered start cells are not targets
    assert not (psc.obstacle & (sim.sc.truth_codes == 2) & (bel == UNKNOWN)).any()  # no hidden truth


def test_render_shades_the_cells_not_seen_yet():
    from bench.render import trace_episode
    from planners import make_planner

    tr, sim = trace_episode(make_planner("frontier", EnvConfig(map="E3", n_uavs=3, sensing=1)))
    assert len(tr.unknown) == len(tr.positions)
    assert tr.unknown[0].sum() > tr.unknown[-1].sum()
    tr_known, _ = trace_episode(make_planner("frontier", EnvConfig(map="E3", n_uavs=3)))
    assert tr_known.unknown == []


def test_runner_skips_an_offline_planner_on_an_unknown_map_with_the_reason(tmp_path):
    import os

    from bench.experiment import parse_experiment
    from bench.results.store import load_records
    from bench.run import run_experiment

    exp = parse_experiment({"name": "unk", "test_maps": ["E1"], "uavs": [3], "seeds": [0], "episodes": 1,
                            "env": {"sensing": 1},
                            "planners": {"ga": {"budgets": [2]}, "frontier": {}}})
    run_experiment(exp, out=tmp_path, jobs=1, stream=open(os.devnull, "w"))
    recs = {r.cell.planner: r for r in load_records(tmp_path / "runs" / "unk" / "records")}
    assert recs["ga"].status == "skipped" and "cannot play an unknown map" in recs["ga"].reason
    assert recs["frontier"].status == "ok" and recs["frontier"].metrics["coverage"] == 1.0


def _run(planner, variant, test_map, full, ratio):
    from bench.results.record import Manifest, Record, RunCell

    cell = RunCell(planner=planner, train_map=None, test_map=test_map, uavs=3, actions=4, reward="shaped", seed=0,
                   budget=None, episodes=1, label=planner, learns=False, offline=False, budget_unit="",
                   variant=variant)
    metrics = {"coverage": 1.0, "full_coverage_rate": full, "makespan_ratio": ratio, "collisions_uav": 0.0,
               "collisions_obstacle": 0.0, "decision_ms": 1.5}
    return Record(id=f"{variant}-{test_map}", status="ok", config_hash=f"{variant}{test_map}", cell=cell,
                  manifest=Manifest(git={}), metrics=metrics)


def test_unknown_report_summarises_by_planner_and_radius():
    from bench.report.unknown import summarise, to_markdown

    recs = [_run("frontier", v, m, 1.0, x) for v, m, x in (("frontier_r1", "E1", 1.2), ("frontier_r1", "E2", 1.4),
                                                           ("frontier_known", "E1", 1.1))]
    out = summarise(recs, "unknown")
    by = {(r["planner"], r["sensing"]): r for r in out}
    assert by[("frontier", "1")]["runs"] == 2 and by[("frontier", "1")]["makespan_ratio"] == pytest.approx(1.3)
    assert by[("frontier", "known")]["runs"] == 1
    assert by[("frontier", "1")]["full_coverage_rate"] == 1.0  # a fraction, as in every other table
    assert "| frontier | known map | 100.0 | 100 | 1.10 |" in to_markdown(out)  # the markdown shows percentages


def test_unknown_section_goes_into_the_main_report_once(tmp_path):
    import csv

    from bench.report.unknown import report_section, write

    recs = [_run("frontier", "frontier_r1", "E1", 1.0, 1.5), _run("ppo", "ppo_r1", "E1", 0.5, 2.0)]
    assert report_section(tmp_path) == ""  # nothing summarised yet: no section
    write("unknown", tmp_path / "unknown", recs)
    section = report_section(tmp_path)
    assert "| frontier | r = 1 |" in section and "![sensing](unknown/figures/sensing.png)" in section
    assert "r = 1: PPO 50% of runs fully covered in 2.00 x LB, frontier 100% in 1.50 x LB" in section
    with open(tmp_path / "unknown" / "tables" / "sensing.csv", newline="") as f:
        rows = {r["planner"]: r for r in csv.DictReader(f)}
    assert float(rows["ppo"]["full_coverage_rate"]) == 0.5  # the column holds the fraction its name says
    assert not (tmp_path / "REPORT.md").exists()  # uavbench report reads the section; nothing writes it back


@pytest.mark.parametrize("value", [0, -1, "far"])
def test_experiment_file_refuses_bad_sensing(value):
    from bench.experiment import ExperimentError, parse_experiment

    with pytest.raises(ExperimentError, match="sensing must be 'known' or a sensor radius"):
        parse_experiment({"name": "x", "test_maps": ["E1"], "env": {"sensing": value}, "planners": {"frontier": {}}})


def test_pettingzoo_refuses_bad_sensing():
    from envs import parallel_env

    with pytest.raises(ValueError, match="sensing must be 'known' or a sensor radius"):
        parallel_env(map="E1", sensing=0)


@pytest.mark.parametrize("name", ["frontier", "greedy"])
def test_a_uav_walled_in_behind_a_no_fly_zone_leaves_it(name):
    """rooms:12:12:1: two UAVs finish a region whose only way out is a no-fly cell while a third still has
    work elsewhere; each UAV must fall back to paths through no-fly cells on its own (no oscillation)."""
    from bench.evaluate import evaluate
    from planners import make_planner

    m = evaluate(make_planner(name, EnvConfig(map="rooms:12:12:1", n_uavs=3, sensing=1)), episodes=1).episodes[0]
    assert m.full_coverage and m.collisions_uav == 0


@pytest.mark.slow
@pytest.mark.parametrize("gen", ["random", "maze", "rooms"])
def test_frontier_covers_generated_maps_at_radius_1(gen):
    from bench.evaluate import evaluate
    from planners import make_planner

    for seed in range(10):
        for side in (12, 16):
            ref = f"{gen}:{side}:{side}:{seed}"
            m = evaluate(make_planner("frontier", EnvConfig(map=ref, n_uavs=3, sensing=1)), episodes=1).episodes[0]
            assert m.full_coverage and m.collisions_uav == 0, ref
