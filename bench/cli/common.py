"""What every command shares: the one-line errors, typed option values, strict JSON, output checks, the task
options (``--map``, ``--uavs``, ...), ``--set`` and building the planner they name."""

from __future__ import annotations

import argparse
import errno
import importlib
import json
import math
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn

from envs.config import I_MAX_LIMIT, MAX_UAVS, EnvConfig
from envs.maps import STARTS_PREFIX, UNREACHABLE_RULES, with_unreachable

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


def resolve(target: str) -> Callable[..., Any]:
    """The function a ``"module:function"`` command-table entry names (imported now)."""
    module, func = target.split(":")
    return getattr(importlib.import_module(module), func)  # an ImportError propagates: never a silent skip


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
def env_config(args: argparse.Namespace) -> EnvConfig:
    """The task of the command's options (:func:`add_task_args`)."""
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
    """The map reference of ``--map`` under ``--n-starts`` (``starts:N:MAP``) and ``--unreachable``
    (``reachable:MAP`` for ignore)."""
    ref = args.map
    if getattr(args, "n_starts", None):
        ref = f"{STARTS_PREFIX}{args.n_starts}:{ref}"
    return with_unreachable(ref, getattr(args, "unreachable", None) or "error")


def _no_constant(name: str) -> Any:
    raise ValueError(f"non-finite number {name}")


def parse_json(text: str, what: str) -> Any:
    """Strict JSON from the command line (NaN / Infinity refused); a one-line ``UsageError`` otherwise."""
    try:
        return json.loads(text, parse_constant=_no_constant)
    except ValueError as exc:
        raise UsageError(f"{what}: not valid JSON ({exc})") from None


def parse_settings(pairs: Sequence[str] | None) -> dict[str, Any]:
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


def build_planner(args: argparse.Namespace):  # type: ignore[no-untyped-def]
    """The planner the options name, with its ``--set`` settings: a learner with its model loaded (``--model``
    or the shipped one), any other planner fitted with ``--budget``."""
    from planners import PLANNERS
    from planners.settings import defaults_of

    if args.planner not in PLANNERS:
        raise UsageError(f"unknown planner {args.planner!r} (known: {', '.join(PLANNERS)})")
    cls = PLANNERS[args.planner]
    cfg = env_config(args)
    params = parse_settings(getattr(args, "set", None))
    model = getattr(args, "model", None)
    if model and not cls.learns and "model" in defaults_of(cls.Settings):  # a policy file setting (onnx)
        if "model" in params:
            raise UsageError("--model and --set model= name the model twice")
        params["model"], model = model, None
    planner = cls(cfg, seed=args.seed, **params)
    if cls.learns:  # evaluate a trained model: the one given, or the one shipped under results/models/
        planner.load(model) if model else planner.load_default()  # type: ignore[attr-defined]
    elif model:
        raise UsageError(f"planner {args.planner!r} does not learn; --model does not apply")
    else:
        planner.fit(getattr(args, "budget", None))
    return planner


def add_task_args(p: argparse.ArgumentParser, planner: bool = True) -> None:
    """The task options (and ``--planner``, ``--model``, ``--set``) of evaluate, render and train."""
    if planner:
        p.add_argument("--planner", required=True, help="registered planner name (see `uavbench planners`)")
    p.add_argument("--map", default="E1", help="built-in map name (E1, E2, E3) or path to a map file")
    p.add_argument("--uavs", type=int_in(1, MAX_UAVS), default=3, help="number of UAVs (default 3)")
    p.add_argument("--actions", type=int, choices=(4, 5, 8), default=4, help="action set (default 4)")
    p.add_argument("--reward", choices=("T1", "T2", "T3", "shaped"), help="reward function (default shaped)")
    p.add_argument("--footprint", type=int_in(1, 64), nargs=2, metavar=("ROWS", "COLS"), help="camera footprint")
    p.add_argument("--i-max", type=int_in(1, I_MAX_LIMIT),
                   help="step limit of an episode (default from map size and UAVs)")
    p.add_argument("--seed", type=int_in(0, SEED_MAX), default=0, help="seed (same seed, same output)")
    p.add_argument("--sensing", type=sensing_arg, metavar="R|known",
                   help="known (default: the whole map is known) or a sensor radius R >= 1 (an unknown map)")
    add_unreachable_arg(p)
    p.add_argument("--n-starts", type=int_in(1, MAX_UAVS), metavar="N",
                   help="start cells of a Moving AI .map (N corner starts, default 8) or a generated map (N on the "
                        "first free cells): the map reference starts:N:MAP")
    if planner:
        p.add_argument("--model", help="trained model to load (learning planners; onnx: the .onnx policy)")
        p.add_argument("--set", action="append", metavar="KEY=VALUE", help="planner setting (repeatable)")

def error(msg: str) -> int:
    """Print ``msg`` as the one line ``uavbench: error: ...``; the usage exit code."""
    lines = msg.strip().splitlines() or [""]
    print(f"uavbench: error: {lines[0] if len(lines) == 1 else ' '.join(x.strip() for x in lines)}", file=sys.stderr)
    return EXIT_USAGE


def os_error_line(exc: OSError) -> str:
    """One line for an ``OSError``: the file, then the system's reason."""
    reason = exc.strerror or errno.errorcode.get(exc.errno or 0, "") or str(exc)
    if exc.filename is not None:
        return f"{exc.filename}: {reason}"
    return reason

