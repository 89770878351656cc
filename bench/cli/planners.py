"""``uavbench planners [NAME]``: the registered planners; with a NAME, its settings (type, default, range, doc)."""

from __future__ import annotations

import argparse
import json
import sys
import textwrap

from bench.cli.common import UsageError


def add_planners(pl: argparse.ArgumentParser) -> None:
    """The options of ``uavbench planners``."""
    pl.add_argument("name", nargs="?", metavar="NAME",
                    help="a planner: print its settings (type, default, range, doc) and its tune search space")
    pl.set_defaults(func=cmd_planners)


def cmd_planners(args: argparse.Namespace) -> int:
    from planners import PLANNERS

    if args.name is not None:
        if args.name not in PLANNERS:
            raise UsageError(f"unknown planner {args.name!r} (known: {', '.join(PLANNERS)})")
        print(settings_text(args.name))
        return 0
    from planners.plugins import PluginError

    declared = PLANNERS.plugins()
    for why in PLANNERS.plugin_problems():  # a plug-in left out never hides the built-ins: a warning, then the list
        print(f"uavbench: warning: {why}", file=sys.stderr)
    for name in PLANNERS:
        try:
            cls = PLANNERS[name]
        except PluginError as exc:
            print(f"uavbench: warning: {exc}", file=sys.stderr)
            continue
        flags = [f for f in ("learns", "recurrent", "offline") if getattr(cls, f)]
        if "radius" in cls.sensing_modes:
            flags.append("unknown-maps")
        if name in declared:
            flags.append(f"plug-in:{declared[name].dist}")
        print(f"{name}\t{cls.label}\t{','.join(flags) or '-'}")
    return 0


def settings_text(name: str) -> str:
    """A planner's settings as text: one line per setting (``name  type = default  range``), its doc below;
    then the ``uavbench tune`` search space, if it has one."""
    from planners import PLANNERS
    from planners.settings import describe, search_space

    cls = PLANNERS[name]
    infos = describe(cls)
    lines = [f"{name}: {cls.label} ({len(infos)} settings; --set KEY=VALUE, experiment files: settings = {{...}})"]
    for s in infos:
        rng = s.range.text() if s.range is not None else ""
        lines.append(f"  {s.name}: {s.type} = {json.dumps(s.default)}" + (f"  ({rng})" if rng else ""))
        if s.doc:
            lines += textwrap.wrap(s.doc, 110, initial_indent="      ", subsequent_indent="      ")
    space = search_space(cls)
    if space:
        lines += textwrap.wrap("tune search space (uavbench tune): " + ", ".join(
            f"{k} {_space_text(v)}" for k, v in space.items()), 116, subsequent_indent="  ")
    return "\n".join(lines)


def _space_text(spec: tuple[object, ...]) -> str:
    if spec[0] == "cat":
        return "in " + "/".join(str(v) for v in spec[1])  # type: ignore[attr-defined]
    log = " (log)" if len(spec) > 3 and spec[3] else ""
    return f"{spec[1]:g}..{spec[2]:g}{log}"  # type: ignore[str-format]
