"""``uavbench models show|inspect|convert|export-onnx``: what a model file records, read without loading it, old
model files rewritten without pickled objects, and a model written as an ONNX policy.

``models show MODEL [--curve] [--json]`` prints the record: the JSON a model zip stores
(:func:`planners.rl.persistence.read_meta`; nothing is unpickled and no weights are read): the planner, the
task it was trained on, its settings, the agent-step counter, the training's wall time (the last point of its
learning curve), the package versions, and with ``--curve`` the learning curve itself (one row per point:
agent-steps, wall seconds, episodes, mean coverage and return). ``evaluate --json`` leaves the curve out;
this is where to read it.

``models export-onnx MODEL.zip --out policy.onnx`` writes an SB3 learner's actor (masking and biases included;
a recurrent one with its LSTM state as extra inputs and outputs) as ONNX with its task and acting settings in
the metadata, for ``--planner onnx --set model=policy.onnx`` (:mod:`planners.rl.onnx_export`, docs/policies.md).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from bench.cli.common import UsageError
from planners.atomic import dumps

#: the curve's columns, in the order printed (a model may lack some: older ones, other learners)
CURVE_COLUMNS = ("timesteps", "wall_s", "episodes", "coverage", "episode_return")
TASK_KEYS = ("map", "n_uavs", "actions", "view", "starts", "i_max", "footprint", "frontier", "ego_radius")


def model_record(path: str | Path, curve: bool = False) -> dict[str, Any]:
    """The model's record as one JSON-able dict: ``planner``, ``agent_steps``, ``seed``, ``task`` (the
    training task's main fields), ``reward``, ``settings``, ``wall_s`` (training wall time, from the curve),
    ``curve_points``, ``final`` (the curve's last coverage and return), ``versions``, and ``curve`` itself
    when asked."""
    from planners.rl import persistence

    meta = persistence.read_meta(path)
    cfg, c = meta["config"], meta.get("curve") or {}
    n = max((len(v) for v in c.values() if isinstance(v, list)), default=0)
    out: dict[str, Any] = {
        "file": str(path), "planner": meta["planner"], "agent_steps": meta["num_timesteps"],
        "seed": meta.get("seed"), "task": {k: cfg[k] for k in TASK_KEYS if k in cfg},
        "reward": cfg.get("reward"), "settings": meta["params"], "wall_s": _last(c.get("wall_s")),
        "curve_points": n,
        "final": {k: _last(c.get(k)) for k in ("coverage", "episode_return") if k in c},
        "versions": meta.get("versions", {}),
    }
    if curve:
        out["curve"] = {k: c[k] for k in CURVE_COLUMNS if isinstance(c.get(k), list)}
    return out


def _last(values: Any) -> Any:
    """The last non-null entry of a curve column (None when there is none)."""
    if not isinstance(values, list):
        return None
    return next((v for v in reversed(values) if v is not None), None)


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return "nan" if not math.isfinite(v) else f"{v:.4g}"
    return str(v)


def format_record(rec: dict[str, Any]) -> str:
    """The record as text: a few ``key: value`` lines, then the curve as a tab-separated table."""
    wall = rec["wall_s"]
    lines = [
        f"{rec['file']}",
        f"  planner      {rec['planner']}",
        f"  agent-steps  {rec['agent_steps']:,}",
        f"  wall time    {_hms(wall) if isinstance(wall, int | float) else '- (no curve)'}",
        f"  seed         {_fmt(rec['seed'])}",
        "  task         " + ", ".join(f"{k}={_fmt(v)}" for k, v in rec["task"].items()),
    ]
    reward = rec.get("reward")
    if isinstance(reward, dict):
        lines.append("  reward       " + ", ".join(f"{k}={_fmt(v)}" for k, v in reward.items()))
    lines.append("  settings     " + ", ".join(f"{k}={_fmt(v)}" for k, v in sorted(rec["settings"].items())))
    final = ", ".join(f"{k} {_fmt(v)}" for k, v in rec["final"].items())
    lines.append(f"  curve        {rec['curve_points']} points" + (f"; last: {final}" if final else ""))
    if rec["versions"]:
        lines.append("  versions     " + ", ".join(f"{k} {v}" for k, v in sorted(rec["versions"].items())))
    if "curve" in rec:
        cols = list(rec["curve"])
        lines.append("\t".join(cols))
        for i in range(rec["curve_points"]):
            lines.append("\t".join(_fmt(rec["curve"][k][i] if i < len(rec["curve"][k]) else None) for k in cols))
    return "\n".join(lines)


def _hms(seconds: float) -> str:
    s = int(round(seconds))
    return f"{seconds:.1f} s ({s // 3600}:{s // 60 % 60:02d}:{s % 60:02d})"


def add_models(mo: argparse.ArgumentParser) -> None:
    """The options of ``uavbench models``."""
    mo.add_argument("action", choices=("show", "inspect", "convert", "export-onnx"))
    mo.add_argument("files", nargs="+", metavar="FILE", help="model .zip files")
    mo.add_argument("--out", help="convert: write here instead of in place (one FILE); export-onnx: the .onnx file")
    mo.add_argument("--curve", action="store_true", help="show: print the training curve too")
    mo.add_argument("--json", action="store_true", help="show: print the record as JSON")
    mo.set_defaults(func=cmd_models)


def cmd_models(args: argparse.Namespace) -> int:
    """``models convert``: rewrite model zips pickle-free; ``models inspect``: what a model file holds;
    ``models show``: its record (settings, task, agent-steps, wall time) and, with ``--curve``, its curve."""
    from planners.rl import persistence

    if args.action == "export-onnx":
        return _export_onnx(args)
    if args.out and len(args.files) != 1:
        raise UsageError("models convert --out takes one FILE")
    if args.action != "convert" and args.out:
        raise UsageError(f"models {args.action}: --out applies to models convert and export-onnx only")
    if args.action != "show" and (args.curve or args.json):
        raise UsageError(f"models {args.action}: --{'curve' if args.curve else 'json'} applies to models show only")
    if args.action == "show":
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


def _export_onnx(args: argparse.Namespace) -> int:
    """``models export-onnx MODEL.zip --out policy.onnx``."""
    from bench.cli.common import check_out

    if len(args.files) != 1 or not args.out:
        raise UsageError("models export-onnx takes one FILE and --out FILE.onnx")
    if args.curve or args.json:
        raise UsageError(f"models export-onnx: --{'curve' if args.curve else 'json'} applies to models show only")
    out = check_out(args.out, "file")
    if out.suffix.lower() != ".onnx":
        raise UsageError(f"{out}: --out must end in .onnx")
    try:
        import onnx  # noqa: F401
        import onnxruntime  # noqa: F401
    except ImportError as exc:
        raise UsageError(f"models export-onnx needs the onnx extra (pip install -e '.[onnx]'): {exc}") from None
    from planners.rl.onnx_export import export_onnx

    done = export_onnx(args.files[0], out)
    print(f"wrote {done['out']}: planner {done['planner']}, {done['form']} form, inputs {', '.join(done['inputs'])}, "
          f"outputs {', '.join(done['outputs'])}, {done['bytes']:,} bytes; largest logit difference from the torch "
          f"actor {done['max_logit_diff']:.2g}")
    return 0
