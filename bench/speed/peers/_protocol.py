"""The loop every peer runner shares, run by the peer's own interpreter (it imports nothing of this repo).

One JSON object a line on stdin, one answer a line on stdout: ``{"cell": {...}, "seconds": s}`` is answered
``{"rate": agent-steps per second of CPU time}`` after the cell's stepper (built on its first request,
compiled and warmed up there, then kept) ran ``s`` seconds; ``{"quit": true}`` ends the process. The first
line written is ``{"versions": {...}}``. An error is answered ``{"error": "..."}`` in one line.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from typing import Any

#: a cell's stepper: one call advances every copy by one step; its agent-steps per call
Stepper = tuple[Callable[[], None], int]


def rate(step: Callable[[], None], n_agents: int, seconds: float) -> float:
    """Agent-steps per second of the process's CPU time (this repo's tables time their side with it too:
    ``bench.speed.loop``). The CPU time is the wall time on an idle core; on a shared one it leaves out the
    time other work held the core (the loop is single-threaded)."""
    for _ in range(10):  # warm up: compiled code's cache load, the allocator, branch predictors
        step()
    steps, t0 = 0, time.process_time()
    while True:
        step()
        steps += 1
        el = time.process_time() - t0
        if el >= seconds:
            return steps * n_agents / el


def serve(build: Callable[[dict[str, Any]], Stepper], versions: dict[str, str]) -> None:
    """Answer timing requests on stdin until ``quit`` (see the module docstring)."""
    cache: dict[str, Stepper] = {}
    print(json.dumps({"versions": versions}), flush=True)
    for line in sys.stdin:
        req = json.loads(line)
        if req.get("quit"):
            return
        try:
            key = json.dumps(req["cell"], sort_keys=True)
            if key not in cache:
                cache[key] = build(req["cell"])
            out: dict[str, Any] = {"rate": rate(*cache[key], float(req["seconds"]))}
        except Exception as e:  # noqa: BLE001 - the orchestrator prints it in one line
            out = {"error": f"{type(e).__name__}: {e}".splitlines()[0]}
        print(json.dumps(out), flush=True)
