"""``uavbench bench rl`` (also ``python -m bench.speed.rl``): RL training throughput and
decision latency.

Throughput, side by side in one run: ``../shared/reference/sketch_ppo.py`` (plain SB3 PPO with a small CNN
on the sketch step) and uavbench's ``ppo`` planner with its default settings, each in a fresh subprocess
with the same torch threads, alternating ``--repeats`` times; agent-steps/s = timesteps / wall time of
``learn`` (construction excluded in both). For uavbench the time is split into rollout collection
(simulator + VecEnv + policy forward) and the PPO update.

Latency of one joint decision (1 copy, ``--uavs`` UAVs, map ``--map``), median over ``--calls``:

- ``raw_torch_us``: the policy network alone (torch, inference mode) on a prepared observation;
- ``raw_numpy_us``: the same actor exported to numpy (:class:`planners.rl.numpy_actor.NumpyActor`);
- ``raw_numpy_canvas_us``: that actor reading the ego windows from the simulator's canvas (what ``act`` does),
  as one compiled call when numba is installed (:mod:`planners.rl.compiled_actor`);
- ``raw_numpy_canvas_uncompiled_us``: the same with the numpy arithmetic (the compiled call's baseline);
- ``observe_us``: the simulator's observation;
- ``act_via_observe_us``: observation array, then the numpy actor, then argmax (the act path before the
  canvas, for the ratio);
- ``act_us``: the full :meth:`Planner.act` (canvas, network, action choice, timing bookkeeping).

Each is the best median of ``--rounds`` interleaved rounds of ``--calls`` calls.

``eval``: the shipped models (``results/models/``) on E1, E2, E3 with 3 UAVs, and one planner's policy with
3-8 UAVs and on random maps of other sizes without retraining (``--out results/models/eval.json``).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from envs.config import MAX_UAVS
from planners.provenance import machine_load

DEFAULT_SKETCH = Path(__file__).resolve().parents[2].parent / "shared" / "reference" / "sketch_ppo.py"


# ---- throughput ---------------------------------------------------------------------------------------------
def _worker(planner: str, timesteps: int, threads: int, settings: dict[str, Any]) -> dict[str, Any]:
    """Runs in the subprocess: train ``timesteps`` and time rollout vs update."""
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    from envs.config import EnvConfig
    from planners.rl.sb3_planners import make_rl_planner

    torch.set_num_threads(threads)
    p = make_rl_planner(planner, EnvConfig(map="E1", n_uavs=3), seed=0, threads=threads, **settings)
    p.build()

    class Split(BaseCallback):  # type: ignore[misc]
        rollout_s = 0.0

        def _on_rollout_start(self) -> None:
            self._t = time.perf_counter()

        def _on_rollout_end(self) -> None:
            self.rollout_s += time.perf_counter() - self._t

        def _on_step(self) -> bool:
            return True

    cb = Split()
    t0 = time.perf_counter()
    p.learn(timesteps, callback=cb)
    wall = time.perf_counter() - t0
    n = p.num_timesteps
    return {"agent_steps_per_s": n / wall, "timesteps": n, "wall_s": wall, "rollout_s": cb.rollout_s,
            "update_s": wall - cb.rollout_s, "settings": dict(sorted(p.settings.to_dict().items()))}


def _run_ours(timesteps: int, threads: int, settings: dict[str, Any]) -> dict[str, Any]:
    cmd = [sys.executable, "-m", "bench.speed.rl", "--worker", "ppo", "--timesteps", str(timesteps),
           "--threads", str(threads), "--settings", json.dumps(settings)]
    env = {**os.environ, "OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads)}
    out = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=Path(__file__).resolve().parents[1])
    if out.returncode != 0:
        raise RuntimeError(f"uavbench worker failed: {out.stderr.strip().splitlines()[-1:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def _run_sketch(path: Path, timesteps: int, threads: int) -> dict[str, Any]:
    cmd = [sys.executable, path.name, "--timesteps", str(timesteps), "--threads", str(threads)]
    env = {**os.environ, "OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads)}
    out = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=path.parent)
    m = re.search(r"train_agent_steps_per_s=(\d+)", out.stdout)
    if out.returncode != 0 or not m:
        raise RuntimeError(f"sketch failed: {out.stderr.strip().splitlines()[-1:]}")
    return {"agent_steps_per_s": float(m.group(1)), "timesteps": timesteps, "output": out.stdout.strip()}


def run_throughput(timesteps: int, threads: int, repeats: int, sketch: Path | None,
                   settings: dict[str, Any]) -> dict[str, Any]:
    rows: dict[str, list[dict[str, Any]]] = {"sketch": [], "uavbench": []}
    for r in range(repeats):
        if sketch is not None:
            rows["sketch"].append(_run_sketch(sketch, timesteps, threads))
            print(f"[{r + 1}/{repeats}] sketch_ppo     {rows['sketch'][-1]['agent_steps_per_s']:9.0f} agent-steps/s",
                  file=sys.stderr)
        rows["uavbench"].append(_run_ours(timesteps, threads, settings))
        o = rows["uavbench"][-1]
        print(f"[{r + 1}/{repeats}] uavbench ppo   {o['agent_steps_per_s']:9.0f} agent-steps/s "
              f"(rollout {o['rollout_s']:.1f} s, update {o['update_s']:.1f} s)", file=sys.stderr)
    res: dict[str, Any] = {"timesteps": timesteps, "threads": threads, "repeats": repeats, "runs": rows}
    ours = statistics.median(o["agent_steps_per_s"] for o in rows["uavbench"])
    res["uavbench_median"] = ours
    if rows["sketch"]:
        ref = statistics.median(o["agent_steps_per_s"] for o in rows["sketch"])
        res["sketch_median"] = ref
        res["ratio"] = ours / ref
    return res


# ---- latency ------------------------------------------------------------------------------------------------
def _median_us(fn: Any, calls: int) -> tuple[float, float]:
    for _ in range(min(200, calls)):
        fn()
    ts = []
    for _ in range(calls):
        t = time.perf_counter_ns()
        fn()
        ts.append(time.perf_counter_ns() - t)
    ts.sort()
    return ts[len(ts) // 2] / 1e3, ts[int(len(ts) * 0.9)] / 1e3


def _best_of_rounds(fns: dict[str, Any], calls: int, rounds: int) -> dict[str, tuple[float, float]]:
    """Each function's median and p90 (us) in its best of ``rounds`` interleaved rounds: a shared machine's
    interference only ever adds time, and interleaving exposes every path to the same drift."""
    best: dict[str, tuple[float, float]] = {}
    for _ in range(rounds):
        for name, fn in fns.items():
            med, p90 = _median_us(fn, calls)
            if name not in best or med < best[name][0]:
                best[name] = (med, p90)
    return best


def run_latency(planner_name: str, map_name: str, uavs: int, calls: int, threads: int,
                model: str | None, rounds: int = 5) -> dict[str, Any]:
    import numpy as np
    import torch

    from envs.config import EnvConfig
    from envs.sim import CoverageSim
    from planners.rl.numpy_actor import NumpyActor
    from planners.rl.sb3_planners import make_rl_planner

    torch.set_num_threads(threads)
    p = make_rl_planner(planner_name, EnvConfig(map=map_name, n_uavs=uavs), seed=0, threads=threads)
    source = "untrained (latency does not depend on the weights)"
    if model:
        p.load(model)
        source = model
    elif p.default_model_path().exists():
        p.load_default()
        source = str(p.default_model_path())
    else:
        p.build()
    p.settings = p.settings.updated(threads=threads)
    torch.set_num_threads(threads)
    sim = CoverageSim(p.scenario, 1, seed=0)
    obs = sim.observe()
    flat = obs.reshape(uavs, *obs.shape[2:])
    state = p.reset(sim)
    out: dict[str, Any] = {"planner": planner_name, "map": map_name, "uavs": uavs, "calls": calls,
                           "rounds": rounds, "threads": threads, "model": source,
                           "inference": p.settings.inference}

    torch_state = None
    if p.recurrent:  # the torch network's own (h, c): the planner's state is the exported actor's numpy one
        n_h = p.model.policy.lstm_actor.hidden_size
        torch_state = (torch.zeros(1, uavs, n_h), torch.zeros(1, uavs, n_h))

    def raw_torch() -> None:
        with torch.inference_mode():
            p.logits(flat, torch_state)

    fns: dict[str, Any] = {"raw_torch": raw_torch, "observe": sim.observe, "act": lambda: p.act(sim, state)}
    if not p.decentralized:
        na = NumpyActor(p.model.policy, tuple(flat.shape[1:]))
        st = na.initial_state(uavs)
        fns["raw_numpy"] = lambda: na(flat, st)
        # the act path before the canvas (observation array, then the network): the ratio's baseline
        fns["act_via_observe"] = lambda: na(sim.observe().reshape(uavs, *obs.shape[2:]), st).argmax(1)
        if p.config.view == "ego":
            r = p.config.ego_radius
            fns["raw_numpy_canvas"] = lambda: na.from_canvas(*sim.ego_canvas(r, np.float32), st)
            if na.compiled:
                nu = NumpyActor(p.model.policy, tuple(flat.shape[1:]))
                nu.compiled = False
                su = nu.initial_state(uavs)
                fns["raw_numpy_canvas_uncompiled"] = lambda: nu.from_canvas(*sim.ego_canvas(r, np.float32), su)
    for name, (med, p90) in _best_of_rounds(fns, calls, rounds).items():
        out[f"{name}_us"], out[f"{name}_p90_us"] = med, p90
    return out


# ---- evaluation of trained models -----------------------------------------------------------------------
def _eval(planner: Any, episodes: int, seed: int) -> dict[str, Any]:
    from bench.evaluate import evaluate

    r = evaluate(planner, episodes=episodes, seed=seed).summary()
    return {k: r[k] for k in ("coverage", "full_coverage_rate", "steps", "makespan_ratio", "collisions_obstacle",
                              "collisions_uav", "decision_ms")}


def run_eval(planners: list[str], episodes: int, seed: int, sizes: list[int], uav_counts: list[int],
             general: str | None, maps_dir: Path, general_model: str | None = None) -> dict[str, Any]:
    """The shipped models on E1-E3 (3 UAVs), and ``general`` (one planner; its shipped model, or
    ``general_model``) with other UAV counts on E1-E3 and on random maps of the given sides, without
    retraining."""
    from envs.config import EnvConfig
    from envs.maps import random_map
    from planners.rl.sb3_planners import make_rl_planner

    out: dict[str, Any] = {"episodes": episodes, "seed": seed, "models": {}}
    for name in planners:
        p = make_rl_planner(name, EnvConfig(map="E1", n_uavs=3), seed=seed).load_default()
        rows: dict[str, Any] = {"model": str(p.default_model_path()), "timesteps": p.num_timesteps,
                                "deterministic": p.settings.deterministic}
        for m in ("E1", "E2", "E3"):
            rows[m] = _eval(p.transfer(EnvConfig(map=m, n_uavs=3)), episodes, seed)
            print(f"{name:14s} {m}  coverage {rows[m]['coverage']:.3f}", file=sys.stderr)
        out["models"][name] = rows
    if general:
        p = make_rl_planner(general, EnvConfig(map="E1", n_uavs=3), seed=seed)
        p = p.load(general_model) if general_model else p.load_default()
        g: dict[str, Any] = {"planner": general, "model": general_model or str(p.default_model_path()),
                             "uavs": {}, "maps": {}}
        for u in uav_counts:
            g["uavs"][str(u)] = {m: _eval(p.transfer(EnvConfig(map=m, n_uavs=u)), episodes, seed)["coverage"]
                                 for m in ("E1", "E2", "E3")}
            print(f"{general} {u} UAVs: {g['uavs'][str(u)]}", file=sys.stderr)
        maps_dir.mkdir(parents=True, exist_ok=True)
        for side in sizes:
            covs = []
            for k in range(3):
                path = maps_dir / f"random{side}_{k}.txt"
                path.write_text(random_map(side, side, 1000 + k).to_text())
                try:
                    covs.append(_eval(p.transfer(EnvConfig(map=str(path), n_uavs=3)), episodes, seed)["coverage"])
                except ValueError as exc:
                    g["maps"][str(side)] = f"cannot run: {exc}"
                    break
            else:
                g["maps"][str(side)] = {"coverage": sum(covs) / len(covs), "maps": 3, "per_map": covs}
            print(f"{general} {side}x{side}: {g['maps'][str(side)]}", file=sys.stderr)
        out["generalization"] = g
    return out


# ---- command --------------------------------------------------------------------------------------------------
def cmd_bench_rl(args: argparse.Namespace) -> int:
    from bench.cli.common import UsageError, check_out, parse_json, task_map

    settings = parse_json(args.settings, "--settings") if args.settings else {}
    if not isinstance(settings, dict):
        raise UsageError(f"--settings must be a JSON object of ppo settings, got {args.settings!r}")
    if settings:
        from planners import PLANNERS

        PLANNERS["ppo"].check_settings(settings)
    if args.out:
        check_out(args.out, "file")
    res: dict[str, Any] = {"machine_before": machine_load()}
    if args.what == "eval":
        import tempfile

        with tempfile.TemporaryDirectory() as tmp:
            res["eval"] = run_eval(args.planners or learners(), args.episodes, args.seed, args.sizes, args.uav_counts,
                                   args.general, Path(tmp), args.model)
    if args.what in ("all", "latency"):
        res["latency"] = run_latency(args.planner, task_map(args), args.uavs, args.calls, args.threads, args.model,
                                     args.rounds)
        lat = res["latency"]
        nan = float("nan")
        print(f"latency ({args.planner}, {args.uavs} UAVs, {args.map}, {args.threads} thread; best median of "
              f"{args.rounds} rounds): raw torch {lat['raw_torch_us']:.1f} us, raw numpy "
              f"{lat.get('raw_numpy_us', nan):.1f} us (from the canvas {lat.get('raw_numpy_canvas_us', nan):.1f} "
              f"us; {lat.get('raw_numpy_canvas_uncompiled_us', nan):.1f} us uncompiled), observe "
              f"{lat['observe_us']:.1f} us, full act {lat['act_us']:.1f} us against "
              f"{lat.get('act_via_observe_us', nan):.1f} us via the observation array")
    if args.what in ("all", "throughput") and args.recipes:
        from bench.speed.rl_train import markdown, run_recipes

        against = Path(args.against) if args.against else None
        if against is not None and not (against / "planners" / "rl").is_dir():
            raise UsageError(f"--against {against}: not a uavbench source tree (no planners/rl)")
        res["training"] = run_recipes(args.recipes, args.timesteps, args.threads, args.repeats, args.breakdown,
                                      against)
        print(markdown(res["training"]))
    elif args.what in ("all", "throughput"):
        sketch = None if args.no_reference else Path(args.reference) if args.reference else DEFAULT_SKETCH
        if sketch is not None and not sketch.exists():
            if args.reference:
                raise UsageError(f"{sketch}: no such reference sketch")
            sketch = None
        res["throughput"] = thr = run_throughput(args.timesteps, args.threads, args.repeats, sketch, settings)
        line = f"throughput ({args.threads} torch thread(s), {args.timesteps} agent-steps): uavbench ppo " \
               f"{thr['uavbench_median']:.0f} agent-steps/s"
        if "ratio" in thr:
            line += f", sketch_ppo {thr['sketch_median']:.0f}: ratio {thr['ratio']:.2f}x"
        print(line)
    res["machine_after"] = machine_load()
    from planners.atomic import dumps, write_text

    if args.json:
        print(dumps(res, indent=1, default=str))
    if args.out:
        write_text(args.out, dumps(res, indent=1, default=str) + "\n")
    return 0


def add_arguments(b: argparse.ArgumentParser) -> None:
    from bench.cli.common import add_unreachable_arg, int_in

    b.add_argument("what", nargs="?", choices=("all", "throughput", "latency", "eval"), default="all",
                   help="all = throughput + latency; eval = the shipped models on E1-E3 and beyond")
    b.add_argument("--planners", nargs="+", help="for eval (default: every learner in the registry)")
    b.add_argument("--general", default="ppo", help="planner whose generalisation eval measures")
    b.add_argument("--episodes", type=int_in(1, 100_000), default=20, help="episodes per eval cell (default 20)")
    b.add_argument("--seed", type=int_in(0, 2**32 - 1), default=0)
    b.add_argument("--sizes", type=int_in(4, 64), nargs="+", default=[8, 12, 16, 20, 24], help="random map sides")
    b.add_argument("--uav-counts", type=int_in(1, MAX_UAVS), nargs="+", default=[3, 4, 5, 6, 7, 8])
    b.add_argument("--timesteps", type=int_in(1, 10**10), default=100_000,
                   help="agent-steps per training run (default 1e5)")
    b.add_argument("--threads", type=int_in(1, 1024), default=1, help="torch threads for both (default 1)")
    b.add_argument("--repeats", type=int_in(1, 1000), default=2,
                   help="alternating sketch/uavbench pairs, or rounds of --recipes (default 2)")
    b.add_argument("--reference", help="path to sketch_ppo.py (default ../shared/reference/sketch_ppo.py)")
    b.add_argument("--no-reference", action="store_true", help="skip the sketch")
    b.add_argument("--settings", help="JSON dict of ppo settings for the uavbench run")
    b.add_argument("--recipes", nargs="+", metavar="RECIPE",
                   help="throughput of these training recipes (built-in names or files) instead of the sketch pair")
    b.add_argument("--breakdown", action="store_true",
                   help="with --recipes: where the time goes (env, observations, policy, update parts)")
    b.add_argument("--against", metavar="DIR", help="with --recipes: also time another source tree (e.g. a "
                   "`git archive` of an older commit), alternately, and report this / DIR")
    b.add_argument("--planner", default="ppo", help="planner for the latency test (default ppo)")
    b.add_argument("--model", help="model zip for the latency test and for eval's generalisation part "
                   "(default: the shipped one)")
    b.add_argument("--map", default="E1")
    add_unreachable_arg(b)
    b.add_argument("--uavs", type=int_in(1, MAX_UAVS), default=3)
    b.add_argument("--calls", type=int_in(1, 10**8), default=3000,
                   help="decisions timed per round (default 3000)")
    b.add_argument("--rounds", type=int_in(1, 1000), default=5,
                   help="interleaved latency rounds, best median kept (default 5)")
    b.add_argument("--json", action="store_true")
    b.add_argument("--out", help="also write the JSON record here")


def learners() -> list[str]:
    """The registered planners that learn (the registry's ``learns`` flag), in registry order."""
    from planners import PLANNERS

    return [n for n in PLANNERS if PLANNERS[n].learns]


def add_rl(b: argparse.ArgumentParser) -> None:
    """The options of ``uavbench bench rl``."""
    add_arguments(b)
    b.set_defaults(func=cmd_bench_rl)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.speed.rl")
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    add_arguments(ap)
    args = ap.parse_args(argv)
    if args.worker:
        settings = json.loads(args.settings) if args.settings else {}
        print(json.dumps(_worker(args.worker, args.timesteps, args.threads, settings), default=str))
        return 0
    return cmd_bench_rl(args)


if __name__ == "__main__":
    sys.exit(main())
