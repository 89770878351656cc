"""``uavbench models show MODEL [--curve] [--json]``: what a model file records, read without loading it.

The record is the JSON a model zip stores (:func:`planners.rl.persistence.read_meta`; nothing is unpickled
and no weights are read): the planner, the task it was trained on, its settings, the agent-step counter,
the training's wall time (the last point of its learning curve), the package versions, and with ``--curve``
the learning curve itself (one row per point: agent-steps, wall seconds, episodes, mean coverage and
return). ``evaluate --json`` leaves the curve out (issue 15); this is where to read it.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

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
