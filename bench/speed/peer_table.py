"""``uavbench bench env --peers``: this repo's envs beside jumanji's Cleaner and pogema, on one core.

Each peer runs in its own venv (``make peers``: ``.venv-peers-jumanji``, ``.venv-peers-pogema``, pinned in
``bench/speed/peers/requirements-*.txt``), as a runner process started with that venv's interpreter
(``bench/speed/peers/run_jumanji.py``, ``run_pogema.py``: one JSON request a line,
:mod:`bench.speed.peers._protocol`); it inherits this
process's core, with one thread for OpenMP and XLA. This side is timed in this process with the loop of
:mod:`bench.speed.env`, every layer of a cell in interleaved rounds with the peer's (best round of each).

Cleaner rows: Cleaner's raw step at ``R x C`` (a maze drawn per copy) with U agents and B copies, under
``jit`` + ``vmap``, its observation returned (the grid, the agents' cells, the action mask), against
:class:`envs.batched.BatchedCoverageEnv` on a ``maze:R:C:0`` map with every UAV's image built, the whole
map (``full``, the grid's size) and an ego window of radius 5; Cleaner's actions drawn on the host by numpy
(as ours) and, second column, inside its compiled step. pogema rows: U agents, B copies of a ``size x size``
map of obstacle density ``density`` with windows of radius 5, against our simulator (``step`` + ``observe``
on the ego view, radius 5, a ``random:size:size:0`` map) and B copies of our PettingZoo env (the same view,
dicts per agent). Ratios are ours / peer.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from bench.cli.common import UsageError
from bench.speed.loop import random_steps as _random_steps
from bench.speed.loop import rate as _rate
from envs.config import EnvConfig
from envs.sim import CoverageSim

HERE = Path(__file__).resolve().parent / "peers"  # the runners, their requirements and setup.sh
ROOT = HERE.parents[2]
PEERS = ("jumanji", "pogema")
#: one thread everywhere in a peer: the core is pinned, and XLA's and OpenMP's pools would only contend
ONE_THREAD = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "JAX_PLATFORMS": "cpu",
              "XLA_FLAGS": "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1",
              "TF_CPP_MIN_LOG_LEVEL": "3", "PYTHONWARNINGS": "ignore"}


def peer_python(name: str, venv_dir: Path = ROOT) -> Path:
    """The interpreter of peer ``name``'s venv, or a one-line :class:`UsageError` when it is not set up."""
    py = venv_dir / f".venv-peers-{name}" / "bin" / "python"
    if not py.is_file():
        raise UsageError(f"{py.parent.parent}: no {name} environment (set the peers up with `make peers`)")
    return py


class Peer:
    """A peer's runner process: :meth:`rate` times one cell there."""

    def __init__(self, name: str, python: Path):
        self.name = name
        self._err = tempfile.TemporaryFile("w+")  # the peer's warnings, shown only when it fails
        self.proc = subprocess.Popen([str(python), str(HERE / f"run_{name}.py")], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, stderr=self._err, text=True,
                                     env={**os.environ, **ONE_THREAD})
        self.versions: dict[str, str] = self._read()["versions"]

    def _read(self) -> dict[str, Any]:
        line = self.proc.stdout.readline() if self.proc.stdout else ""
        if not line:
            self._err.seek(0)
            tail = [ln for ln in self._err.read().splitlines() if ln.strip()][-1:] or ["no output"]
            raise UsageError(f"{HERE / f'run_{self.name}.py'}: the {self.name} runner ended: {tail[0]}")
        out: dict[str, Any] = json.loads(line)
        if "error" in out:
            raise UsageError(f"{HERE / f'run_{self.name}.py'}: {out['error']}")
        return out

    def rate(self, cell: dict[str, Any], seconds: float) -> float:
        """Agent-steps per second of the peer's CPU time on ``cell`` over ``seconds``."""
        assert self.proc.stdin
        self.proc.stdin.write(json.dumps({"cell": cell, "seconds": seconds}) + "\n")
        self.proc.stdin.flush()
        return float(self._read()["rate"])

    def close(self) -> None:
        if self.proc.poll() is None and self.proc.stdin:
            self.proc.stdin.write('{"quit": true}\n')
            self.proc.stdin.close()
            self.proc.wait(timeout=30)
        self._err.close()


def batched_stepper(map_name: str, copies: int, uavs: int, view: str, radius: int = 5) -> tuple[Any, int]:
    """One step of the batched env with random actions (auto-reset) and its agent count."""
    from envs.batched import BatchedCoverageEnv

    env = BatchedCoverageEnv(EnvConfig(map=map_name, n_uavs=uavs, view=view, ego_radius=radius), copies)
    env.reset(seed=0)
    rng, shape, n_a = np.random.default_rng(0), (copies, uavs), env.n_actions

    def step() -> None:
        env.step(rng.integers(0, n_a, shape))

    return step, copies * uavs


def pz_stepper(map_name: str, copies: int, uavs: int, radius: int = 5) -> tuple[Any, int]:
    """One step of ``copies`` PettingZoo envs in turn (random action dicts, reset when the episode ends)."""
    from envs.pz import CoverageParallelEnv

    envs = [CoverageParallelEnv(map=map_name, n_uavs=uavs, view="ego", ego_radius=radius) for _ in range(copies)]
    for i, e in enumerate(envs):
        e.reset(seed=i)
    rng, agents, n_a = np.random.default_rng(0), envs[0].possible_agents, envs[0].config.actions

    def step() -> None:
        for e, row in zip(envs, rng.integers(0, n_a, (copies, uavs)).tolist(), strict=True):
            e.step(dict(zip(agents, row, strict=True)))
            if not e.agents:
                e.reset()

    return step, copies * uavs


def sim_ego_stepper(map_name: str, copies: int, uavs: int, radius: int = 5) -> tuple[Any, int]:
    """Our simulator's ``step`` + ``observe`` on the ego view (the ended copies reset)."""
    sim = CoverageSim(EnvConfig(map=map_name, n_uavs=uavs, view="ego", ego_radius=radius), copies, seed=0)
    return _random_steps(sim, np.random.default_rng(0)), copies * uavs


def _rounds(timers: dict[str, Callable[[float], float]], seconds: float, rounds: int) -> dict[str, float]:
    # every timer given seconds / rounds per round, interleaved; the best round of each
    best = dict.fromkeys(timers, 0.0)
    for _ in range(rounds):
        for name, timer in timers.items():
            best[name] = max(best[name], timer(seconds / rounds))
    return best


def _ours(stepper: tuple[Any, int]) -> Callable[[float], float]:
    step, n = stepper
    return lambda s: _rate(step, n, s)


def _theirs(peer: Peer, cell: dict[str, Any]) -> Callable[[float], float]:
    return lambda s: peer.rate(cell, s)


def cleaner_rows(peer: Peer, agents: tuple[int, ...], copies: tuple[int, ...], seconds: float, rounds: int,
                 size: int = 10) -> list[dict[str, Any]]:
    """The Cleaner rows (see the module docstring)."""
    rows = []
    for u in agents:
        for b in copies:
            cell = {"env": "cleaner", "rows": size, "cols": size, "agents": u, "copies": b}
            m = f"maze:{size}:{size}:0"
            best = _rounds({"cleaner": _theirs(peer, {**cell, "actions": "host"}),
                            "cleaner_jit": _theirs(peer, {**cell, "actions": "jit"}),
                            "batched_full": _ours(batched_stepper(m, b, u, "full")),
                            "batched_ego": _ours(batched_stepper(m, b, u, "ego"))}, seconds, rounds)
            row = {"agents": u, "copies": b, "size": size, **best}
            for ours in ("batched_full", "batched_ego"):
                for peer_col in ("cleaner", "cleaner_jit"):
                    row[f"ratio_{ours}_{peer_col}"] = best[ours] / best[peer_col]
            rows.append(row)
            print(f"cleaner {u} agents x {b:>4}: cleaner {best['cleaner']:>12,.0f}"
                  f" (in jit {best['cleaner_jit']:>12,.0f})  ours full {best['batched_full']:>12,.0f}"
                  f" ego {best['batched_ego']:>12,.0f}  agent-steps/s",
                  file=sys.stderr, flush=True)
    return rows


def pogema_rows(peer: Peer, agents: int, copies: tuple[int, ...], seconds: float, rounds: int, size: int = 10,
                density: float = 0.3, radius: int = 5) -> list[dict[str, Any]]:
    """The pogema rows (see the module docstring)."""
    rows = []
    m = f"random:{size}:{size}:0"
    for b in copies:
        cell = {"env": "pogema", "size": size, "density": density, "agents": agents, "copies": b,
                "obs_radius": radius}
        best = _rounds({"pogema": _theirs(peer, cell),
                        "sim": _ours(sim_ego_stepper(m, b, agents, radius)),
                        "pz": _ours(pz_stepper(m, b, agents, radius))}, seconds, rounds)
        row = {"agents": agents, "copies": b, "size": size, "density": density, "radius": radius, **best,
               "ratio_sim": best["sim"] / best["pogema"], "ratio_pz": best["pz"] / best["pogema"]}
        rows.append(row)
        print(f"pogema {agents} agents x {b:>3}: pogema {best['pogema']:>10,.0f}  ours sim {best['sim']:>12,.0f}"
              f"  pz {best['pz']:>10,.0f}  agent-steps/s", file=sys.stderr, flush=True)
    return rows


def run_peers(seconds: float, venv_dir: Path = ROOT, cleaner_agents: tuple[int, ...] = (3, 8),
              cleaner_copies: tuple[int, ...] = (1, 16, 64, 256, 1024),
              pogema_copies: tuple[int, ...] = (1, 16, 64), rounds: int | None = None) -> dict[str, Any]:
    """Both tables (the peers' venvs checked first); a JSON-able dict with the peers' versions."""
    pythons = {name: peer_python(name, venv_dir) for name in PEERS}
    rounds = rounds or max(3, int(seconds / 0.25))
    out: dict[str, Any] = {"seconds_per_cell": seconds, "rounds": rounds, "versions": {}}
    for name, rows_of in (("jumanji", lambda p: cleaner_rows(p, cleaner_agents, cleaner_copies, seconds, rounds)),
                          ("pogema", lambda p: pogema_rows(p, 3, pogema_copies, seconds, rounds))):
        peer = Peer(name, pythons[name])
        try:
            out["versions"][name] = peer.versions
            out["cleaner" if name == "jumanji" else "pogema"] = rows_of(peer)
        finally:
            peer.close()
    return out


def peers_markdown(res: dict[str, Any]) -> list[str]:
    """The two tables of :func:`run_peers` as markdown lines."""
    lines = ["| agents | copies | Cleaner | Cleaner, actions in the jit | ours, full view | ours, ego r = 5 | "
             "full / Cleaner | ego / Cleaner | full / Cleaner in the jit |",
             "| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    lines += [f"| {r['agents']} | {r['copies']} | {r['cleaner']:,.0f} | {r['cleaner_jit']:,.0f} | "
              f"{r['batched_full']:,.0f} | {r['batched_ego']:,.0f} | {r['ratio_batched_full_cleaner']:.2f}x | "
              f"{r['ratio_batched_ego_cleaner']:.2f}x | {r['ratio_batched_full_cleaner_jit']:.2f}x |"
              for r in res["cleaner"]]
    lines += ["", "| agents | copies | pogema | our simulator | our PettingZoo env | simulator / pogema | "
              "PettingZoo / pogema |", "| ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    lines += [f"| {r['agents']} | {r['copies']} | {r['pogema']:,.0f} | {r['sim']:,.0f} | {r['pz']:,.0f} | "
              f"{r['ratio_sim']:.2f}x | {r['ratio_pz']:.2f}x |" for r in res["pogema"]]
    v = res["versions"]
    lines += ["", f"agent-steps per second of CPU time, {res['seconds_per_cell']:g} s per layer and cell in "
              f"{res['rounds']} interleaved rounds (best round of each), one core; jumanji "
              f"{v['jumanji']['jumanji']} (jax {v['jumanji']['jax']}, {v['jumanji']['backend']}), pogema "
              f"{v['pogema']['pogema']}."]
    return lines
