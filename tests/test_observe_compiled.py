"""The compiled observations (envs/_kernel.py) equal the numpy reference of envs/sim/observe.py."""

from __future__ import annotations

import numpy as np
import pytest

from envs.config import EnvConfig
from envs.sim import CoverageSim

pytest.importorskip("numba")

SETTINGS = [
    {"map": "E1", "n_uavs": 3},
    {"map": "maze:10:10:0", "n_uavs": 8},
    {"map": "random:7:13:2", "n_uavs": 1, "frontier": True},
    {"map": "E2", "n_uavs": 4, "sensing": 2},
    {"map": "random:9:9:1", "n_uavs": 5, "sensing": 3, "frontier": True},
]


@pytest.mark.parametrize("kw", SETTINGS)
@pytest.mark.parametrize("radius", [1, 5, 7])
def test_compiled_observations_equal_numpy(kw, radius):
    cfg = EnvConfig(view="ego", ego_radius=radius, **kw)
    fast, ref = (CoverageSim(cfg, 6, seed=3, backend=b) for b in ("numba", "numpy"))
    rng = np.random.default_rng(0)
    some = np.array([4, 1])
    for t in range(30):
        for view in ("ego", "full"):
            want = ref.observe(view)
            assert fast.observe(view).dtype == np.uint8
            np.testing.assert_array_equal(fast.observe(view), want)
            np.testing.assert_array_equal(fast._observe_compiled(view, None), want)  # the kernel at any size
            np.testing.assert_array_equal(fast._observe_compiled(view, some), want[some])
        a = rng.integers(0, fast.sc.n_actions, (6, fast.U))
        done = fast.step(a).done
        assert np.array_equal(done, ref.step(a).done)
        if done.any():
            fast.reset(mask=done, seed=t)
            ref.reset(mask=done, seed=t)


def test_every_element_is_written():
    # the kernels write into np.empty: garbage left in a reused buffer must never show
    cfg = EnvConfig(map="E1", n_uavs=3, view="ego", ego_radius=4, frontier=True)
    sim = CoverageSim(cfg, 4, seed=0, backend="numba")
    from envs._kernel import ego_obs_kernel, full_obs_kernel

    want_ego, want_full = sim.observe("ego"), sim.observe("full")
    cov, fr = sim.covered, sim.frontier_distance()
    ego = np.full_like(want_ego, 77)
    ego_obs_kernel(ego, sim.pos, sim._cells0, cov, fr, sim.sc.W, 4, 63)
    full = np.full(want_full.shape, 77, np.uint8)
    full_obs_kernel(full.reshape(-1, sim.sc.HW), sim.pos, sim._cells0, cov, fr, sim.sc.n_channels)
    np.testing.assert_array_equal(ego, want_ego)
    np.testing.assert_array_equal(full, want_full)


@pytest.mark.parametrize("kw", [SETTINGS[0], SETTINGS[4]])
@pytest.mark.parametrize("radius", [2, 5])
def test_the_kernel_of_one_window_side_equals_numpy(kw, radius):
    # from EGO_SPECIALISED windows on, the kernel compiled for the side writes the ego windows
    from envs.sim.observe import EGO_SPECIALISED

    cfg = EnvConfig(view="ego", ego_radius=radius, **kw)
    n = -(-EGO_SPECIALISED // cfg.n_uavs)
    fast, ref = (CoverageSim(cfg, n, seed=5, backend=b) for b in ("numba", "numpy"))
    rng = np.random.default_rng(1)
    for t in range(25):
        np.testing.assert_array_equal(fast.observe(), ref.observe())
        a = rng.integers(0, fast.sc.n_actions, (n, fast.U))
        done = fast.step(a).done
        ref.step(a)
        if done.any():
            fast.reset(mask=done, seed=t)
            ref.reset(mask=done, seed=t)


def test_every_copy_ending_in_one_step():
    # copies that start together and share i_max all end in one step: the new episodes' observations are a
    # new array, final_obs the ended one, as when only some copies end
    from envs.batched import BatchedCoverageEnv

    cfg = EnvConfig(map="E1", n_uavs=3, i_max=5, view="ego", ego_radius=3)
    env = BatchedCoverageEnv(cfg, 6)
    first, _ = env.reset(seed=0)
    sim = CoverageSim(cfg, 6, seed=0)
    sim.reset(starts=env.sims[0].starts)
    a = np.ones((6, 3), np.int64)
    for _ in range(5):
        obs, _, term, trunc, info = env.step(a)
        sim.step(a)
    assert (term | trunc).all() and info["_final_obs"].all()
    np.testing.assert_array_equal(info["final_obs"], sim.observe())
    np.testing.assert_array_equal(obs, first)
    assert obs is not info["final_obs"] and (info["metric_steps"] == 5).all()
