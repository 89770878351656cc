"""Teams up to ``MAX_UAVS`` (128): the configuration, map references, the CLI's options, and 100-UAV flights."""

import numpy as np
import pytest

from bench.cli import main
from envs.config import MAX_UAVS, EnvConfig
from envs.graph import safe_move
from envs.maps import MapError, load_map, movingai_map
from envs.sim import CoverageSim

MAP100 = "starts:100:random:20:20:1"


def test_the_cap_is_128_everywhere(capsys):
    assert MAX_UAVS == 128
    EnvConfig(map="E1", n_uavs=128, starts="random")
    with pytest.raises(ValueError, match=r"1\.\.128"):
        EnvConfig(map="E1", n_uavs=129, starts="random")
    assert main(["evaluate", "--planner", "greedy", "--map", "E1", "--uavs", "129"]) == 2
    assert "--uavs: must be in 1..128, got 129" in capsys.readouterr().err
    assert main(["evaluate", "--planner", "greedy", "--map", "starts:129:random:20:20:1", "--uavs", "3"]) == 2
    err = capsys.readouterr().err
    assert "N in 1..128" in err and err.count("\n") == 1


def test_starts_reference_and_moving_ai_take_up_to_the_cap():
    assert len(load_map("starts:128:random:24:24:1").starts) == 128
    with pytest.raises(MapError, match=r"1\.\.128"):
        load_map("starts:129:random:24:24:1")
    text = "type octile\nheight 16\nwidth 16\nmap\n" + "\n".join(["." * 16] * 16) + "\n"
    assert len(movingai_map(text, n_starts=128).starts) == 128
    with pytest.raises(ValueError, match=r"1\.\.128"):
        movingai_map(text, n_starts=129)


def test_a_hundred_uavs_never_share_a_cell_or_swap():
    """UAV-UAV conflicts are resolved over all 4,950 pairs: random moves of a crowded team never end on one
    cell, and no two UAVs swap cells."""
    sim = CoverageSim(EnvConfig(map=MAP100, n_uavs=100, actions=4), 2, seed=0)
    sim.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(30):
        before = sim.pos.copy()
        sim.step(rng.integers(0, 4, (2, 100)))
        for b in range(2):
            assert len(np.unique(sim.pos[b])) == 100
            moved = before[b] != sim.pos[b]
            where = {int(p): i for i, p in enumerate(before[b])}
            for i in np.flatnonzero(moved):
                j = where.get(int(sim.pos[b, i]))
                assert j is None or sim.pos[b, j] != before[b, i]


@pytest.mark.slow
def test_a_hundred_uav_plan_flies_collision_free(capsys):
    assert main(["evaluate", "--planner", "boustrophedon", "--map", MAP100, "--uavs", "100"]) == 0
    out = capsys.readouterr().out
    rows = dict(line.split(None, 1) for line in out.splitlines() if line.strip() and len(line.split()) == 2)
    assert rows["coverage"] == "1" and rows["collisions_uav"] == "0" and rows["collisions_obstacle"] == "0"


def _safe_move_by_the_rule(u, n, pos, nxt, undecided):
    """The commit rule spelled out over every other UAV."""
    for v in range(len(pos)):
        if v != u and nxt[v] >= 0 and (nxt[v] == n or (nxt[v] == pos[u] and pos[v] == n)):
            return False
        if v != u and nxt[v] < 0 and v in undecided and pos[v] == n:
            return False
    return True


def test_safe_move_keeps_the_rule_on_lists_and_arrays():
    rng = np.random.default_rng(0)
    for _ in range(3000):
        U = int(rng.integers(1, 12))
        pos = rng.choice(30, U, replace=False)
        nxt = np.where(rng.random(U) < 0.5, rng.integers(0, 30, U), -1)
        undecided = [v for v in range(U) if nxt[v] < 0 and rng.random() < 0.7]
        u, n = int(rng.integers(U)), int(rng.integers(-1, 30))
        want = _safe_move_by_the_rule(u, n, pos, nxt, undecided)
        assert safe_move(u, n, pos, nxt, undecided) == want
        assert safe_move(u, n, pos.tolist(), nxt.tolist(), set(undecided)) == want
