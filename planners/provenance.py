"""Where a number came from: the one ``git_commit``, ``package_versions`` and ``machine`` of uavbench.

Every model file, record manifest, ``uavbench check`` baseline and speed benchmark states these beside its
numbers; each is computed once per process (:func:`machine_load` adds the load average of the moment). It
lives in ``planners/``, the lowest layer that states them (a model file's versions), so that ``bench`` reuses it.
"""

from __future__ import annotations

import functools
import os
import platform
import socket
import subprocess
from importlib import metadata
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
#: the packages whose versions a record states (a number may change with any of them)
PACKAGES = ("uavbench", "numpy", "torch", "stable-baselines3", "sb3-contrib", "gymnasium", "pymoo", "deap", "ray")


@functools.cache
def git_commit() -> dict[str, Any]:
    """The repository's commit and whether tracked files differ from it (None, None outside a checkout)."""
    def git(*args: str) -> str:
        return subprocess.run(["git", *args], cwd=REPO, capture_output=True, text=True, timeout=10).stdout.strip()

    try:
        return {"commit": git("rev-parse", "HEAD") or None,
                "dirty": bool(git("status", "--porcelain", "--untracked-files=no"))}
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}


@functools.cache
def package_versions() -> dict[str, str | None]:
    """Python's version and each of :data:`PACKAGES`' (None: not installed)."""
    out: dict[str, str | None] = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


@functools.cache
def machine() -> dict[str, Any]:
    """CPU model, core count, Python and numpy versions, the platform and the host name: stated beside every
    timing and in every record's manifest."""
    import numpy as np

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(), "numpy": np.__version__,
            "platform": platform.platform(), "host": socket.gethostname()}


def machine_load() -> dict[str, Any]:
    """:func:`machine` and its load average now (benchmarks state it before and after: a shared machine is
    noisy)."""
    return {**machine(), "load_avg": load_avg()}


def load_avg() -> list[float] | None:
    """The 1, 5 and 15 minute load averages, rounded to 0.01 (None where the OS has none)."""
    if not hasattr(os, "getloadavg"):
        return None
    return [round(v, 2) for v in os.getloadavg()]
