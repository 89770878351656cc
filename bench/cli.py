"""The ``uavbench`` command line (also ``python -m bench``).

Bad input (a malformed map, an unknown planner, a wrong value) is reported as one line on stderr with
exit code 2, never as a traceback.
"""

from __future__ import annotations

import argparse
import errno
import json
import math
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn

from envs.config import I_MAX_LIMIT, EnvConfig
from envs.maps import (
    N_STARTS,
    POCKET_RULES,
    UNREACHABLE_RULES,
    GridMap,
    MapError,
    builtin_maps,
    check_actions,
    is_movingai,
    load_map,
    movingai_map,
    read_map_file,
    with_unreachable,
)

EXIT_USAGE = 2


class UsageError(Exception):
    """Bad input from the user: printed as one line, exit code 2."""


class Parser(argparse.ArgumentParser):
    """argparse with the one-line error of every other refusal (``uavbench: error: ...``, exit 2) instead of
    a usage block; subparsers inherit it (argparse builds them with the parent's class)."""

    def error(self, message: str) -> NoReturn:
        cmd = self.prog.split(" ", 1)[1] if " " in self.prog else ""
        print(f"uavbench: error: {cmd + ': ' if cmd else ''}{message}", file=sys.stderr)
        raise SystemExit(EXIT_USAGE)


# ---- typed option values (checked by argparse, before any work) -----------------------------------------
SEED_MAX = 2**32 - 1  #: numpy's RandomState (the RL planners' private state) takes seeds below 2**32
MAX_EPISODES = 100_000


def int_in(lo: int, hi: int | None = None) -> Callable[[str], int]:
    """argparse type: an integer in ``lo..hi``."""

    def parse(value: str) -> int:
        try:
            n = int(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {value!r}") from None
        if n < lo or (hi is not None and n > hi):
            raise argparse.ArgumentTypeError(f"must be in {lo:,}..{hi:,}, got {n:,}" if hi is not None
                                             else f"must be >= {lo:,}, got {n:,}")
        return n

    parse.__name__ = "int"
    return parse


def float_in(lo: float, hi: float, lo_open: bool = True) -> Callable[[str], float]:
    """argparse type: a finite number in ``(lo, hi]`` (``[lo, hi]`` with ``lo_open=False``)."""

    def parse(value: str) -> float:
        try:
            x = float(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {value!r}") from None
        low_ok = x > lo if lo_open else x >= lo
        if not math.isfinite(x) or not low_ok or x > hi:
            raise argparse.ArgumentTypeError(f"must be {'>' if lo_open else '>='} {lo:g} and <= {hi:g}, got {value}")
        return x

    parse.__name__ = "float"
    return parse


def sensing_arg(value: str) -> str | int:
    """argparse type: ``known`` or a sensor radius (``EnvConfig.sensing``)."""
    from envs.config import parse_sensing

    try:
        return parse_sensing(value)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


sensing_arg.__name__ = "sensing"


def dumps(obj: Any, **kw: Any) -> str:
    """JSON for output (``--json``, records, train.json): strict, so a non-finite number is never written as
    a bare ``NaN``; non-finite floats become ``null``."""
    return json.dumps(finite(obj), allow_nan=False, **kw)


def finite(obj: Any) -> Any:
    """``obj`` with every non-finite float replaced by None (strict JSON parsers reject NaN / Infinity)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [finite(v) for v in obj]
    if hasattr(obj, "tolist") and hasattr(obj, "dtype"):  # numpy scalars and arrays
        return finite(obj.tolist())
    return obj


def check_out(path: str | Path, kind: str = "folder", what: str = "--out") -> Path:
    """Refuse an output path that cannot be written, before any work: a ``folder`` that is an existing file,
    a ``file`` that is an existing folder, a name too long for the filesystem, a parent that is a file or
    cannot be written. Nothing is created."""
    path = Path(path)
    try:
        return _check_out(path, kind, what)
    except OSError as exc:  # a name too long to even look up, a folder that cannot be searched
        raise UsageError(f"{path}: {what}: {exc.strerror or exc}") from None


def _check_out(path: Path, kind: str, what: str) -> Path:
    if kind == "folder" and path.exists() and not path.is_dir():
        raise UsageError(f"{path}: {what} names an existing file, not a folder")
    if kind == "file" and path.is_dir():
        raise UsageError(f"{path}: {what} names a folder, expected a file")
    probe = path if path.is_absolute() else Path.cwd() / path
    anc = probe if kind == "folder" else probe.parent
    parts = [] if kind == "folder" else [probe.name]
    while not anc.exists():  # the first existing ancestor must be a writable folder
        parts.append(anc.name)
        anc = anc.parent
    if not anc.is_dir():
        raise UsageError(f"{path}: {what}: {anc} is a file, not a folder")
    try:
        name_max = os.pathconf(anc, "PC_NAME_MAX")
    except (OSError, ValueError):
        name_max = 255
    for name in parts:
        if len(os.fsencode(name)) > name_max:
            raise UsageError(f"{path}: {what}: the name {name[:40]!r}... is longer than the filesystem allows "
                             f"({name_max} bytes)")
    if not os.access(anc, os.W_OK | os.X_OK):
        raise UsageError(f"{path}: {what}: {anc} is not writable")
    return path


# ---- helpers ------------------------------------------------------------------------------------------
def _env_config(args: argparse.Namespace) -> EnvConfig:
    kw: dict[str, Any] = {"map": task_map(args), "n_uavs": args.uavs, "actions": args.actions}
    if getattr(args, "view", None):
        kw["view"] = args.view
    if getattr(args, "starts", None):
        kw["starts"] = args.starts
    if getattr(args, "i_max", None) is not None:  # 0 is refused by EnvConfig, not read as "the default"
        kw["i_max"] = args.i_max
    if getattr(args, "footprint", None):
        kw["footprint"] = tuple(args.footprint)
    if getattr(args, "sensing", None) is not None:
        kw["sensing"] = args.sensing
    cfg = EnvConfig(**kw)
    if getattr(args, "reward", None):
        cfg = cfg.replace(reward=args.reward)
    return cfg


UNREACHABLE_HELP = ("coverable cells no UAV can reach: refuse the map (error, the default) or ignore them "
                    "(made obstacles: not coverable, counted as unreachable_cells, coverage over the rest)")


def add_unreachable_arg(p: argparse.ArgumentParser) -> None:
    """``--unreachable error|ignore`` for a command that takes ``--map`` (read with :func:`task_map`)."""
    p.add_argument("--unreachable", choices=UNREACHABLE_RULES, default="error", help=UNREACHABLE_HELP)


def task_map(args: argparse.Namespace) -> str:
    """The map reference of ``--map`` under ``--unreachable`` (``reachable:MAP`` for ignore)."""
    return with_unreachable(args.map, getattr(args, "unreachable", None) or "error")


def _no_constant(name: str) -> Any:
    raise ValueError(f"non-finite number {name}")


def parse_json(text: str, what: str) -> Any:
    """Strict JSON from the command line (NaN / Infinity refused); a one-line ``UsageError`` otherwise."""
    try:
        return json.loads(text, parse_constant=_no_constant)
    except ValueError as exc:
        raise UsageError(f"{what}: not valid JSON ({exc})") from None


def _parse_settings(pairs: Sequence[str] | None) -> dict[str, Any]:
    """``--set key=value`` planner settings; values are parsed as JSON literals when they can be (``NaN`` and
    ``Infinity`` stay strings, which every number setting refuses)."""
    out: dict[str, Any] = {}
    for item in pairs or []:
        if "=" not in item:
            raise UsageError(f"--set {item!r}: expected key=value")
        k, v = item.split("=", 1)
        if not k:
            raise UsageError(f"--set {item!r}: empty setting name")
        if k in out:
            raise UsageError(f"--set {k} is given twice")
        try:
            out[k] = json.loads(v, parse_constant=_no_constant)
        except ValueError:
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
    p.add_argument("--uavs", type=int_in(1, 64), default=3, help="number of UAVs (default 3)")
    p.add_argument("--actions", type=int, choices=(4, 5, 8), default=4, help="action set (default 4)")
    p.add_argument("--reward", choices=("T1", "T2", "T3", "shaped"), help="reward function (default shaped)")
    p.add_argument("--footprint", type=int_in(1, 64), nargs=2, metavar=("ROWS", "COLS"), help="camera footprint")
    p.add_argument("--i-max", type=int_in(1, I_MAX_LIMIT),
                   help="step limit of an episode (default from map size and UAVs)")
    p.add_argument("--seed", type=int_in(0, SEED_MAX), default=0, help="seed (same seed, same output)")
    p.add_argument("--sensing", type=sensing_arg, metavar="R|known",
                   help="known (default: the whole map is known) or a sensor radius R >= 1 (an unknown map)")
    add_unreachable_arg(p)
    if planner:
        p.add_argument("--model", help="trained model to load (learning planners)")
        p.add_argument("--set", action="append", metavar="KEY=VALUE", help="planner setting (repeatable)")


# ---- commands -----------------------------------------------------------------------------------------
def cmd_maps(args: argparse.Namespace) -> int:
    _check_maps_options(args)
    if args.action == "list":
        for name in builtin_maps():
            gm = load_map(name)
            print(f"{name}\t{gm.shape[0]}x{gm.shape[1]}\t{gm.n_coverable} coverable\t{len(gm.starts)} starts")
        return 0
    if not args.maps:
        raise UsageError(f"maps {args.action}: give at least one MAP")
    if args.action == "import":
        return _maps_import(args)
    bad = 0
    for ref in args.maps:
        try:
            gm = load_map(ref, pockets=args.pockets)
            if args.action == "validate":
                check_actions(gm, args.actions)
        except MapError as exc:
            if args.action != "validate":
                raise
            _error(str(exc))  # every bad file gets its line; the exit code says whether any was bad
            bad += 1
            continue
        if args.action == "validate":
            print(f"OK {ref}: {_map_summary(gm)}")
        else:
            print(_map_summary(gm))
            print(gm.to_text(), end="")
    return EXIT_USAGE if bad else 0


_IMPORT_ONLY = ("crop", "starts", "n_starts", "out")


def _check_maps_options(args: argparse.Namespace) -> None:
    if args.unreachable is not None:
        rule = "obstacle" if args.unreachable == "ignore" else "error"
        if args.pockets not in ("error", rule):
            raise UsageError(f"maps {args.action}: --unreachable {args.unreachable} contradicts "
                             f"--pockets {args.pockets}")
        args.pockets = rule
    given = [k for k in _IMPORT_ONLY if getattr(args, k) is not None]
    if args.action != "import" and given:
        raise UsageError(f"maps {args.action}: --{given[0].replace('_', '-')} applies to maps import only")
    if args.action == "list" and (args.maps or args.pockets != "error"):
        raise UsageError("maps list takes no MAP and no --pockets")
    if args.action != "validate" and args.actions is not None:
        raise UsageError(f"maps {args.action}: --actions applies to maps validate only")
    if args.action == "validate" and args.actions is None:
        args.actions = 4


def _map_summary(gm: GridMap) -> str:
    h, w = gm.shape
    out = (f"{gm.name}: {h}x{w}, {gm.n_coverable} coverable, {int(gm.obstacle.sum())} obstacle, "
           f"{int(gm.nfz.sum())} no-fly, {len(gm.starts)} start cells")
    if gm.dropped:
        out += f", {gm.dropped} unreachable cell(s) made obstacles"
    return out


def _maps_import(args: argparse.Namespace) -> int:
    """``maps import FILE.map``: a Moving AI map as a text map, on stdout or atomically in ``--out``."""
    from bench.atomic import write_text

    if len(args.maps) != 1:
        raise UsageError(f"maps import takes one FILE.map, got {len(args.maps)}")
    src = args.maps[0]
    out = check_out(args.out, "file") if args.out else None
    data = read_map_file(src)
    if not is_movingai(data[:64].decode("utf-8", "replace")):
        raise MapError(src, "not a Moving AI map (its first line must be 'type octile')", line=1)
    gm = movingai_map(data, src, crop=args.crop, starts=args.starts or "corner",
                      n_starts=args.n_starts or N_STARTS, pockets=args.pockets)
    if out is None:  # the map alone on stdout, so `maps import X.map > x.txt` works; the summary aside
        print(gm.to_text(), end="")
        print(f"uavbench: imported {src}: {_map_summary(gm)}", file=sys.stderr)
    else:
        write_text(out, gm.to_text())
        print(f"wrote {out}: {_map_summary(gm)}")
    return 0


def cmd_planners(args: argparse.Namespace) -> int:
    from planners import PLANNERS

    for name in PLANNERS:
        cls = PLANNERS[name]
        flags = [f for f in ("learns", "recurrent", "offline") if getattr(cls, f)]
        if "radius" in cls.sensing_modes:
            flags.append("unknown-maps")
        print(f"{name}\t{cls.label}\t{','.join(flags) or '-'}")
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    from bench.evaluate import evaluate

    if args.episodes > MAX_EPISODES:
        raise UsageError(f"--episodes must be <= {MAX_EPISODES:,}, got {args.episodes:,}")
    planner = _build_planner(args)
    res = evaluate(planner, episodes=args.episodes, seed=args.seed)
    summary = brief_summary(res.summary())
    if args.json:
        print(dumps(summary, sort_keys=True))
    else:
        for k, v in summary.items():
            print(f"{k:>22}  {v:.4g}" if isinstance(v, float) else f"{k:>22}  {v}")
    return 0


#: planner info left out of ``evaluate``'s summary: a loaded model's training curve (100+ KB; it stays in the
#: model file). Any other list or table longer than ``BULKY_CHARS`` of JSON is left out too.
BULKY_INFO = ("curve",)
BULKY_CHARS = 1000


def brief_summary(summary: dict[str, Any]) -> dict[str, Any]:
    """``evaluate``'s summary without bulky info (named in ``omitted``), with a short model description."""
    out = {k: v for k, v in summary.items() if k not in BULKY_INFO}
    omitted = [k for k in BULKY_INFO if k in summary]
    for k, v in summary.items():
        if k in out and isinstance(v, dict | list | tuple) and len(dumps(v)) > BULKY_CHARS:
            del out[k]
            omitted.append(k)
    if omitted:
        out["omitted"] = sorted(omitted)
    if isinstance(summary.get("model"), str):
        out.update(_model_brief(summary["model"]))
    return out


def _model_brief(path: str) -> dict[str, Any]:
    """What a model was trained on, in a few words (empty when the file cannot be read again)."""
    from planners.rl import persistence

    try:
        meta = persistence.read_meta(path)
    except (OSError, ValueError):
        return {}
    cfg, params = meta["config"], meta["params"]
    out: dict[str, Any] = {"model_trained_on": f"{cfg.get('map')}, {cfg.get('n_uavs')} UAVs, "
                                               f"{cfg.get('actions')} actions"}
    if isinstance(params.get("train_maps"), list) and len(dumps(params["train_maps"])) <= BULKY_CHARS:
        out["model_train_maps"] = params["train_maps"]
    curve = meta.get("curve")
    if isinstance(curve, dict):
        out["model_curve_points"] = max((len(v) for v in curve.values() if isinstance(v, list)), default=0)
    return out


def cmd_render(args: argparse.Namespace) -> int:
    from bench.render import render_rollout

    out = Path(args.out)
    if out.suffix.lower() not in (".gif", ".png"):
        raise UsageError(f"{out}: --out must end in .gif or .png")
    check_out(out, "file")
    planner = _build_planner(args)
    tr = render_rollout(planner, out, seed=args.seed, cell=args.cell)
    print(f"wrote {out} ({len(tr.positions) - 1} steps)")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    if args.what == "env":
        from bench.envbench import DEFAULT_REFERENCE, run_env_bench

        ref = Path(args.reference) if args.reference else (DEFAULT_REFERENCE if DEFAULT_REFERENCE.exists() else None)
        if ref is not None and not ref.is_file():
            raise UsageError(f"{ref}: no such reference sketch (not a regular file)")
        if args.no_reference:
            ref = None
        copies = tuple(args.copies)
        res = run_env_bench(copies=copies, uavs=tuple(args.uavs), seconds=args.seconds, map_name=task_map(args),
                            reference=ref, sensing=args.sensing)
        if args.json:
            print(dumps(res, indent=1))
        if args.markdown:
            from bench.envbench import to_markdown

            print(to_markdown(res))
        return 0
    raise UsageError(f"unknown benchmark {args.what!r}")


def cmd_models(args: argparse.Namespace) -> int:
    """``models convert``: rewrite model zips pickle-free; ``models inspect``: what a model file holds;
    ``models show``: its record (settings, task, agent-steps, wall time) and, with ``--curve``, its curve."""
    from planners.rl import persistence

    if args.out and len(args.files) != 1:
        raise UsageError("models convert --out takes one FILE")
    if args.action != "convert" and args.out:
        raise UsageError(f"models {args.action}: --out applies to models convert only")
    if args.action != "show" and (args.curve or args.json):
        raise UsageError(f"models {args.action}: --{'curve' if args.curve else 'json'} applies to models show only")
    if args.action == "show":
        from bench.models_cli import format_record, model_record

        recs = [model_record(f, curve=args.curve) for f in args.files]
        if args.json:
            print(dumps(recs[0] if len(recs) == 1 else recs, sort_keys=True))
        else:
            print("\n".join(format_record(r) for r in recs))
        return 0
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
    p = Parser(prog="uavbench", description="Multi-UAV coverage: RL vs evolutionary planners")
    sub = p.add_subparsers(dest="command", required=True)

    m = sub.add_parser("maps", help="list, show, validate or import maps")
    m.add_argument("action", choices=("list", "show", "validate", "import"))
    m.add_argument("maps", nargs="*", metavar="MAP", help="built-in name or path (import: one Moving AI FILE.map)")
    m.add_argument("--pockets", choices=POCKET_RULES, default="error",
                   help="cells no UAV can reach: refuse the map (error, the default) or make them obstacles")
    m.add_argument("--unreachable", choices=UNREACHABLE_RULES,
                   help="the same rule in the words of the other commands: ignore = --pockets obstacle")
    m.add_argument("--actions", type=int, choices=(4, 5, 8),
                   help="validate: the action set the map must suit (default 4; 8 accepts diagonal-only regions)")
    m.add_argument("--crop", type=int_in(0, 1 << 20), nargs=4, metavar=("R0", "C0", "H", "W"),
                   help="import: rows R0..R0+H-1 and columns C0..C0+W-1 (0-based)")
    m.add_argument("--starts", metavar="corner|random|SCEN",
                   help="import: start cells: corner (default), random (none: seeded random starts) or a .scen file")
    m.add_argument("--n-starts", type=int_in(1, 64), help=f"import: start cells to place (default {N_STARTS})")
    m.add_argument("--out", help="import: write the text map here (default: print it)")
    m.set_defaults(func=cmd_maps)

    mo = sub.add_parser("models", help="show or inspect model files, or rewrite old ones without pickled objects")
    mo.add_argument("action", choices=("show", "inspect", "convert"))
    mo.add_argument("files", nargs="+", metavar="FILE", help="model .zip files")
    mo.add_argument("--out", help="convert: write here instead of in place (one FILE)")
    mo.add_argument("--curve", action="store_true", help="show: print the training curve too")
    mo.add_argument("--json", action="store_true", help="show: print the record as JSON")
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
    r.add_argument("--cell", type=int_in(2, 256), default=32, help="pixels per cell")
    r.set_defaults(func=cmd_render)

    b = sub.add_parser("bench", help="speed benchmarks")
    b.add_argument("what", choices=("env",))
    b.add_argument("--json", action="store_true", help="print the result as JSON")
    b.add_argument("--markdown", action="store_true", help="print the result as a markdown table")
    b.add_argument("--seconds", type=float_in(0, 3600), default=2.0, help="seconds per measured cell")
    b.add_argument("--copies", type=int_in(1, 4096), nargs="+", default=[1, 16, 64, 256])
    b.add_argument("--uavs", type=int_in(1, 64), nargs="+", default=[3, 8])
    b.add_argument("--map", default="E1")
    add_unreachable_arg(b)
    b.add_argument("--sensing", type=sensing_arg, default="known", metavar="R|known",
                   help="also time the simulator on the unknown map with sensor radius R (the cost of sensing)")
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
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help (0) or a refused option (2, its line already printed)
        return exc.code if isinstance(exc.code, int) else EXIT_USAGE
    try:
        return int(args.func(args) or 0)
    except (UsageError, MapError) as exc:
        return _error(str(exc))
    except ValueError as exc:  # config validation (EnvConfig, planner settings)
        return _error(str(exc))
    except OSError as exc:  # an output or input path the system refuses (a file as folder, a read-only disk)
        return _error(os_error_line(exc))
    except KeyboardInterrupt:
        print("uavbench: interrupted", file=sys.stderr)
        return 130


def _error(msg: str) -> int:
    lines = msg.strip().splitlines() or [""]
    print(f"uavbench: error: {lines[0] if len(lines) == 1 else ' '.join(x.strip() for x in lines)}", file=sys.stderr)
    return EXIT_USAGE


def os_error_line(exc: OSError) -> str:
    """One line for an ``OSError``: the file, then the system's reason."""
    reason = exc.strerror or errno.errorcode.get(exc.errno or 0, "") or str(exc)
    if exc.filename is not None:
        return f"{exc.filename}: {reason}"
    return reason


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
