"""The ``uavbench`` command line (also ``python -m bench``).

Bad input (a malformed map, an unknown planner, a wrong value) is reported as one line on stderr with
exit code 2, never as a traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from envs.config import EnvConfig
from envs.maps import MapError, builtin_maps, load_map

EXIT_USAGE = 2


class UsageError(Exception):
    """Bad input from the user: printed as one line, exit code 2."""


# ---- helpers ------------------------------------------------------------------------------------------
def _env_config(args: argparse.Namespace) -> EnvConfig:
    kw: dict[str, Any] = {"map": args.map, "n_uavs": args.uavs, "actions": args.actions}
    if getattr(args, "view", None):
        kw["view"] = args.view
    if getattr(args, "starts", None):
        kw["starts"] = args.starts
    if getattr(args, "i_max", None):
        kw["i_max"] = args.i_max
    if getattr(args, "footprint", None):
        kw["footprint"] = tuple(args.footprint)
    cfg = EnvConfig(**kw)
    if getattr(args, "reward", None):
        cfg = cfg.replace(reward=args.reward)
    return cfg


def _parse_settings(pairs: Sequence[str] | None) -> dict[str, Any]:
    """``--set key=value`` planner settings; values are parsed as JSON literals when they can be."""
    out: dict[str, Any] = {}
    for item in pairs or []:
        if "=" not in item:
            raise UsageError(f"--set {item!r}: expected key=value")
        k, v = item.split("=", 1)
        try:
            out[k] = json.loads(v)
        except json.JSONDecodeError:
            out[k] = v
    return out


def _build_planner(args: argparse.Namespace):  # type: ignore[no-untyped-def]
    from planners import PLANNERS

    if args.planner not in PLANNERS:
        raise UsageError(f"unknown planner {args.planner!r} (known: {', '.join(PLANNERS)})")
    cls = PLANNERS[args.planner]
    cfg = _env_config(args)
    params = _parse_settings(getattr(args, "set", None))
    planner = cls(cfg, seed=args.seed, **params)
    model = getattr(args, "model", None)
    if cls.learns:  # evaluate a trained model: the one given, or the one shipped under results/models/
        planner.load(model) if model else planner.load_default()  # type: ignore[attr-defined]
    elif model:
        raise UsageError(f"planner {args.planner!r} does not learn; --model does not apply")
    else:
        planner.fit(getattr(args, "budget", None))
    return planner


def _add_task_args(p: argparse.ArgumentParser, planner: bool = True) -> None:
    if planner:
        p.add_argument("--planner", required=True, help="registered planner name (see `uavbench planners`)")
    p.add_argument("--map", default="E1", help="built-in map name (E1, E2, E3) or path to a map file")
    p.add_argument("--uavs", type=int, default=3, help="number of UAVs (default 3)")
    p.add_argument("--actions", type=int, choices=(4, 5, 8), default=4, help="action set (default 4)")
    p.add_argument("--reward", choices=("T1", "T2", "T3", "shaped"), help="reward function (default shaped)")
    p.add_argument("--footprint", type=int, nargs=2, metavar=("ROWS", "COLS"), help="camera footprint")
    p.add_argument("--i-max", type=int, help="step limit of an episode (default from map size and UAVs)")
    p.add_argument("--seed", type=int, default=0, help="seed (same seed, same output)")
    if planner:
        p.add_argument("--model", help="trained model to load (learning planners)")
        p.add_argument("--set", action="append", metavar="KEY=VALUE", help="planner setting (repeatable)")


# ---- commands -----------------------------------------------------------------------------------------
def cmd_maps(args: argparse.Namespace) -> int:
    if args.action == "list":
        for name in builtin_maps():
            gm = load_map(name)
            print(f"{name}\t{gm.shape[0]}x{gm.shape[1]}\t{gm.n_coverable} coverable\t{len(gm.starts)} starts")
        return 0
    if not args.maps:
        raise UsageError(f"maps {args.action}: give at least one MAP")
    for ref in args.maps:
        gm = load_map(ref)
        h, w = gm.shape
        summary = (f"{gm.name}: {h}x{w}, {gm.n_coverable} coverable, {int(gm.obstacle.sum())} obstacle, "
                   f"{int(gm.nfz.sum())} no-fly, {len(gm.starts)} start cells")
        if args.action == "validate":
            print(f"OK {ref}: {summary}")
        else:
            print(summary)
            print(gm.to_text(), end="")
    return 0


def cmd_planners(args: argparse.Namespace) -> int:
    from planners import PLANNERS

    for name in PLANNERS:
        cls = PLANNERS[name]
        flags = [f for f in ("learns", "recurrent", "offline") if getattr(cls, f)]
        print(f"{name}\t{cls.label}\t{','.join(flags) or '-'}")
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    from bench.evaluate import evaluate

    planner = _build_planner(args)
    res = evaluate(planner, episodes=args.episodes, seed=args.seed)
    summary = res.summary()
    if args.json:
        print(json.dumps(summary, sort_keys=True))
    else:
        for k, v in summary.items():
            print(f"{k:>22}  {v:.4g}" if isinstance(v, float) else f"{k:>22}  {v}")
    return 0


def cmd_render(args: argparse.Namespace) -> int:
    from bench.render import render_rollout

    out = Path(args.out)
    if out.suffix.lower() not in (".gif", ".png"):
        raise UsageError(f"{out}: --out must end in .gif or .png")
    planner = _build_planner(args)
    tr = render_rollout(planner, out, seed=args.seed, cell=args.cell)
    print(f"wrote {out} ({len(tr.positions) - 1} steps)")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    if args.what == "env":
        from bench.envbench import DEFAULT_REFERENCE, run_env_bench

        ref = Path(args.reference) if args.reference else (DEFAULT_REFERENCE if DEFAULT_REFERENCE.exists() else None)
        if ref is not None and not ref.exists():
            raise UsageError(f"{ref}: no such reference sketch")
        if args.no_reference:
            ref = None
        copies = tuple(args.copies)
        res = run_env_bench(copies=copies, uavs=tuple(args.uavs), seconds=args.seconds, map_name=args.map,
                            reference=ref)
        if args.json:
            print(json.dumps(res, indent=1))
        if args.markdown:
            from bench.envbench import to_markdown

            print(to_markdown(res))
        return 0
    raise UsageError(f"unknown benchmark {args.what!r}")


def cmd_models(args: argparse.Namespace) -> int:
    """``models convert``: rewrite model zips pickle-free; ``models inspect``: what a model file holds."""
    from planners.rl import persistence

    if args.out and len(args.files) != 1:
        raise UsageError("models convert --out takes one FILE")
    for f in args.files:
        path = Path(f)
        if args.action == "inspect":
            meta = persistence.read_meta(path)
            persistence.read_weights(path)
            pickles = "yes (ignored when loading; `uavbench models convert` removes them)" \
                if persistence.holds_pickles(path) else "no"
            print(f"{path}: planner {meta['planner']}, {meta['num_timesteps']} agent-steps, trained on "
                  f"{meta['config'].get('map')!r} with {meta['config'].get('n_uavs')} UAVs; pickled values: {pickles}")
            continue
        had = persistence.holds_pickles(path)
        out = persistence.convert(path, args.out)
        print(f"{'converted' if had else 'rewrote'} {path} -> {out} (pickle-free)")
    return 0


# ---- parser -------------------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="uavbench", description="Multi-UAV coverage: RL vs evolutionary planners")
    sub = p.add_subparsers(dest="command", required=True)

    m = sub.add_parser("maps", help="list, show or validate maps")
    m.add_argument("action", choices=("list", "show", "validate"))
    m.add_argument("maps", nargs="*", metavar="MAP", help="built-in name or path")
    m.set_defaults(func=cmd_maps)

    mo = sub.add_parser("models", help="inspect model files, or rewrite old ones without pickled objects")
    mo.add_argument("action", choices=("inspect", "convert"))
    mo.add_argument("files", nargs="+", metavar="FILE", help="model .zip files")
    mo.add_argument("--out", help="convert: write here instead of in place (one FILE)")
    mo.set_defaults(func=cmd_models)

    pl = sub.add_parser("planners", help="list the registered planners")
    pl.set_defaults(func=cmd_planners)

    e = sub.add_parser("evaluate", help="run a planner and print its metrics")
    _add_task_args(e)
    e.add_argument("--episodes", type=int, default=10, help="episodes (default 10)")
    e.add_argument("--json", action="store_true", help="print one JSON object")
    e.set_defaults(func=cmd_evaluate)

    r = sub.add_parser("render", help="draw a rollout as a GIF animation or a PNG picture")
    _add_task_args(r)
    r.add_argument("--out", required=True, help="FILE.gif or FILE.png")
    r.add_argument("--cell", type=int, default=32, help="pixels per cell")
    r.set_defaults(func=cmd_render)

    b = sub.add_parser("bench", help="speed benchmarks")
    b.add_argument("what", choices=("env",))
    b.add_argument("--json", action="store_true", help="print the result as JSON")
    b.add_argument("--markdown", action="store_true", help="print the result as a markdown table")
    b.add_argument("--seconds", type=float, default=2.0, help="seconds per measured cell")
    b.add_argument("--copies", type=int, nargs="+", default=[1, 16, 64, 256])
    b.add_argument("--uavs", type=int, nargs="+", default=[3, 8])
    b.add_argument("--map", default="E1")
    b.add_argument("--reference", help="path to the reference sketch_env.py")
    b.add_argument("--no-reference", action="store_true", help="skip the reference sketch")
    b.set_defaults(func=cmd_bench)

    for register in EXTRA_COMMANDS:
        register(sub)
    return p


#: other modules add subcommands here (train, run, report, check, tune), each ``register(subparsers)``
EXTRA_COMMANDS: list[Callable[[Any], None]] = []


def main(argv: Sequence[str] | None = None) -> int:
    _load_extra_commands()
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (UsageError, MapError) as exc:
        print(f"uavbench: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except ValueError as exc:  # config validation (EnvConfig, planner settings)
        print(f"uavbench: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("uavbench: interrupted", file=sys.stderr)
        return 130


def _load_extra_commands() -> None:
    """Import the modules that register more subcommands (kept apart so each owns its command)."""
    import importlib

    for mod in ("bench.train_cli", "bench.runner_cli", "bench.tune", "bench.studies"):
        try:
            importlib.import_module(mod)
        except ModuleNotFoundError as exc:
            if exc.name != mod:
                raise


if __name__ == "__main__":
    # run as ``python -m bench.cli``: the other modules register their commands on ``bench.cli``, the
    # importable module, not on this ``__main__`` copy of it
    from bench.cli import main as _main

    sys.exit(_main())
