"""``uavbench bench env``: simulator throughput in agent-steps per second of CPU time (observations included).

Two layers are timed, with uniformly random actions drawn every step:

- ``sim``: :meth:`CoverageSim.step` + :meth:`CoverageSim.observe` (the simulator itself);
- ``vecenv``: the SB3 ``VecEnv`` bridge (``step_async``/``step_wait``: infos, auto-reset, terminal obs),
  which is what training sees and what the reference sketch implements;
- ``batched`` (its own table, ``--batched-copies``): :class:`envs.batched.BatchedCoverageEnv` (arrays of infos,
  auto-reset, final observations, seeding per copy) against the simulator's ``step`` + ``observe`` on the same
  task, 3 UAVs with ego observations, in interleaved rounds (best round of each), as a ratio.

With ``--reference`` (default: ``../shared/reference/sketch_env.py`` when it exists) the plain sketch is
timed in the same process, on the same core, with the same loop, so the ratio is like for like. The layers
of a cell are timed in interleaved rounds (one per 0.25 s of ``--seconds``, at least 3) and each keeps its
best round: load from other work only ever slows a round down, and it then falls on all layers alike.

With ``--sensing R`` the simulator is timed a second time on the unknown map (``EnvConfig.sensing = R``:
the belief updated every step, observations from it), in the same process, and the cost is reported as the
fraction of agent-steps/s lost.

``--out F`` writes the JSON (atomically); ``uavbench check --speed F`` compares its ratios with a baseline
(:mod:`bench.speed.guard`).

``--peers`` runs only the table beside jumanji's Cleaner and pogema, each in its own venv (``make peers``;
:mod:`bench.speed.peer_table`).
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

from bench.cli.common import UsageError, add_unreachable_arg, check_out, float_in, int_in, sensing_arg, task_map
from bench.speed.loop import random_steps as _random_steps
from bench.speed.loop import rate as _rate
from envs.config import MAX_UAVS, EnvConfig
from envs.sim import CoverageSim
from planners.atomic import dumps, write_text
from planners.provenance import machine

DEFAULT_REFERENCE = Path(__file__).resolve().parents[2].parent / "shared" / "reference" / "sketch_env.py"


def sim_stepper(map_name: str, copies: int, uavs: int, seed: int = 0,
                sensing: str | int = "known") -> tuple[Any, int]:
    """One step of the simulator (``step`` + ``observe``, the ended copies reset) and its agent count."""
    sim = CoverageSim(EnvConfig(map=map_name, n_uavs=uavs, sensing=sensing), copies, seed=seed)
    return _random_steps(sim, np.random.default_rng(seed)), copies * uavs


def bench_sim(map_name: str, copies: int, uavs: int, seconds: float, seed: int = 0,
              sensing: str | int = "known") -> float:
    return _rate(*sim_stepper(map_name, copies, uavs, seed, sensing), seconds)


def best_of_rounds(steppers: dict[str, tuple[Any, int]], seconds: float, rounds: int) -> dict[str, float]:
    """Every stepper timed ``seconds`` in all, in ``rounds`` interleaved rounds; the best round of each (other
    load only ever slows a round down, so the best is the least disturbed), in agent-steps/s."""
    best = dict.fromkeys(steppers, 0.0)
    for _ in range(rounds):
        for name, (step, n) in steppers.items():
            best[name] = max(best[name], _rate(step, n, seconds / rounds))
    return best


def bench_sensing(map_name: str, copies: int, uavs: int, seconds: float, sensing: str | int,
                  rounds: int | None = None) -> tuple[float, float]:
    """The simulator on the known map and with ``sensing``, timed in interleaved rounds (default: one per
    0.2 s of ``seconds``, at least 5); the best round of each (other load only ever slows a round down, so
    the best is the least disturbed), as (known, sensed) agent-steps/s."""
    rounds = rounds or max(5, int(seconds / 0.2))
    best = [0.0, 0.0]
    for _ in range(rounds):
        for i, s in enumerate(("known", sensing)):
            best[i] = max(best[i], bench_sim(map_name, copies, uavs, seconds / rounds, sensing=s))
    return best[0], best[1]


def vecenv_stepper(map_name: str, copies: int, uavs: int, seed: int = 0) -> tuple[Any, int]:
    """One step of the SB3 bridge (``step_async`` + ``step_wait``) and its sub-env count."""
    from planners.rl.vec_env import CoverageVecEnv

    env = CoverageVecEnv(EnvConfig(map=map_name, n_uavs=uavs), copies, seed=seed)
    env.reset()
    rng = np.random.default_rng(seed)

    def step() -> None:
        env.step_async(rng.integers(0, 4, env.num_envs))
        env.step_wait()

    return step, env.num_envs


def bench_batched(map_name: str, copies: int, uavs: int, seconds: float, ego_radius: int = 7,
                  rounds: int | None = None) -> tuple[float, float]:
    """The batched env and the simulator (``step`` + ``observe``, resets) on the ego view, timed in interleaved
    rounds (default one per 0.25 s of ``seconds``, at least 3); the best round of each, as (sim, batched)
    agent-steps/s."""
    from envs.batched import BatchedCoverageEnv

    cfg = EnvConfig(map=map_name, n_uavs=uavs, view="ego", ego_radius=ego_radius)
    sim = CoverageSim(cfg, copies, seed=0)
    env = BatchedCoverageEnv(cfg, copies)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    n_a = sim.sc.n_actions
    sim_step = _random_steps(sim, rng)

    def env_step() -> None:
        env.step(rng.integers(0, n_a, (copies, uavs)))

    best = best_of_rounds({"sim": (sim_step, copies * uavs), "batched": (env_step, copies * uavs)}, seconds,
                          rounds or _rounds(seconds))
    return best["sim"], best["batched"]


def _measure_batched(copies: tuple[int, ...], seconds: float, map_name: str) -> list[dict[str, Any]]:
    rows = []
    for n in copies:
        sim, batched = bench_batched(map_name, n, 3, seconds)
        rows.append({"copies": n, "uavs": 3, "view": "ego", "ego_radius": 7, "sim_ego": sim, "batched": batched,
                     "ratio_batched_sim": batched / sim})
        print(f"copies={n:>4} uavs=3 ego  sim={sim:>12,.0f}  batched={batched:>12,.0f}  "
              f"ratio batched/sim={batched / sim:.2f}  agent-steps/s", file=sys.stderr, flush=True)
    return rows


def reference_stepper(path: Path, copies: int, seed: int = 0) -> tuple[Any, int]:
    """One step of the reference sketch (loaded from ``path``, never copied) and its sub-env count."""
    spec = importlib.util.spec_from_file_location("uavbench_reference_sketch_env", path)
    assert spec and spec.loader
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    env = mod.SketchCoverage(mod.parse(mod.MAP), n_envs=copies, seed=seed)
    rng = np.random.default_rng(seed)

    def step() -> None:
        env.step_async(rng.integers(0, 4, env.num_envs))
        env.step_wait()

    return step, env.num_envs


def _rounds(seconds: float) -> int:
    return max(3, int(seconds / 0.25))


def run_env_bench(copies: tuple[int, ...] = (1, 16, 64, 256), uavs: tuple[int, ...] = (3, 8),
                  seconds: float = 2.0, map_name: str = "E1", reference: Path | None = None,
                  one_core: bool = True, sensing: str | int = "known",
                  batched: tuple[int, ...] = ()) -> dict[str, Any]:
    """Measure every (copies, uavs) cell (and the batched env at ``batched`` copies); returns a JSON-able dict
    with the machine described."""
    saved = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    if one_core and saved:
        os.sched_setaffinity(0, {min(saved)})
    try:
        rows = _measure(copies, uavs, seconds, map_name, reference, sensing)
        batched_rows = _measure_batched(batched, seconds, map_name)
    finally:
        if one_core and saved:
            os.sched_setaffinity(0, saved)
    return {"map": map_name, "seconds_per_cell": seconds, "one_core": one_core, "sensing": sensing,
            "reference": str(reference) if reference is not None else None, "machine": machine(), "rows": rows,
            "batched": batched_rows}


def _measure(copies: tuple[int, ...], uavs: tuple[int, ...], seconds: float, map_name: str,
             reference: Path | None, sensing: str | int = "known") -> list[dict[str, Any]]:
    rows = []
    for n in copies:
        for u in uavs:
            steppers = {"sim": sim_stepper(map_name, n, u), "vecenv": vecenv_stepper(map_name, n, u)}
            if reference is not None and u == 3:
                steppers["reference"] = reference_stepper(reference, n)
            row: dict[str, Any] = {"copies": n, "uavs": u, **best_of_rounds(steppers, seconds, _rounds(seconds))}
            if sensing != "known":
                known, sensed = bench_sensing(map_name, n, u, seconds, sensing)
                row["sim_known_best"], row["sim_sensing"] = known, sensed
                row["sensing_cost"] = 1.0 - sensed / known
            if "reference" in row:
                row["ratio_sim"] = row["sim"] / row["reference"]
                row["ratio_vecenv"] = row["vecenv"] / row["reference"]
            rows.append(row)
            print(_fmt(row), file=sys.stderr, flush=True)
    return rows


def _fmt(row: dict[str, Any]) -> str:
    s = f"copies={row['copies']:>4} uavs={row['uavs']}  sim={row['sim']:>12,.0f}  vecenv={row['vecenv']:>12,.0f}"
    if "reference" in row:
        s += f"  reference={row['reference']:>12,.0f}  ratio sim/ref={row['ratio_sim']:.2f}"
        s += f" vecenv/ref={row['ratio_vecenv']:.2f}"
    if "sim_sensing" in row:
        s += f"  known/sensing best={row['sim_known_best']:,.0f}/{row['sim_sensing']:,.0f}"
        s += f" (cost {100 * row['sensing_cost']:.1f}%)"
    return s + "  agent-steps/s"


def to_markdown(res: dict[str, Any]) -> str:
    """The result as a markdown table (what docs/speed.md shows)."""
    sensed = any("sim_sensing" in r for r in res["rows"])
    extra = f" known, best round | sensing={res.get('sensing')}, best round | sensing cost |" if sensed else ""
    lines = ["| copies | UAVs | simulator | VecEnv bridge | reference sketch | simulator / sketch | VecEnv / sketch |"
             + extra, "| ---: | ---: | ---: | ---: | ---: | ---: | ---: |" + (" ---: |" * 3 if sensed else "")]
    for r in res["rows"]:
        ref = f"{r['reference']:,.0f}" if "reference" in r else "-"
        rs = f"{r['ratio_sim']:.2f}x" if "reference" in r else "-"
        rv = f"{r['ratio_vecenv']:.2f}x" if "reference" in r else "-"
        tail = (f" {r['sim_known_best']:,.0f} | {r['sim_sensing']:,.0f} | {100 * r['sensing_cost']:.1f}% |"
                if "sim_sensing" in r else "")
        lines.append(f"| {r['copies']} | {r['uavs']} | {r['sim']:,.0f} | {r['vecenv']:,.0f} | {ref} | {rs} | {rv} |"
                     + tail)
    if res.get("batched"):
        lines += ["", "| copies | UAVs | simulator, ego view | batched env | batched / simulator |",
                  "| ---: | ---: | ---: | ---: | ---: |"]
        lines += [f"| {r['copies']} | {r['uavs']} | {r['sim_ego']:,.0f} | {r['batched']:,.0f} | "
                  f"{r['ratio_batched_sim']:.2f}x |" for r in res["batched"]]
    m = res["machine"]
    lines.append("")
    lines.append(f"agent-steps per second of CPU time, {res['seconds_per_cell']:g} s per cell in interleaved rounds "
                 f"(best round of each), one core pinned; {m['cpu']}, "
                 f"{m['cores']} cores, Python {m['python']}, numpy {m['numpy']}.")
    return "\n".join(lines)


def add_env(b: argparse.ArgumentParser) -> None:
    """The options of ``uavbench bench env``."""
    b.add_argument("--json", action="store_true", help="print the result as JSON")
    b.add_argument("--markdown", action="store_true", help="print the result as a markdown table")
    b.add_argument("--seconds", type=float_in(0, 3600), default=2.0, help="seconds per measured cell")
    b.add_argument("--copies", type=int_in(1, 4096), nargs="+", default=[1, 16, 64, 256])
    b.add_argument("--uavs", type=int_in(1, MAX_UAVS), nargs="+", default=[3, 8])
    b.add_argument("--map", default="E1")
    add_unreachable_arg(b)
    b.add_argument("--sensing", type=sensing_arg, default="known", metavar="R|known",
                   help="also time the simulator on the unknown map with sensor radius R (the cost of sensing)")
    b.add_argument("--batched-copies", type=int_in(0, 4096), nargs="+", default=[1, 16, 64, 256, 1024],
                   help="copies of the batched env's table (3 UAVs, ego view; 0: none)")
    b.add_argument("--peers", action="store_true",
                   help="only the table beside jumanji's Cleaner and pogema, run in their venvs (`make peers`)")
    b.add_argument("--peers-dir", default=None, metavar="DIR",
                   help="where the peers' venvs .venv-peers-jumanji and .venv-peers-pogema are (default: the repo)")
    b.add_argument("--out", help="also write the JSON here (what `uavbench check --speed` reads)")
    b.add_argument("--reference", help="path to the reference sketch_env.py")
    b.add_argument("--no-reference", action="store_true", help="skip the reference sketch")
    b.set_defaults(func=cmd_env)


def cmd_env(args: argparse.Namespace) -> int:
    ref = Path(args.reference) if args.reference else (DEFAULT_REFERENCE if DEFAULT_REFERENCE.exists() else None)
    if ref is not None and not ref.is_file():
        raise UsageError(f"{ref}: no such reference sketch (not a regular file)")
    if args.no_reference:
        ref = None
    if args.out:
        check_out(args.out, "file")
    if args.peers:
        return _cmd_peers(args)
    res = run_env_bench(copies=tuple(args.copies), uavs=tuple(args.uavs), seconds=args.seconds,
                        map_name=task_map(args), reference=ref, sensing=args.sensing,
                        batched=tuple(n for n in args.batched_copies if n > 0))
    if args.out:
        write_text(args.out, dumps(res, indent=1) + "\n")
    if args.json:
        print(dumps(res, indent=1))
    if args.markdown:
        print(to_markdown(res))
    return 0


def _cmd_peers(args: argparse.Namespace) -> int:
    from bench.speed.peer_table import ROOT, peer_python, peers_markdown, run_peers

    venv_dir = Path(args.peers_dir) if args.peers_dir else ROOT
    for name in ("jumanji", "pogema"):
        peer_python(name, venv_dir)  # refused in one line before anything runs
    saved = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    if saved:  # the peers' processes inherit the core
        os.sched_setaffinity(0, {min(saved)})
    load = os.getloadavg()[0]
    try:
        res = run_peers(args.seconds, venv_dir)
    finally:
        if saved:
            os.sched_setaffinity(0, saved)
    res["machine"] = machine()
    res["load_average"] = [round(load, 2), round(os.getloadavg()[0], 2)]  # 1-minute, before and after
    if args.out:
        write_text(args.out, dumps(res, indent=1) + "\n")
    if args.json:
        print(dumps(res, indent=1))
    if args.markdown:
        m = res["machine"]
        print("\n".join(peers_markdown(res)) + f" {m['cpu']}, {m['cores']} cores, Python {m['python']}, numpy "
              f"{m['numpy']}; load average {res['load_average'][0]:g} before, {res['load_average'][1]:g} after.")
    return 0
