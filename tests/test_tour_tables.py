"""Tour tables without (H*W)^2 all-pairs arrays: distances and next hops towards the nodes only,
equal to the old all-pairs definition; the lazy jitter rows equal the dense draw; a one-line size limit;
maps up to 256 a side."""

import numpy as np
import pytest
from scipy.sparse.csgraph import shortest_path

from bench.cli import main
from envs import EnvConfig, Scenario
from envs.graph import adjacency as _graph
from envs.maps import MAX_SIDE, load_map
from planners import tours
from planners.tours import BIG, TourModel
from planners.tours.construct import _NoiseRows


def _old_tables(sc, starts):
    """The all-pairs distance and next-hop tables the tour model used to build (the specification)."""
    def all_pairs(allowed):
        d = shortest_path(_graph(sc, allowed), method="D", directed=True, unweighted=True)
        return np.where(np.isfinite(d), d, BIG).astype(np.int64)

    free = ~sc.obstacle & ~sc.nfz
    free[starts] = True
    d_free, d_all = all_pairs(free), all_pairs(~sc.obstacle)
    use_free = d_free < BIG
    D = np.where(use_free, d_free, d_all)
    HW = sc.HW
    hop = np.full((HW, HW), -1, np.int64)
    cells = np.arange(HW)
    for a in [a for a in range(sc.n_actions) if sc.action_moves[a]]:
        n = sc.next_cell[:, a]
        real = n != cells
        ok_free = real[:, None] & use_free & free[n][:, None] & (d_free[n] == d_free - 1)
        ok_all = real[:, None] & ~use_free & (d_all[n] == d_all - 1)
        hop = np.where((hop < 0) & (ok_free | ok_all), n[:, None], hop)
    hop[cells, cells] = cells
    return D, hop


# a no-fly wall that only one route avoids, a region reached only through no-fly cells, a diagonal gap
NFZ_MAP = "SS..#....\n....#.N..\n.NNN#.N..\n......N..\n#####NN..\n....N....\n"


@pytest.mark.parametrize("ref,uavs,actions", [("E2", 3, 4), ("E3", 5, 8), ("nfz", 2, 4), ("nfz", 2, 8),
                                              ("rooms:16:16:2", 4, 5)])
def test_node_tables_equal_the_all_pairs_tables(tmp_path, ref, uavs, actions):
    if ref == "nfz":
        p = tmp_path / "nfz.txt"
        p.write_text(NFZ_MAP)
        ref = str(p)
    sc = Scenario(EnvConfig(map=ref, n_uavs=uavs, actions=actions))
    starts = sc.map_starts
    tm = TourModel(sc, starts)
    D, hop = _old_tables(sc, starts)
    cells = np.arange(sc.HW)
    assert np.array_equal(tm.dist(cells[:, None], cells[None, :]), D)  # nodes from tables, others searched
    nodes = tm.node_cell
    for e in nodes:
        passable = np.flatnonzero(~sc.obstacle)
        got = [tm.next_hop(int(c), int(e)) for c in passable if D[c, e] < BIG]
        assert got == [int(hop[c, e]) for c in passable if D[c, e] < BIG]
    assert tm.F.nbytes + tm.H.nbytes == len(nodes) * sc.HW * 3  # no (HW, HW) array is kept
    assert not any(isinstance(v, np.ndarray) and v.size >= sc.HW ** 2 for v in vars(tm).values())


def test_noise_rows_equal_the_dense_draw():
    shape = (37, 41)
    a, b = np.random.default_rng(5), np.random.default_rng(5)
    a.integers(0, 7, 3, dtype=np.int32)  # leaves a buffered 32-bit half-draw in PCG64
    b.integers(0, 7, 3, dtype=np.int32)
    dense = a.random(shape)
    lazy = _NoiseRows(b, shape)
    for i in (0, 36, 5, 5, 20):
        assert np.array_equal(lazy.row(i), dense[i])
    assert a.bit_generator.state == b.bit_generator.state  # the generator goes on as after the dense draw
    assert np.array_equal(a.integers(0, 1000, 10, dtype=np.int32), b.integers(0, 1000, 10, dtype=np.int32))
    other = np.random.Generator(np.random.MT19937(3))
    assert np.array_equal(_NoiseRows(other, shape).row(4), np.random.Generator(np.random.MT19937(3)).random(shape)[4])


def test_tour_planners_refuse_too_large_maps_with_one_line(capsys, monkeypatch):
    monkeypatch.setattr(tours.limits, "MAX_TABLE_BYTES", 10_000)
    for planner in ("ga", "moead", "boustrophedon"):
        assert main(["evaluate", "--planner", planner, "--map", "E1", "--episodes", "1"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and f"planner '{planner}': 12x12 map" in err[0] and "GiB of distance tables" in err[0]


def test_maps_up_to_256_a_side(tmp_path):
    assert MAX_SIDE == 256
    p = tmp_path / "wide.txt"
    p.write_text("S" + "." * 199 + "\n" + ("." * 200 + "\n") * 4)
    gm = load_map(p)
    assert gm.shape == (5, 200)
    assert load_map("random:100:70:1").shape == (100, 70)
    sc = Scenario(EnvConfig(map=str(p), n_uavs=1))
    assert TourModel(sc, sc.map_starts).dist(0, 999) == 199 + 4
