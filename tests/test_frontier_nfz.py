"""``frontier_nfz``: the frontier channel's distances may cross no-fly cells (flyable at a penalty)."""

import numpy as np
import pytest

from envs.config import FRONTIER_CAP, EnvConfig
from envs.sim import CoverageSim

MAP = "S...\n###N\n....\n####\n"  # the bottom row is reached only across the no-fly cell


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_a_region_behind_a_no_fly_cell_is_seen_only_with_frontier_nfz(tmp_path, backend):
    path = tmp_path / "m.txt"
    path.write_text(MAP)
    rows = []
    for via in (False, True):
        cfg = EnvConfig(map=str(path), n_uavs=1, frontier=True, frontier_nfz=via, view="ego")
        sim = CoverageSim(cfg, 1, seed=0, backend=backend)
        sim.reset()
        for a in (1, 1, 1):  # east along the top row: it is covered, the bottom row is not
            sim.step(np.array([[a]]))
        rows.append(sim.frontier_distance()[0].reshape(4, 4))
    without, with_ = rows
    assert (without[0] == FRONTIER_CAP).all() and without[1, 3] == FRONTIER_CAP
    assert with_[1, 3] == 1 and with_[0, 3] == 2 and with_[0, 0] == 5 and (with_[2] == 0).all()


def test_the_setting_reaches_the_observation():
    from planners import make_planner

    p = make_planner("ppo", EnvConfig(map="E1"), frontier=True, frontier_nfz=True)
    assert p.config.frontier_nfz and p.scenario.config.frontier_nfz
    with pytest.raises(ValueError, match="frontier_nfz"):
        EnvConfig(frontier_nfz="yes")
