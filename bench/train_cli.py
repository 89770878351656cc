"""``uavbench train``: train an RL planner, with a progress bar, TensorBoard logs, steps/s, atomic
checkpoints and ``--resume``.

Output folder (``--out``, default ``runs/<planner>__<map>__<U>uav__<mode>__s<seed>``)::

    checkpoint.zip   the latest checkpoint (written to a temporary file, then renamed: a kill at any
                     moment leaves the previous complete checkpoint)
    model.zip        the final model, once ``--timesteps`` are reached
    tb/              TensorBoard logs (``tensorboard --logdir OUT/tb``); ``time/agent_steps_per_s``
    train.json       the command, settings, timestep counter, wall time and agent-steps/s

``--max-minutes M`` stops after M minutes of training wall time (the model is saved as if finished);
SIGTERM or Ctrl-C saves a checkpoint and exits 130. ``--resume`` loads ``checkpoint.zip`` and trains on
until the counter reaches ``--timesteps`` (the total, not a further amount). Every zip records the
planner, its settings, the task (map, UAVs, actions, reward, view), the seed, the counter and the package
versions; ``uavbench evaluate --model`` checks them.
"""

from __future__ import annotations

import argparse
import json
import shlex
import signal
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from bench import cli
from bench.cli import UsageError

RL_PLANNERS = ("ppo", "a2c", "recurrent_ppo", "pg")


def _default_out(args: argparse.Namespace) -> Path:
    stem = Path(args.map).stem
    return Path("runs") / f"{args.planner}__{stem}__{args.uavs}uav__{args.mode}__s{args.seed}"


class _TrainCallback:
    """Built lazily (SB3 imported only when training): progress bar, steps/s, periodic checkpoints."""

    @staticmethod
    def make(planner: Any, total: int, every: int, checkpoint: Path, progress: bool,
             max_seconds: float | None = None) -> Any:
        from stable_baselines3.common.callbacks import BaseCallback

        class CB(BaseCallback):  # type: ignore[misc]
            def _on_training_start(self) -> None:
                self.t0 = time.perf_counter()
                self.n0 = self.num_timesteps
                self.last_ckpt = self.num_timesteps
                self.bar = None
                if progress:
                    from tqdm import tqdm

                    self.bar = tqdm(total=total, initial=self.num_timesteps, unit="step", dynamic_ncols=True,
                                    file=sys.stderr, desc=planner.name)
                self._shown = self.num_timesteps
                self.coverage: list[float] = []
                self.stopped = False

            def _on_step(self) -> bool:
                for info in self.locals["infos"][:: planner.config.n_uavs]:
                    m = info.get("metrics")
                    if m is not None:
                        self.coverage.append(m["coverage"])
                if max_seconds is not None and time.perf_counter() - self.t0 >= max_seconds:
                    self.stopped = True
                    return False
                if self.bar is not None and self.num_timesteps - self._shown >= 1000:
                    self.bar.update(self.num_timesteps - self._shown)
                    self._shown = self.num_timesteps
                return True

            def _on_rollout_end(self) -> None:
                el = time.perf_counter() - self.t0
                sps = (self.num_timesteps - self.n0) / el if el > 0 else 0.0
                self.logger.record("time/agent_steps_per_s", sps)
                if self.coverage:
                    self.logger.record("rollout/coverage_mean", float(np.mean(self.coverage[-100:])))
                    del self.coverage[:-100]
                if self.bar is not None:
                    self.bar.set_postfix(steps_per_s=f"{sps:.0f}")
                if every and self.num_timesteps - self.last_ckpt >= every:
                    planner.save(checkpoint)
                    self.last_ckpt = self.num_timesteps

            def _on_training_end(self) -> None:
                if self.bar is not None:
                    self.bar.update(self.num_timesteps - self._shown)
                    self.bar.close()

        return CB()


#: settings a ``--set`` may change on ``--resume`` (the rest come from the checkpoint): the training maps and
#: start rule, which change what the policy sees next, not the shape of the model or its rollout buffer
RESUME_OVERRIDES = ("train_maps", "train_starts")


def _sigterm(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt  # SIGTERM: save a checkpoint and stop, as Ctrl-C does


def cmd_train(args: argparse.Namespace) -> int:
    from planners import PLANNERS

    if args.planner not in PLANNERS:
        raise UsageError(f"unknown planner {args.planner!r} (known: {', '.join(PLANNERS)})")
    cls = PLANNERS[args.planner]
    if not cls.learns:
        raise UsageError(f"planner {args.planner!r} does not learn; nothing to train")
    if args.timesteps < 1:
        raise UsageError(f"--timesteps must be >= 1, got {args.timesteps}")
    cfg = cli._env_config(args)
    params = cli._parse_settings(args.set)
    explicit = dict(params)
    params["mode"] = args.mode
    if args.threads is not None:
        params["threads"] = args.threads
    out = Path(args.out) if args.out else _default_out(args)
    ckpt, final = out / "checkpoint.zip", out / "model.zip"
    from planners.rl.sb3_planners import make_rl_planner

    try:
        planner = make_rl_planner(args.planner, cfg, seed=args.seed, **params)
    except ValueError as exc:
        raise UsageError(str(exc)) from None

    if ckpt.exists() and not args.resume:
        raise UsageError(f"{ckpt} exists: pass --resume to continue it, or another --out")
    if args.resume and ckpt.exists():
        from planners.rl.sb3_planners import read_meta

        meta = read_meta(ckpt)
        want = planner.train_config().to_dict()
        for key in ("map", "n_uavs", "actions", "reward", "footprint"):
            if meta["config"].get(key) != want.get(key):
                raise UsageError(f"{ckpt} was trained with {key}={meta['config'].get(key)!r}, the command asks "
                                 f"{key}={want.get(key)!r}")
        if meta["params"].get("mode") != args.mode:
            raise UsageError(f"{ckpt} is {meta['params'].get('mode')}, the command asks --mode {args.mode}")
        planner.seed = int(meta["seed"])
        planner.load(ckpt)  # the checkpoint's settings replace the command's ...
        for key in RESUME_OVERRIDES:  # ... except what may change between legs of a training (fine-tuning)
            if key in explicit and explicit[key] != planner.params.get(key):
                print(f"resuming with {key}={explicit[key]!r} (checkpoint: {planner.params.get(key)!r})",
                      file=sys.stderr)
                planner.params[key] = explicit[key]
        planner.model.set_env(planner.make_env(seed=planner.seed + planner.num_timesteps))
        print(f"resuming {ckpt} at {planner.num_timesteps} agent-steps", file=sys.stderr)
    elif args.resume:
        print(f"no checkpoint in {out}: starting fresh", file=sys.stderr)
    if planner.model is None:  # built before OUT exists, so that a bad setting leaves no folder behind
        planner.build(tensorboard_log=str(out / "tb"))
    else:
        planner.model.tensorboard_log = str(out / "tb")
    out.mkdir(parents=True, exist_ok=True)

    start = planner.num_timesteps
    todo = args.timesteps - start
    t0 = time.perf_counter()
    interrupted = stopped = False
    if todo > 0:
        max_s = args.max_minutes * 60 if args.max_minutes else None
        cb = _TrainCallback.make(planner, args.timesteps, args.checkpoint_every, ckpt, not args.no_progress, max_s)
        old = signal.signal(signal.SIGTERM, _sigterm)
        try:
            planner.learn(todo, callback=cb, tb_log_name=args.planner)
        except KeyboardInterrupt:
            interrupted = True
        finally:
            signal.signal(signal.SIGTERM, old)
        stopped = cb.stopped
    wall = time.perf_counter() - t0
    planner.save(ckpt)
    sps = (planner.num_timesteps - start) / wall if wall > 0 else 0.0
    record = {"command": "uavbench " + " ".join(shlex.quote(a) for a in sys.argv[1:]),
              "planner": args.planner, "config": planner.train_config().to_dict(), "params": planner.params,
              "seed": planner.seed, "num_timesteps": planner.num_timesteps, "start_timesteps": start,
              "wall_s": round(wall, 2), "agent_steps_per_s": round(sps, 1), "torch_threads": planner.params["threads"],
              "interrupted": interrupted, "stopped_by_max_minutes": stopped}
    (out / "train.json").write_text(json.dumps(record, indent=1, sort_keys=True) + "\n")
    if interrupted:
        print(f"interrupted at {planner.num_timesteps} agent-steps; checkpoint {ckpt} (--resume continues)",
              file=sys.stderr)
        return 130
    planner.save(final)
    print(f"trained {args.planner} to {planner.num_timesteps} agent-steps in {wall:.1f} s "
          f"({sps:.0f} agent-steps/s); model {final}")
    return 0


def register(sub: Any) -> None:
    t = sub.add_parser("train", help="train an RL planner (progress bar, TensorBoard, checkpoints, --resume)")
    cli._add_task_args(t, planner=False)
    t.add_argument("--planner", required=True, help=f"learning planner ({', '.join(RL_PLANNERS)})")
    t.add_argument("--timesteps", type=int, default=1_000_000, help="total agent-steps (default 1e6)")
    t.add_argument("--mode", choices=("centralized", "decentralized"), default="centralized",
                   help="one shared actor-critic (default) or one per UAV")
    t.add_argument("--out", help="output folder (default runs/<planner>__<map>__<U>uav__<mode>__s<seed>)")
    t.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.zip")
    t.add_argument("--checkpoint-every", type=int, default=50_000, help="agent-steps between checkpoints")
    t.add_argument("--max-minutes", type=float, help="stop after this much wall time (saves the model)")
    t.add_argument("--threads", type=int, help="torch threads (default: the planner's, 1)")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.add_argument("--set", action="append", metavar="KEY=VALUE", help="planner setting (repeatable)")
    t.set_defaults(func=cmd_train)


if register not in cli.EXTRA_COMMANDS:
    cli.EXTRA_COMMANDS.append(register)
    from bench import rlbench  # noqa: E402  (``uavbench bench-rl``)

    cli.EXTRA_COMMANDS.append(rlbench.register)
