"""``uavbench maps``: list, show, validate or import maps."""

from __future__ import annotations

import argparse
import sys

from bench.cli.common import EXIT_USAGE, UsageError, check_out, error, int_in
from envs.config import MAX_UAVS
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
)


def add_maps(m: argparse.ArgumentParser) -> None:
    """The options of ``uavbench maps``."""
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
    m.add_argument("--n-starts", type=int_in(1, MAX_UAVS), help=f"import: start cells to place (default {N_STARTS})")
    m.add_argument("--out", help="import: write the text map here (default: print it)")
    m.set_defaults(func=cmd_maps)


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
            error(str(exc))  # every bad file gets its line; the exit code says whether any was bad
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
    from planners.atomic import write_text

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
