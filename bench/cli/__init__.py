"""The ``uavbench`` command line (also ``python -m bench`` and ``python -m bench.cli``): one command table.

:data:`COMMANDS` names every command, as rl_zoo3's ``cli.py`` does: ``name -> ("module:function", help)``, read
from the table ``_TABLE`` below, one line per command. The parser is built as
``function(sub.add_parser(name, help=help))``: the function adds the command's options and
``set_defaults(func=cmd_...)``. Modules are imported when the parser is built; one that fails to import is an
error, never a command skipped in silence. Adding a command is one line in ``_TABLE``.

Bad input (a malformed map, an unknown planner, a wrong value) is reported as one line on stderr with
exit code 2, never as a traceback.
"""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Sequence

from bench.cli.common import (
    EXIT_USAGE,
    MAX_EPISODES,
    SEED_MAX,
    Parser,
    UsageError,
    add_task_args,
    add_unreachable_arg,
    build_planner,
    check_out,
    env_config,
    error,
    float_in,
    int_in,
    os_error_line,
    parse_json,
    parse_settings,
    resolve,
    sensing_arg,
    task_map,
)
from planners.atomic import dumps, finite

#: every command, in ``uavbench --help`` order, one line each: its name, the "module:function" that fills its
#: parser, and its help (columns apart by two spaces or more)
_TABLE = """
maps      bench.cli.maps:add_maps          list, show, validate or import maps
models    bench.cli.models:add_models      show or inspect model files, or rewrite old ones without pickled objects
planners  bench.cli.planners:add_planners  list the registered planners (with NAME: its settings)
evaluate  bench.cli.evaluate:add_evaluate  run a planner and print its metrics
render    bench.cli.evaluate:add_render    draw a rollout as a GIF animation or a PNG picture
bench     bench.speed:add_bench            speed benchmarks: env (simulator), rl (learners), plan (planners), cluster
recipes   bench.cli.train:add_recipes      list the training recipes (uavbench train --recipe NAME)
train     bench.cli.train:add_train        train an RL planner (progress bar, TensorBoard, checkpoints, --resume)
run       bench.run.cli:add_run            run an experiment (resumable: finished cells are skipped)
report    bench.report.cli:add_report      tables, figures and REPORT.md from an experiment's records
check     bench.check:add_check            run quick.toml and compare with a baseline (non-zero exit on regression)
optimum   bench.optimum:add_optimum        the exact minimum makespans of small tasks (results/optimum.json)
export    bench.report.bundle:add_export   an experiment's results in marl-eval's JSON layout, or one archive (bundle)
tune      bench.tune:add_tune              search a learner's hyper-parameters with Optuna (resumable)
studies   bench.studies.cli:add_studies    the paper's studies (Figs 5-20): list, run, figures, maps
genmap    bench.studies.cli:add_genmap     write a random connected map (same seed, same map)
"""


def _commands(table: str) -> dict[str, tuple[str, str]]:
    """The table's lines as ``name -> ("module:function", help)``."""
    rows = (re.split(r"\s{2,}", line.strip(), maxsplit=2) for line in table.strip().splitlines())
    return {name: (target, help_) for name, target, help_ in rows}


#: name -> ("module:function", help)
COMMANDS: dict[str, tuple[str, str]] = _commands(_TABLE)


def build_parser() -> argparse.ArgumentParser:
    """The ``uavbench`` parser: one subcommand per :data:`COMMANDS` entry."""
    p = Parser(prog="uavbench", description="Multi-UAV coverage: RL vs evolutionary planners")
    sub = p.add_subparsers(dest="command", required=True)
    for name, (target, help_) in COMMANDS.items():
        resolve(target)(sub.add_parser(name, help=help_))
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command; the exit code (2 for bad input, one line on stderr)."""
    from envs.maps import MapError

    parser = build_parser()
    try:
        args, extra = parser.parse_known_args(argv)
        if extra and getattr(args, "command", None) == "maps" and not any(e.startswith("-") for e in extra):
            args.maps += extra  # files after an option (``maps validate --unreachable ignore A B``)
        elif extra:
            parser.error(f"unrecognized arguments: {' '.join(extra)}")
    except SystemExit as exc:  # --help (0) or a refused option (2, its line already printed)
        return exc.code if isinstance(exc.code, int) else EXIT_USAGE
    try:
        return int(args.func(args) or 0)
    except (UsageError, MapError) as exc:
        return error(str(exc))
    except ValueError as exc:  # config validation (EnvConfig, planner settings)
        return error(str(exc))
    except OSError as exc:  # an output or input path the system refuses (a file as folder, a read-only disk)
        return error(os_error_line(exc))
    except KeyboardInterrupt:
        print("uavbench: interrupted", file=sys.stderr)
        return 130


__all__ = ["COMMANDS", "EXIT_USAGE", "MAX_EPISODES", "SEED_MAX", "Parser", "UsageError", "add_task_args",
           "add_unreachable_arg", "build_parser", "build_planner", "check_out", "dumps", "env_config", "error",
           "finite", "float_in", "int_in", "main", "os_error_line", "parse_json", "parse_settings", "resolve",
           "sensing_arg", "task_map"]
