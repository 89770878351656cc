"""The joint-move rule (envs.sim.shield): no joint action it passes lets two UAVs collide, on any map, action
set, fleet or simulator backend; it leaves conflict-free actions alone; the learners use it only when asked
(the paper's setting keeps the unshielded simulator)."""

import numpy as np
import pytest

from envs import EnvConfig
from envs.sim import WAIT, CoverageSim, joint_move_rule
from planners import make_planner

MAPS = ["E1", "E3", "maze:12:12:3", "rooms:16:16:2", "random:10:10:4", "random:8:8:11"]


@pytest.mark.parametrize("backend", ["numpy", "numba"])
@pytest.mark.parametrize("actions", [4, 5, 8])
@pytest.mark.parametrize("spec", MAPS)
def test_no_uav_collision_under_random_joint_actions(spec, actions, backend):
    rng = np.random.default_rng(abs(hash((spec, actions, backend))) % 2**32)
    for n_uavs in (2, 3, 8):
        sim = CoverageSim(EnvConfig(map=spec, n_uavs=n_uavs, actions=actions), 6, seed=1, backend=backend)
        sim.reset(seed=int(rng.integers(1000)))
        for t in range(150):
            a = rng.integers(0, actions, size=(6, n_uavs))
            pref = rng.normal(size=(6, n_uavs, actions)) if t % 2 else None  # a policy's logits, or none
            res = sim.step(joint_move_rule(sim.sc, sim.pos, a, preference=pref))
            assert int(sim.c_uav.sum()) == 0
            if res.done.any():
                sim.reset(mask=res.done)


def test_packed_fleet_head_on_and_swap():
    """Two UAVs side by side asked to swap, a third moving away from them: the two hold, no crash."""
    sim = CoverageSim(EnvConfig(map="E1", n_uavs=3, actions=5), 1, backend="numpy")
    sc = sim.sc
    free = np.flatnonzero(sc.coverable & ~sc.nfz)
    # three free cells in one row, next to each other
    row = next(c for c in free if c + 1 in free and c + 2 in free and (c % sc.W) + 2 < sc.W)
    sim.reset(starts=np.array([row, row + 1, row + 2]))
    east, west = 1, 3  # 5-action set: N, E, S, W, hover
    assert sc.next_cell[row, east] == row + 1 and sc.next_cell[row + 1, west] == row
    a = joint_move_rule(sc, sim.pos, np.array([[east, west, east]]))
    # the swap: UAV 1 gives way, so UAV 0 cannot enter its cell either; UAV 2 moves on
    assert a[0].tolist() == [WAIT, WAIT, east]
    sim.step(a)
    assert int(sim.c_uav.sum()) == 0


def test_conflict_free_actions_unchanged():
    sim = CoverageSim(EnvConfig(map="E2", n_uavs=3, actions=4), 4, seed=2)
    sim.reset(seed=5)
    rng = np.random.default_rng(0)
    kept = 0
    for _ in range(50):
        a = rng.integers(0, 4, size=(4, 3))
        out = joint_move_rule(sim.sc, sim.pos, a)
        tgt = sim.sc.next_cell[sim.pos, a]
        for b in range(4):
            t, p = tgt[b], sim.pos[b]
            clash = len(set(t.tolist())) < 3 or any(t[i] == p[j] and t[j] == p[i] and t[i] != p[i]
                                                     for i in range(3) for j in range(i + 1, 3))
            if not clash:
                assert (out[b] == a[b]).all()
                kept += 1
        sim.step(out)
    assert kept > 0


def test_off_by_default_and_in_the_papers_setting():
    """The learners' default (and so the paper's-setting rows, which set nothing) is the unshielded simulator."""
    from planners import PLANNERS

    for name in ("ppo", "a2c", "pg", "recurrent_ppo"):
        assert PLANNERS[name].Settings().shield is False


def test_a_learner_acting_through_the_rule_never_collides():
    from bench.evaluate import evaluate

    cfg = EnvConfig(map="E3", n_uavs=8, actions=4)
    planner = make_planner("ppo", cfg, seed=0, shield=True, n_copies=2, n_steps=8)
    planner.fit(64)  # an almost untrained policy: close to random moves, many would-be conflicts
    summary = evaluate(planner, episodes=2, seed=0).summary()
    assert summary["collisions_uav"] == 0


def test_with_preferences_a_held_uav_takes_its_best_free_action():
    """Two UAVs asked to swap: with preferences, each gives way by its next preferred free move, not a hold."""
    sim = CoverageSim(EnvConfig(map="E1", n_uavs=2, actions=4), 1, backend="numpy")
    sc = sim.sc
    free = set(np.flatnonzero(sc.coverable & ~sc.nfz).tolist())
    # two side-by-side cells, a free cell below the second one
    c = next(c for c in sorted(free) if c + 1 in free and c + 1 + sc.W in free and (c % sc.W) + 1 < sc.W)
    sim.reset(starts=np.array([c, c + 1]))
    east, west = 1, 3  # 4-action set: N, E, S, W
    pref = np.zeros((1, 2, 4))
    pref[0, 0] = [0.0, 3.0, 0.0, 0.0]  # UAV 0: east first (into UAV 1's cell)
    pref[0, 1] = [0.0, 1.0, 2.0, 3.0]  # UAV 1: west first (into UAV 0's cell), then south
    a = joint_move_rule(sc, sim.pos, np.array([[east, west]]), preference=pref)
    assert WAIT not in a[0].tolist() and a[0, 0] != east  # the swap is off; both find a free move
    before = sim.pos.copy()
    sim.step(a)
    assert int(sim.c_uav.sum()) == 0 and (sim.pos != before).all()
