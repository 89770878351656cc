"""``uavbench train`` (and ``uavbench recipes``): train an RL planner, with a progress bar, TensorBoard logs,
steps/s, atomic checkpoints and ``--resume``.

Output folder (``--out``, default ``runs/<planner>__<map>__<U>uav__<mode>__s<seed>``)::

    checkpoint.zip   the latest checkpoint (written to a temporary file, then renamed: a kill at any
                     moment leaves the previous complete checkpoint)
    model.zip        the final model, once ``--timesteps`` are reached
    tb/              TensorBoard logs (``tensorboard --logdir OUT/tb``); ``time/agent_steps_per_s``
    train.json       the command, settings, timestep counter, wall time and agent-steps/s of the last leg,
                     and ``legs``: one such entry per leg (the first run and every ``--resume``), written
                     atomically

``--max-minutes M`` stops after M minutes of training wall time (the model is saved as if finished);
SIGTERM or Ctrl-C saves a checkpoint and exits 130. ``--resume`` loads ``checkpoint.zip`` and trains on
until the counter reaches ``--timesteps`` (the total, not a further amount). Every zip records the
planner, its settings, the task (map, UAVs, actions, reward, view), the seed, the counter and the package
versions; ``uavbench evaluate --model`` checks them.
"""

from __future__ import annotations

import argparse
import json
import math
import shlex
import signal
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from bench.cli.common import (
    UsageError,
    add_task_args,
    check_out,
    env_config,
    float_in,
    int_in,
    parse_settings,
)
from planners.atomic import dumps, write_text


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
    recipe = _apply_recipe(args) if args.recipe else None
    planner, explicit, out = _make_planner(args, recipe)
    ckpt, final = out / "checkpoint.zip", out / "model.zip"
    if ckpt.exists() and not args.resume:
        raise UsageError(f"{ckpt} exists: pass --resume to continue it, or another --out")
    type(planner).check_budget(args.timesteps)
    legs: list[dict[str, Any]] = []
    if args.resume and ckpt.exists():
        legs = _resume(args, planner, explicit, ckpt, out / "train.json")
    elif args.resume:
        print(f"no checkpoint in {out}: starting fresh", file=sys.stderr)
    if planner.model is None:  # built before OUT exists, so that a bad setting leaves no folder behind
        planner.build(tensorboard_log=str(out / "tb"))
    else:
        planner.model.tensorboard_log = str(out / "tb")
    validation = recipe.validation if recipe else _validation_from_args(args)
    out.mkdir(parents=True, exist_ok=True)
    if recipe is not None:
        write_text(out / "recipe.toml", recipe.text)

    start = planner.num_timesteps
    t0 = time.perf_counter()
    interrupted, stopped = _learn(args, planner, validation, out, args.timesteps - start)
    wall = time.perf_counter() - t0
    planner.save(ckpt)
    sps = (planner.num_timesteps - start) / wall if wall > 0 else 0.0
    record = {"command": "uavbench " + " ".join(shlex.quote(a) for a in sys.argv[1:]),
              "planner": args.planner, "config": planner.train_config().to_dict(), "params": planner.settings.to_dict(),
              "seed": planner.seed, "num_timesteps": planner.num_timesteps, "start_timesteps": start,
              "wall_s": round(wall, 2), "agent_steps_per_s": round(sps, 1), "torch_threads": planner.settings.threads,
              "interrupted": interrupted, "stopped_by_max_minutes": stopped,
              "recipe": str(recipe.path) if recipe else None}
    if planner.info.get("demonstrations"):  # the expert's flights and the cloning, before the RL steps
        record["demonstrations"] = planner.info["demonstrations"]
    if validation is not None and (out / "validation.json").exists():
        vlog = json.loads((out / "validation.json").read_text())
        record["validation_best"] = vlog.get("best")
        record["validation_s"] = round(sum(p.get("seconds", 0.0) for p in vlog.get("points", [])), 2)
    # the last leg at the top (what the docs and older readers use), every leg of the training in ``legs``
    write_text(out / "train.json", dumps({**record, "legs": [*legs, record]}, indent=1, sort_keys=True) + "\n")
    if interrupted:
        print(f"interrupted at {planner.num_timesteps} agent-steps; checkpoint {ckpt} (--resume continues)",
              file=sys.stderr)
        return 130
    planner.save(final)
    if validation is not None:
        print(f"best checkpoint on the validation maps: {out / 'best.zip'} ({out / 'validation.json'})")
    print(f"trained {args.planner} to {planner.num_timesteps} agent-steps in {wall:.1f} s "
          f"({sps:.0f} agent-steps/s); model {final}")
    return 0


def _make_planner(args: argparse.Namespace, recipe: Any) -> tuple[Any, dict[str, Any], Path]:
    """The learner the command (and its recipe) asks for, its explicit settings, and the output folder
    (checked, not created)."""
    from planners import PLANNERS
    from planners.rl.sb3_planners import make_rl_planner

    if args.planner is None:
        raise UsageError("train: give --planner or --recipe")
    if args.timesteps is None:
        args.timesteps = 1_000_000
    if args.planner not in PLANNERS:
        raise UsageError(f"unknown planner {args.planner!r} (known: {', '.join(PLANNERS)})")
    if not PLANNERS[args.planner].learns:
        raise UsageError(f"planner {args.planner!r} does not learn; nothing to train")
    cfg = env_config(args)
    params = {**(recipe.settings if recipe else {}), **parse_settings(args.set)}
    if args.timesteps < 1 and not (args.timesteps == 0 and params.get("demonstrations")):
        raise UsageError(f"--timesteps must be >= 1 (0 only with demonstrations), got {args.timesteps}")
    explicit = dict(params)
    params["mode"] = args.mode
    if args.threads is not None:
        params["threads"] = args.threads
    if args.max_minutes is not None and not (math.isfinite(args.max_minutes) and args.max_minutes > 0):
        raise UsageError(f"--max-minutes must be > 0, got {args.max_minutes}")
    out = Path(args.out) if args.out else _default_out(args)
    check_out(out)  # before any work: a file, a read-only folder or a name too long is refused now
    try:
        planner = make_rl_planner(args.planner, cfg, seed=args.seed, **params)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    return planner, explicit, out


def _resume(args: argparse.Namespace, planner: Any, explicit: dict[str, Any], ckpt: Path,
            train_json: Path) -> list[dict[str, Any]]:
    """Load the checkpoint into ``planner`` (refused when it was trained on another task or mode); the legs
    of the training so far."""
    from planners.rl.sb3_planners import read_meta

    legs = _earlier_legs(train_json)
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
        stored = getattr(planner.settings, key, None)
        if key in explicit and explicit[key] != stored:
            print(f"resuming with {key}={explicit[key]!r} (checkpoint: {stored!r})", file=sys.stderr)
            planner.settings = planner.settings.updated(**{key: explicit[key]})
    planner.model.set_env(planner.make_env(seed=planner.seed + planner.num_timesteps))
    print(f"resuming {ckpt} at {planner.num_timesteps} agent-steps", file=sys.stderr)
    return legs


def _learn(args: argparse.Namespace, planner: Any, validation: Any, out: Path, todo: int) -> tuple[bool, bool]:
    """Train ``todo`` more agent-steps (checkpoints, validation, SIGTERM and Ctrl-C saved as interrupts);
    whether it was interrupted, and whether ``--max-minutes`` stopped it."""
    if todo <= 0 and not getattr(planner, "demonstrations_pending", False):
        return False, False  # nothing to train (0 agent-steps still clone a demonstrations recipe's expert)
    interrupted = False
    max_s = args.max_minutes * 60 if args.max_minutes else None
    cb = _TrainCallback.make(planner, args.timesteps, args.checkpoint_every, out / "checkpoint.zip",
                             not args.no_progress, max_s)
    callbacks = [cb]
    if validation is not None:
        from bench.validation import make_callback

        vcb = make_callback(planner, validation, out / "best.zip", out / "validation.json")
        callbacks.append(vcb)
    old = signal.signal(signal.SIGTERM, _sigterm)
    try:
        planner.learn(todo, callback=callbacks, tb_log_name=args.planner)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        signal.signal(signal.SIGTERM, old)
    if validation is not None and not interrupted and vcb.last < planner.num_timesteps:
        vcb.evaluate_now()  # the final policy is a candidate too
    if validation is not None and not interrupted:
        from bench.validation import final_selection

        fs = final_selection(planner, validation, out / "best.zip", out / "validation.json")
        if fs is not None:
            print(f"final selection on {fs['episodes']} episodes per validation map: kept the {fs['kept']} "
                  f"policy ({fs[fs['kept']]['timesteps']:,} agent-steps)", file=sys.stderr)
    return interrupted, cb.stopped


def _earlier_legs(path: Path) -> list[dict[str, Any]]:
    """The legs recorded in an earlier ``train.json`` (a file of the one-leg format is one leg); a file that
    does not read back is reported and its legs are lost, the training goes on."""
    from envs.maps import FileRefused, read_regular_file

    if not path.exists():
        return []
    try:
        prev = json.loads(read_regular_file(path, 64 << 20, "train.json"))
    except (OSError, FileRefused, ValueError) as exc:
        print(f"uavbench: warning: {path}: not readable ({exc}); its earlier legs are not kept", file=sys.stderr)
        return []
    if not isinstance(prev, dict):
        return []
    legs = prev.get("legs")
    if isinstance(legs, list):
        return [leg for leg in legs if isinstance(leg, dict)]
    return [prev]


#: what a recipe sets, and the parser's defaults it replaces (a flag given explicitly must agree with it)
_RECIPE_TASK = {"map": ("map", "E1"), "uavs": ("uavs", 3), "actions": ("actions", 4), "reward": ("reward", None),
                "mode": ("mode", "centralized"), "seed": ("seed", 0), "sensing": ("sensing", None)}


def _apply_recipe(args: argparse.Namespace) -> Any:
    """Fill the command's task, budget and settings from ``--recipe`` (``--set``, ``--timesteps``,
    ``--max-minutes``, ``--threads`` and ``--out`` still apply on top of it)."""
    from bench.recipes import check_recipe, load_recipe

    recipe = load_recipe(args.recipe)
    if args.planner not in (None, recipe.planner):
        raise UsageError(f"--planner {args.planner} conflicts with recipe {recipe.name} ({recipe.planner})")
    args.planner = recipe.planner
    for key, (attr, default) in _RECIPE_TASK.items():
        given, wanted = getattr(args, attr, default), getattr(recipe, key)
        if wanted is None:  # a task key the recipe leaves open (sensing): the command's value stands
            continue
        if given != default and given != wanted:
            raise UsageError(f"--{attr.replace('_', '-')} {given} conflicts with recipe {recipe.name} ({wanted})")
        setattr(args, attr, wanted)
    if args.timesteps is None:
        args.timesteps = recipe.timesteps
    if args.max_minutes is None:
        args.max_minutes = recipe.max_minutes
    if args.threads is None:
        args.threads = recipe.threads
    check_recipe(recipe)
    return recipe


def _validation_from_args(args: argparse.Namespace) -> Any:
    if not args.val_maps:
        return None
    from bench.validation import ValidationSet
    from planners.rl.train_env import expand_train_maps

    return ValidationSet(maps=tuple(expand_train_maps(args.val_maps)), uavs=(args.uavs,),
                         episodes=args.val_episodes, every=args.val_every, seed=args.seed)


def cmd_recipes(args: argparse.Namespace) -> int:
    """``uavbench recipes``: the built-in training recipes, one line each."""
    from bench.recipes import list_recipes, load_recipe

    for name in list_recipes():
        r = load_recipe(name)
        cap = f", <= {r.max_minutes:g} min" if r.max_minutes else ""
        print(f"{name}\t{r.planner}\t{r.timesteps:,} agent-steps{cap}\t{r.description}")
    return 0


def add_recipes(rc: argparse.ArgumentParser) -> None:
    """The options of ``uavbench recipes`` (none)."""
    rc.set_defaults(func=cmd_recipes)


def add_train(t: argparse.ArgumentParser) -> None:
    """The options of ``uavbench train``."""
    add_task_args(t, planner=False)
    t.add_argument("--planner", help="a learning planner (`uavbench planners` marks them: learns)")
    t.add_argument("--recipe", help="a training recipe (built-in name, `uavbench recipes`, or a TOML path): "
                                    "planner, task, budget, settings, validation maps")
    t.add_argument("--timesteps", type=int_in(0, 10**10), help="total agent-steps (default 1e6, or the recipe's; 0 "
                   "with demonstrations: the cloned policy alone)")
    t.add_argument("--val-maps", nargs="+", metavar="MAP",
                   help="validation maps (e.g. maze:16:16:9001-9004): OUT/best.zip keeps the best checkpoint")
    t.add_argument("--val-every", type=int_in(1), default=250_000, help="agent-steps between validations")
    t.add_argument("--val-episodes", type=int_in(1, 10_000), default=2, help="episodes per validation map")
    t.add_argument("--mode", choices=("centralized", "decentralized"), default="centralized",
                   help="one shared actor-critic (default) or one per UAV")
    t.add_argument("--out", help="output folder (default runs/<planner>__<map>__<U>uav__<mode>__s<seed>)")
    t.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.zip")
    t.add_argument("--checkpoint-every", type=int_in(0), default=50_000,
                   help="agent-steps between checkpoints (0: only at the end)")
    t.add_argument("--max-minutes", type=float_in(0, 10**7),
                   help="stop after this much wall time, > 0 (saves the model)")
    t.add_argument("--threads", type=int_in(1, 1024), help="torch threads (default: the planner's, 1)")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.add_argument("--set", action="append", metavar="KEY=VALUE", help="planner setting (repeatable)")
    t.set_defaults(func=cmd_train)
