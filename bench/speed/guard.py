"""``uavbench check --speed F``: the speed ratios of a benchmark's JSON against a committed baseline.

A ratio is measured in one run on one machine, so it travels between machines where a raw agent-steps/s
figure would not: ours over the reference sketch (``bench env``: the simulator and the VecEnv bridge per
copies x UAVs; ``bench rl``: PPO's training throughput against ``sketch_ppo.py``), and the batched env over
the simulator (``bench env``'s batched table). A ratio that fell by more than the tolerance (default 30%:
shared machines are noisy) prints one warning line with both figures; the exit code stays 0 unless
``--strict``. A file measured without the reference sketch (CI has none) has no sketch ratio: the check
says so in one line and skips those. ``--write-baseline`` writes the baseline from the file instead.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Any, TextIO

from planners.atomic import dumps, write_text
from planners.provenance import git_commit, machine

DEFAULT_TOLERANCE = 0.3
#: (JSON field of an env row, what it compares) for the ratios of ``bench env``'s rows
ENV_RATIOS = (("ratio_sim", "simulator / sketch"), ("ratio_vecenv", "VecEnv / sketch"))


def speed_ratios(res: dict[str, Any]) -> tuple[dict[str, float], dict[str, float]]:
    """The ratios of a ``bench env`` or ``bench rl`` JSON, by name, as (against the sketch, among ours)."""
    sketch: dict[str, float] = {}
    ours: dict[str, float] = {}
    for row in res.get("rows", []):
        for key, what in ENV_RATIOS:
            if key in row:
                sketch[f"env {what} at {row['copies']} copies x {row['uavs']} UAVs"] = float(row[key])
    for row in res.get("batched", []):
        ours[f"env batched / simulator at {row['copies']} copies x {row['uavs']} UAVs, ego"] = \
            float(row["ratio_batched_sim"])
    thr = res.get("throughput") or {}
    if "ratio" in thr:
        sketch[f"rl ppo / sketch_ppo, {thr.get('threads')} thread(s)"] = float(thr["ratio"])
    return sketch, ours


def is_speed_result(res: Any) -> bool:
    """A ``bench env`` (rows) or ``bench rl`` (throughput) result."""
    return isinstance(res, dict) and ("rows" in res or "throughput" in res)


def compare_speed(run: dict[str, float], baseline: dict[str, float], tolerance: float) -> list[str]:
    """One warning line for every ratio of both that fell by more than ``tolerance`` (a fraction)."""
    warnings = []
    for name in sorted(set(run) & set(baseline)):
        now, then = run[name], baseline[name]
        if then > 0 and now < then * (1 - tolerance):
            warnings.append(f"speed warning: {name}: {now:.2f}x against the baseline's {then:.2f}x "
                            f"({100 * (now / then - 1):+.0f}%, more than the {100 * tolerance:.0f}% tolerance)")
    return warnings


def make_speed_baseline(path: Path, res: dict[str, Any], tolerance: float) -> dict[str, Any]:
    sketch, ours = speed_ratios(res)
    return {"kind": "uavbench speed baseline", "source": str(path), "tolerance": tolerance,
            "ratios": {**sketch, **ours}, "measured_on": res.get("machine"), "written_on": machine(),
            "git": git_commit(), "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}


def _load(path: Path, what: str) -> Any:
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"{path}: no such {what}") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: not a readable JSON {what} ({exc})") from None


def run_speed_check(result: str | Path, baseline: str | Path, tolerance: float | None = None, strict: bool = False,
                    write_baseline: bool = False, stream: TextIO | None = None) -> int:
    """Compare ``result``'s ratios with ``baseline`` (or write it from them); return the exit code."""
    stream = stream or sys.stdout
    result, baseline = Path(result), Path(baseline)
    res = _load(result, "benchmark result")
    if not is_speed_result(res):
        raise ValueError(f"{result}: not the JSON of `uavbench bench env` or `bench rl` (no rows, no throughput)")
    try:
        sketch, ours = speed_ratios(res)
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise ValueError(f"{result}: a row of the result is malformed ({type(exc).__name__}: {exc})") from None
    if write_baseline:
        if not sketch:
            raise ValueError(f"{result}: measured without the reference sketch; a baseline needs its ratios")
        base = make_speed_baseline(result, res, DEFAULT_TOLERANCE if tolerance is None else tolerance)
        write_text(baseline, dumps(base, indent=1, sort_keys=True) + "\n")
        print(f"uavbench check --speed: wrote {baseline}: {len(base['ratios'])} ratios from {result}", file=stream)
        return 0
    base = _load(baseline, "speed baseline")
    if not isinstance(base, dict) or not isinstance(base.get("ratios"), dict):
        raise ValueError(f"{baseline}: not a speed baseline (no ratios; write one with --write-baseline)")
    bad = [k for k, v in base["ratios"].items() if isinstance(v, bool) or not isinstance(v, (int, float))]
    if bad:
        raise ValueError(f"{baseline}: ratio {bad[0]!r} is not a number")
    tol = float(base.get("tolerance", DEFAULT_TOLERANCE)) if tolerance is None else tolerance
    ratios = base["ratios"]
    if not sketch:
        print(f"uavbench check --speed: skipped the ratios to the reference sketch: {result} was measured "
              "without it (no ../shared/reference/sketch_env.py, or --no-reference)", file=stream)
    run = {**sketch, **ours}
    warnings = compare_speed(run, ratios, tol)
    for w in warnings:
        print(w, file=stream)
    compared = len(set(run) & set(ratios))
    if compared and not warnings:
        print(f"uavbench check --speed: {compared} ratio{'s' * (compared != 1)} within {100 * tol:.0f}% of {baseline}",
              file=stream)
    return 1 if warnings and strict else 0
