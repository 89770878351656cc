"""Where a number came from: the one ``git_commit``, ``package_versions`` and ``machine`` of uavbench.

Every record's manifest, ``uavbench check`` baselines and the speed benchmarks state these beside their
timings; each is computed once per process.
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

REPO = Path(__file__).resolve().parents[2]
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


def machine_description() -> dict[str, Any]:
    """CPU model, core count, Python and numpy versions and the platform: stated beside every timing."""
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
            "platform": platform.platform()}


@functools.cache
def machine() -> dict[str, Any]:
    """:func:`machine_description` plus the host name: what a record's manifest states."""
    m = machine_description()
    m["host"] = socket.gethostname()
    return m


def load_avg() -> list[float] | None:
    """The 1, 5 and 15 minute load averages, rounded to 0.01 (None where the OS has none)."""
    if not hasattr(os, "getloadavg"):
        return None
    return [round(v, 2) for v in os.getloadavg()]
