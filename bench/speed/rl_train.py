"""``uavbench bench rl throughput --recipes ...``: the training throughput of the learners' recipes, where
its time goes, and (``--against DIR``) the same against another source tree, in interleaved rounds.

Each run is a fresh subprocess that builds the recipe's planner (its settings, map and UAVs, seed 0) and
trains ``--timesteps`` agent-steps through SB3 (``learn``; construction excluded), with ``OMP_NUM_THREADS``
and torch threads set to ``--threads``. Times are the process's CPU time (``time.process_time``): on a
shared machine another job's share of the core falls out (on an idle core it is the wall time, which is
reported beside it). With ``--breakdown`` the worker wraps the parts of a training run in timers:

- ``env``: the VecEnv's ``step_wait`` (the simulator step, the joint-move rule, infos, auto-reset), of which
  ``obs`` is building the observations (``CoverageVecEnv._flat_obs``);
- ``policy``: the policy's forward in the rollout (features, heads, sampling, log-prob), of which ``bias`` is
  the masking and the learned move biases (``move_bias``, :mod:`planners.rl.masking`);
- ``sb3``: the rest of the rollout (rollout buffer, observation copies, numpy <-> torch, callbacks);
- ``fwd``: the update's forward (``evaluate_actions``), of which ``ubias`` is the move biases;
- ``bwd``: the update's backward; ``opt``: the optimizer steps (and gradient clipping);
- ``rest``: the rest of the update (minibatches from the buffer, losses, advantages).

The source tree a worker runs is its working directory (``--against DIR``: the other tree), so the same
harness times two versions of the code alike; only ``envs`` and ``planners`` are imported from it.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

#: the parts a breakdown reports, in table order
PARTS = ("env", "obs", "policy", "bias", "sb3", "fwd", "ubias", "bwd", "opt", "rest")


def train_worker(planner: str, task: dict[str, Any], settings: dict[str, Any], timesteps: int, threads: int,
                 breakdown: bool) -> dict[str, Any]:
    """Runs in the subprocess: build the planner, train ``timesteps`` agent-steps, time it (and its parts)."""
    import numpy as np
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    from envs.config import EnvConfig
    from planners.rl.sb3_planners import make_rl_planner

    torch.set_num_threads(threads)
    p = make_rl_planner(planner, EnvConfig(map=task["map"], n_uavs=task["uavs"]), seed=0, threads=threads,
                        **settings)
    p.build()
    warm = p.make_env(seed=1)  # the numba kernels compiled or loaded from their cache outside the timing
    warm.reset()
    warm.step(np.zeros(warm.num_envs, np.int64))
    clock = time.process_time
    acc = dict.fromkeys(PARTS, 0.0)
    phase = {"rollout": False}

    class Split(BaseCallback):  # type: ignore[misc]
        def _on_rollout_start(self) -> None:
            phase["rollout"] = True
            self._t = clock()

        def _on_rollout_end(self) -> None:
            phase["rollout"] = False
            acc["rollout"] = acc.get("rollout", 0.0) + clock() - self._t

        def _on_step(self) -> bool:
            return True

    restore: list[tuple[Any, str, Any]] = []
    if breakdown:
        restore = _instrument(p, acc, phase, clock)
    t0, w0 = clock(), time.perf_counter()
    try:
        p.learn(timesteps, callback=Split())
    finally:
        for obj, name, old in restore:
            setattr(obj, name, old)
    cpu, wall = clock() - t0, time.perf_counter() - w0
    n = p.num_timesteps
    out: dict[str, Any] = {"agent_steps_per_s": n / cpu, "wall_agent_steps_per_s": n / wall, "timesteps": n,
                           "cpu_s": cpu, "wall_s": wall, "rollout_s": acc.get("rollout", 0.0),
                           "update_s": cpu - acc.get("rollout", 0.0)}
    if breakdown:
        acc["sb3"] = acc["rollout"] - acc["env"] - acc["policy"]
        acc["rest"] = out["update_s"] - acc["fwd"] - acc["bwd"] - acc["opt"]
        out["parts_s"] = {k: acc[k] for k in PARTS}
    return out


def _instrument(p: Any, acc: dict[str, float], phase: dict[str, bool], clock: Any) -> list[tuple[Any, str, Any]]:
    """Wrap the parts of a training run in timers adding into ``acc``; the (object, name, original) to restore."""
    import torch

    from planners.rl import vec_env

    restore: list[tuple[Any, str, Any]] = []

    def wrap(obj: Any, name: str, key: Any) -> None:
        old = getattr(obj, name)

        def timed(*a: Any, **kw: Any) -> Any:
            t = clock()
            try:
                return old(*a, **kw)
            finally:
                acc[key() if callable(key) else key] += clock() - t

        restore.append((obj, name, old))
        setattr(obj, name, timed)

    pol = p.model.policy
    wrap(p._env, "step_wait", "env")
    wrap(vec_env.CoverageVecEnv, "_flat_obs", "obs")
    wrap(pol, "forward", "policy")
    if hasattr(pol, "move_bias"):
        wrap(pol, "move_bias", lambda: "bias" if phase["rollout"] else "ubias")
    wrap(pol, "evaluate_actions", "fwd")
    wrap(torch.Tensor, "backward", "bwd")
    wrap(pol.optimizer, "step", "opt")
    wrap(torch.nn.utils, "clip_grad_norm_", "opt")
    return restore


def _run(tree: Path, job: dict[str, Any], threads: int) -> dict[str, Any]:
    code = "import runpy, sys; sys.path.insert(0, '.'); runpy.run_path(sys.argv[1], run_name='__main__')"
    cmd = [sys.executable, "-c", code, str(Path(__file__).resolve()), json.dumps(job)]
    env = {**os.environ, "OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads)}
    env.pop("PYTHONPATH", None)
    out = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=tree)
    if out.returncode != 0:
        tail = out.stderr.strip().splitlines()[-1:] or ["no output"]
        raise RuntimeError(f"training worker in {tree} failed: {tail[0]}")
    return dict(json.loads(out.stdout.strip().splitlines()[-1]))


def recipe_job(name: str, timesteps: int, threads: int, breakdown: bool) -> dict[str, Any]:
    """The worker's job for a built-in recipe or a recipe file."""
    from bench.cli.common import UsageError
    from bench.recipes import RecipeError, load_recipe

    try:
        r = load_recipe(name)
    except RecipeError as exc:
        raise UsageError(str(exc)) from None
    return {"recipe": r.name, "planner": r.planner, "task": {"map": r.map, "uavs": r.uavs},
            "settings": {**r.settings, "mode": r.mode}, "timesteps": timesteps, "threads": threads,
            "breakdown": breakdown}


def run_recipes(recipes: list[str], timesteps: int, threads: int, repeats: int, breakdown: bool,
                against: Path | None) -> dict[str, Any]:
    """Every recipe ``repeats`` times, this tree and ``against`` alternately; per recipe and tree the runs and
    the median agent-steps per CPU-second, and the ratio this tree / ``against`` of the medians."""
    here = Path(__file__).resolve().parents[2]
    trees = {"this": here} | ({"against": against.resolve()} if against is not None else {})
    jobs = {r: recipe_job(r, timesteps, threads, breakdown) for r in recipes}
    runs: dict[str, dict[str, list[dict[str, Any]]]] = {r: {t: [] for t in trees} for r in recipes}
    for k in range(repeats):
        for r, job in jobs.items():
            for t, tree in trees.items():
                o = _run(tree, job, threads)
                runs[r][t].append(o)
                print(f"[{k + 1}/{repeats}] {r:24s} {t:7s} {o['agent_steps_per_s']:8.0f} agent-steps/s of CPU "
                      f"(wall {o['wall_agent_steps_per_s']:.0f}; rollout {o['rollout_s']:.1f} s, update "
                      f"{o['update_s']:.1f} s)", file=sys.stderr)
    res: dict[str, Any] = {"timesteps": timesteps, "threads": threads, "repeats": repeats,
                           "trees": {t: str(p) for t, p in trees.items()}, "recipes": {}}
    for r in recipes:
        row: dict[str, Any] = {"planner": jobs[r]["planner"], "runs": runs[r]}
        for t in trees:
            row[f"{t}_median"] = statistics.median(o["agent_steps_per_s"] for o in runs[r][t])
            if breakdown:
                row[f"{t}_parts_s"] = _median_parts(runs[r][t])
        if against is not None:
            row["ratio"] = row["this_median"] / row["against_median"]
        res["recipes"][r] = row
    return res


def _median_parts(runs: list[dict[str, Any]]) -> dict[str, float]:
    """Per part, the median over runs of its time per 1,000 agent-steps (ms)."""
    return {k: statistics.median(o["parts_s"][k] / o["timesteps"] * 1e6 for o in runs) for k in PARTS}


def markdown(res: dict[str, Any]) -> str:
    """The throughput table (and the breakdown table when the runs have one)."""
    against = "against" in res["trees"]
    head = "| recipe | agent-steps/s" + (" | before | after / before |" if against else " |")
    lines = [head.replace("agent-steps/s", "after, agent-steps/s" if against else "agent-steps/s"),
             "| --- | ---:" + (" | ---: | ---: |" if against else " |")]
    for r, row in res["recipes"].items():
        cells = [r, f"{row['this_median']:,.0f}"]
        if against:
            cells += [f"{row['against_median']:,.0f}", f"{row['ratio']:.2f}x"]
        lines.append("| " + " | ".join(cells) + " |")
    if any("this_parts_s" in row for row in res["recipes"].values()):
        lines += ["", "ms of CPU per 1,000 agent-steps (median of the runs):", "",
                  "| recipe | tree | " + " | ".join(PARTS) + " | total |",
                  "| --- | --- |" + " ---: |" * (len(PARTS) + 1)]
        for r, row in res["recipes"].items():
            for t in res["trees"]:
                parts = row[f"{t}_parts_s"]
                total = 1e6 / row[f"{t}_median"]
                lines.append(f"| {r} | {t} | " + " | ".join(f"{parts[k]:.1f}" for k in PARTS) + f" | {total:.1f} |")
    return "\n".join(lines)


if __name__ == "__main__":
    job = json.loads(sys.argv[-1])
    print(json.dumps(train_worker(job["planner"], job["task"], job["settings"], job["timesteps"], job["threads"],
                                  job["breakdown"]), default=str))
