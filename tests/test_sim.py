"""Simulator mechanics (paper section 3), checked on small hand-made maps, on both backends."""

import itertools

import numpy as np
import pytest

from envs import IDLE, CoverageSim, EnvConfig, Scenario, paths_to_actions, rollout
from envs.maps import parse_map

N, E, S, W, HOVER = 0, 1, 2, 3, 4
BACKENDS = ["numpy", "numba"]


def make(text, n_uavs=2, backend="numpy", **kw):
    gm = parse_map(text, "test")
    sc = Scenario(EnvConfig(n_uavs=n_uavs, **kw), gm)
    return CoverageSim(sc, 1, seed=0, backend=backend)


OPEN = "SS..\n....\n....\n....\n"


@pytest.mark.parametrize("backend", BACKENDS)
def test_blocked_moves_count_obstacle_collisions(backend):
    sim = make("S#..\n....\n....\n....\n", 1, backend)
    res = sim.step(np.array([[E]]))  # into the obstacle
    assert sim.pos[0, 0] == 0 and sim.c_obstacle[0, 0] == 1
    res2 = sim.step(np.array([[N]]))  # off the map
    assert sim.pos[0, 0] == 0 and sim.c_obstacle[0, 0] == 2
    rc = sim.sc.config.reward
    assert res.reward[0, 0] == pytest.approx(rc.move + rc.obstacle + rc.revisit)
    assert res2.reward[0, 0] == pytest.approx(rc.move + rc.obstacle + rc.revisit)


@pytest.mark.parametrize("backend", BACKENDS)
def test_same_target_and_swap_collide(backend):
    sim = make("S.S.\n....\n....\n....\n", 2, backend)  # UAVs at (0,0) and (0,2)
    sim.step(np.array([[E, W]]))  # both into (0,1)
    assert list(sim.pos[0]) == [0, 2] and list(sim.c_uav[0]) == [1, 1]
    sim2 = make(OPEN, 2, backend)  # at (0,0) and (0,1)
    sim2.step(np.array([[E, W]]))  # swap
    assert list(sim2.pos[0]) == [0, 1] and list(sim2.c_uav[0]) == [1, 1]


@pytest.mark.parametrize("backend", BACKENDS)
def test_collision_cascades_to_a_follower(backend):
    # A at (0,0) follows B at (0,1); B bumps the border and stays, so A must stay too
    sim = make(OPEN, 2, backend)
    sim.step(np.array([[E, N]]))
    assert list(sim.pos[0]) == [0, 1]
    assert sim.c_obstacle[0, 1] == 1 and list(sim.c_uav[0]) == [1, 1]
    # a follower into a cell that is being vacated is fine
    sim = make(OPEN, 2, backend)
    sim.step(np.array([[E, E]]))
    assert list(sim.pos[0]) == [1, 2] and sim.c_uav.sum() == 0


@pytest.mark.parametrize("backend", BACKENDS)
def test_nfz_entry_counted_once_per_entry(backend):
    sim = make("SNN.\n....\n....\n....\n", 1, backend)
    rc = sim.sc.config.reward
    r = sim.step(np.array([[E]])).reward[0, 0]  # enter
    sim.step(np.array([[E]]))  # within: no new entry
    assert sim.c_nfz[0, 0] == 1
    assert r == pytest.approx(rc.move + rc.nfz)  # NFZ is not coverable: not new, not a revisit
    sim.step(np.array([[E]]))  # leave to (0,3): new cell
    sim.step(np.array([[W]]))  # re-enter
    assert sim.c_nfz[0, 0] == 2
    assert sim.c_revisit[0, 0] == 0


@pytest.mark.parametrize("backend", BACKENDS)
def test_energy_turns_and_hover(backend):
    sim = make(OPEN, 1, backend, actions=5)
    e = sim.sc.config.energy
    steps = [(E, e.move), (E, e.move), (S, e.move + e.turn90), (N, e.move + e.reversal), (HOVER, e.hover)]
    total = 0.0
    for a, cost in steps:
        sim.step(np.array([[a]]))
        total += cost
        assert sim.energy[0, 0] == pytest.approx(total)
    assert sim.c_turns[0, 0] == 2


@pytest.mark.parametrize("backend", BACKENDS)
def test_diagonal_energy_and_45_degree_turns(backend):
    sim = make(OPEN, 1, backend, actions=8)
    e = sim.sc.config.energy
    sim.step(np.array([[E]]))
    sim.step(np.array([[5]]))  # SE: 45 degrees
    assert sim.energy[0, 0] == pytest.approx(e.move + e.diagonal + e.turn90 / 2)


@pytest.mark.parametrize("backend", BACKENDS)
def test_t1_straight_bonus_and_t3_reversal(backend):
    sim = make(OPEN, 1, backend, actions=4, reward={"kind": "T1"}, i_max=50)
    rc = sim.sc.config.reward
    rs = [sim.step(np.array([[a]])).reward[0, 0] for a in (S, S, S)]
    assert rs[1] == pytest.approx(rc.move + rc.straight2)
    assert rs[2] == pytest.approx(rc.move + rc.straight3)
    sim = make(OPEN, 1, backend, actions=4, reward={"kind": "T3"}, i_max=50)
    sim.step(np.array([[S]]))
    r = sim.step(np.array([[N]])).reward[0, 0]  # reversal onto a covered cell
    assert r == pytest.approx(rc.move + rc.reversal + rc.revisit)


@pytest.mark.parametrize("backend", BACKENDS)
def test_full_coverage_terminates_with_r1(backend):
    gm = parse_map("S...\n####\n####\n####\n", "t")
    sim = CoverageSim(Scenario(EnvConfig(n_uavs=1, i_max=10), gm), 1, backend=backend)
    rc = sim.sc.config.reward
    for _k in range(2):
        assert not sim.step(np.array([[E]])).done[0]
    res = sim.step(np.array([[E]]))
    assert res.terminated[0] and not res.truncated[0]
    assert sim.full_step[0] == 3
    r1 = rc.terminal * (4 * 10) / (4 * 3)
    assert res.reward[0, 0] == pytest.approx(rc.move + rc.new_cell + r1)
    m = sim.episode_metrics(0)
    assert m.coverage == 1.0 and m.full_coverage and m.full_coverage_step == 3 and m.makespan_ratio == 1.0


@pytest.mark.parametrize("backend", BACKENDS)
def test_truncation_at_i_max_and_r2(backend):
    sim = make(OPEN, 1, backend, i_max=3, reward={"kind": "T2"})
    for _ in range(2):
        assert not sim.step(np.array([[N]])).done[0]
    res = sim.step(np.array([[N]]))
    assert res.truncated[0] and not res.terminated[0]
    rc = sim.sc.config.reward
    assert res.reward[0, 0] == pytest.approx(rc.move + rc.obstacle + rc.revisit + rc.terminal)
    m = sim.episode_metrics(0)
    assert not m.full_coverage and m.full_coverage_step is None
    assert m.makespan_ratio == pytest.approx(3 / m.lower_bound)


@pytest.mark.parametrize("backend", BACKENDS)
def test_footprint_covers_a_window(backend):
    sim = make(OPEN, 1, backend, footprint=(3, 3))
    assert sim.n_covered[0] == 4  # corner start sees a 2x2 part of its 3x3 window
    sim.step(np.array([[S]]))
    sim.step(np.array([[E]]))  # at (1,1): sees rows 0-2, cols 0-2
    assert sim.n_covered[0] == 9


def test_idle_stays_without_penalty():
    sim = make(OPEN, 1, "numpy")
    r = sim.step(np.array([[IDLE]])).reward
    assert r[0, 0] == 0 and sim.pos[0, 0] == 0 and sim.c_revisit[0, 0] == 0
    assert sim.energy[0, 0] == pytest.approx(sim.sc.config.energy.hover)


@pytest.mark.parametrize("actions,uavs,reward,fp", list(itertools.product(
    (4, 5, 8), (1, 3, 8), ("T1", "T2", "T3", "shaped"), ((1, 1), (3, 2)))))
def test_numba_step_equals_numpy_step(actions, uavs, reward, fp):
    cfg = EnvConfig(map="E2", n_uavs=uavs, actions=actions, footprint=fp, starts="random").replace(reward=reward)
    sims = [CoverageSim(cfg, 8, seed=1, backend=b) for b in BACKENDS]
    rng = np.random.default_rng(0)
    for _ in range(150):
        a = rng.integers(-1, actions, (8, uavs))
        r1, r2 = (s.step(a) for s in sims)
        np.testing.assert_allclose(r1.reward, r2.reward, atol=1e-5)
        assert np.array_equal(r1.terminated, r2.terminated) and np.array_equal(r1.truncated, r2.truncated)
        for name in ("pos", "covered", "n_covered", "heading", "t", "full_step", "c_obstacle", "c_uav",
                     "c_nfz", "c_revisit", "c_turns"):
            assert np.array_equal(getattr(sims[0], name), getattr(sims[1], name)), name
        np.testing.assert_allclose(sims[0].energy, sims[1].energy)
        if r1.done.any():
            for s in sims:
                s.reset(mask=r1.done)


def test_observation_channels():
    sim = make("SSN.\n.#..\n....\n....\n", 2, "numpy")
    obs = sim.observe()
    assert obs.shape == (1, 2, 4, 4, 4) and obs.dtype == np.uint8
    o0, o1 = obs[0]
    assert o0[0, 1, 1] == 2 and o0[0, 0, 2] == 1 and o0[0, 0, 0] == 0  # obstacle 2, NFZ 1
    assert o0[1, 0, 0] == 1 and o0[1].sum() == 1 and o0[2, 0, 1] == 1 and o0[2].sum() == 1
    assert o1[1, 0, 1] == 1 and o1[2, 0, 0] == 1
    assert o0[3].sum() == 2 and (o0[3] == o1[3]).all()


def test_ego_view_is_centred_and_padded():
    sim = make(OPEN, 2, "numpy", view="ego", ego_radius=2)
    obs = sim.observe()
    assert obs.shape == (1, 2, 4, 5, 5)
    o0 = obs[0, 0]
    assert o0[1, 2, 2] == 1 and o0[1].sum() == 1
    assert (o0[0, :2, :] == 2).all() and (o0[0, :, :2] == 2).all()  # off-map rows/cols above/left
    assert o0[2, 2, 3] == 1  # the other UAV one cell east
    assert o0[3, 2, 2] == 1 and o0[3, 2, 3] == 1


def test_lower_bound():
    sc = Scenario(EnvConfig(map="E1", n_uavs=3))
    starts = sc.fixed_starts
    dist = sc.distances_from(starts)
    lb = sc.lower_bound(starts)
    assert lb == max(-(-(sc.n_coverable - 3) // 3), int(dist[sc.coverable].max()))


def test_rollout_matches_stepping_and_paths():
    cfg = EnvConfig(map="E1", n_uavs=2)
    sc = Scenario(cfg)
    # UAV 0 sweeps right along row 0... (starts at (0,0), (0,1))
    p0 = [0, 12, 24]
    p1 = [1, 2, 3, 4]
    acts = paths_to_actions(sc, [p0, p1])
    assert acts.shape == (2, 3) and acts[0, 2] == IDLE
    m = rollout(sc, acts)
    sim = CoverageSim(sc, 1)
    for t in range(3):
        sim.step(acts[None, :, t])
    assert m == sim.episode_metrics(0)
    assert m.steps == 3 and m.coverage == pytest.approx(7 / sc.n_coverable)
    with pytest.raises(ValueError, match="not a move"):
        paths_to_actions(sc, [[0, 2], [1, 13]])


def test_mixed_starts_use_the_map_cells_in_about_half_the_episodes():
    cfg = EnvConfig(map="E3", n_uavs=3, starts="mixed")
    a, b = CoverageSim(cfg, 200, seed=5), CoverageSim(cfg, 200, seed=5)
    assert np.array_equal(a.starts, b.starts)
    on_map = (a.starts == a.sc.map_starts).all(1)
    assert 70 < on_map.sum() < 130
    assert all(len(set(row)) == 3 and a.sc.coverable[row].all() for row in a.starts[~on_map])


def test_same_seed_same_random_starts():
    cfg = EnvConfig(map="E2", n_uavs=4, starts="random")
    a, b = CoverageSim(cfg, 8, seed=5), CoverageSim(cfg, 8, seed=5)
    assert np.array_equal(a.starts, b.starts)
    assert not np.array_equal(a.starts, CoverageSim(cfg, 8, seed=6).starts)


def _ego_reference(sim, r):
    """The ego window written out cell by cell."""
    sc, B, U = sim.sc, sim.B, sim.U
    side = 2 * r + 1
    out = np.zeros((B, U, 4, side, side), np.uint8)
    base, cov, pos = sim._base.reshape(sc.H, sc.W), sim.covered_grid(), sim.positions_rc()
    for b in range(B):
        for u in range(U):
            y, x = pos[b, u]
            for i in range(side):
                for j in range(side):
                    yy, xx = y - r + i, x - r + j
                    if 0 <= yy < sc.H and 0 <= xx < sc.W:
                        out[b, u, 0, i, j] = base[yy, xx]
                        out[b, u, 3, i, j] = cov[b, yy, xx]
                        out[b, u, 2, i, j] = any((pos[b, v] == (yy, xx)).all() for v in range(U) if v != u)
                    else:
                        out[b, u, 0, i, j] = 2
            out[b, u, 1, r, r] = 1
    return out


@pytest.mark.parametrize("map_name,uavs,radius", [("E3", 3, 11), ("E1", 8, 3), ("E2", 1, 5)])
def test_ego_view_equals_cell_by_cell_reference(map_name, uavs, radius):
    sim = CoverageSim(EnvConfig(map=map_name, n_uavs=uavs, view="ego", ego_radius=radius, starts="random"), 2,
                      seed=1)
    rng = np.random.default_rng(0)
    for _ in range(8):
        res = sim.step(rng.integers(0, 4, (2, uavs)))
        assert np.array_equal(sim.observe(), _ego_reference(sim, radius))
        if res.done.any():
            sim.reset(mask=res.done)


def _frontier_reference(sim):
    """Moves to the nearest uncovered coverable cell, by a breadth-first search from every cell."""
    from collections import deque

    from envs.config import FRONTIER_CAP

    sc = sim.sc
    out = np.full((sim.B, sc.HW), FRONTIER_CAP, np.int64)
    moves = [a for a in range(sc.n_actions) if sc.action_moves[a]]
    for b in range(sim.B):
        for c0 in np.flatnonzero(sc.coverable):
            seen, q = {int(c0)}, deque([(int(c0), 0)])
            while q:
                c, d = q.popleft()
                if not sim.covered[b, c]:
                    out[b, c0] = min(d, FRONTIER_CAP)
                    break
                for a in moves:
                    n = int(sc.next_cell[c, a])
                    if not sc.blocked[c, a] and sc.coverable[n] and n not in seen:
                        seen.add(n)
                        q.append((n, d + 1))
    return out


@pytest.mark.parametrize("backend", BACKENDS)
def test_frontier_channel_is_the_distance_to_the_nearest_uncovered_cell(backend):
    # everything covered but (3,1), below the no-fly cell (2,1): (0,2) reaches it round the obstacles
    sim = make("SS.#\n.###\n.N.#\n...#\n", 2, backend, frontier=True)
    sim.covered[0, : sim.sc.HW] = sim.sc.coverable
    sim.covered[0, 13] = False
    d = sim.frontier_distance()[0].reshape(4, 4)[:, :3]
    assert d[3].tolist() == [1, 0, 1] and d[2, 0] == d[2, 2] == 2
    assert d[1, 0] == 3 and d[0].tolist() == [4, 5, 6]
    assert d[1, 1] == d[1, 2] == d[2, 1] == 63  # obstacles and the no-fly cell read the cap
    sim.covered[0, 13] = True
    assert (sim.frontier_distance() == 63).all()  # nothing left to cover
    sim.covered[0, 13] = False
    obs = sim.observe()
    assert obs.shape == (1, 2, 5, 4, 4) and np.array_equal(obs[0, 0, 4], obs[0, 1, 4])
    assert np.array_equal(obs[0, 0, 4, :, :3], d) and sim.sc.observation_high == 63


@pytest.mark.parametrize("map_name,actions,uavs", [("E1", 4, 3), ("E3", 4, 2), ("E2", 8, 5)])
def test_frontier_channel_equals_a_search_from_every_cell_on_both_backends(map_name, actions, uavs):
    cfg = EnvConfig(map=map_name, n_uavs=uavs, actions=actions, frontier=True, starts="random", view="ego",
                    ego_radius=4)
    sims = [CoverageSim(cfg, 3, seed=2, backend=b) for b in BACKENDS]
    rng = np.random.default_rng(1)
    for _ in range(40):
        want = _frontier_reference(sims[0])
        for s in sims:
            assert np.array_equal(s.frontier_distance(), want)
        ego = sims[1].observe()
        assert np.array_equal(ego, sims[0].observe()) and ego.shape[2] == 5
        # the window's centre holds the UAV's own cell's distance; off-map cells read the cap
        assert np.array_equal(ego[:, :, 4, 4, 4], np.take_along_axis(want, sims[0].pos, 1))
        acts = rng.integers(0, actions, (3, uavs))
        res = [s.step(acts) for s in sims]
        for s in sims:
            s.reset(mask=res[0].done)
