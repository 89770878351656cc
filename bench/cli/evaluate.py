"""``uavbench evaluate`` (a planner's metrics) and ``uavbench render`` (a rollout as a GIF or PNG)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from bench.cli.common import MAX_EPISODES, UsageError, add_task_args, build_planner, check_out, int_in
from planners.atomic import dumps


def add_evaluate(e: argparse.ArgumentParser) -> None:
    """The options of ``uavbench evaluate``."""
    add_task_args(e)
    e.add_argument("--episodes", type=int, default=10, help="episodes (default 10)")
    e.add_argument("--json", action="store_true", help="print one JSON object")
    e.set_defaults(func=cmd_evaluate)


def add_render(r: argparse.ArgumentParser) -> None:
    """The options of ``uavbench render``."""
    add_task_args(r)
    r.add_argument("--out", required=True, help="FILE.gif or FILE.png")
    r.add_argument("--cell", type=int_in(2, 256), default=32, help="pixels per cell")
    r.set_defaults(func=cmd_render)


def cmd_evaluate(args: argparse.Namespace) -> int:
    from bench.evaluate import evaluate

    if args.episodes > MAX_EPISODES:
        raise UsageError(f"--episodes must be <= {MAX_EPISODES:,}, got {args.episodes:,}")
    planner = build_planner(args)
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
    planner = build_planner(args)
    tr = render_rollout(planner, out, seed=args.seed, cell=args.cell)
    print(f"wrote {out} ({len(tr.positions) - 1} steps)")
    return 0

