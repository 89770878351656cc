"""A Ray cluster of several nodes on this machine, each node a ``ray start --block`` of its own in a folder of
its own (what a user runs on each machine of a cluster): for ``uavbench bench cluster`` and the tests.

Every process it starts lives in a session of its own, killed on :meth:`LocalCluster.close`; its Ray files go
under a private ``RAY_TMPDIR``, so no other Ray user of the machine finds this cluster (``auto``) or it theirs.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

RAY = Path(sys.executable).with_name("ray")


def free_port() -> int:
    """A TCP port of 127.0.0.1 free now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _children(pid: int) -> list[int]:
    """Every descendant of ``pid`` (from /proc: Linux)."""
    parents: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            parents.setdefault(ppid, []).append(int(d.name))
    out, todo = [], [pid]
    while todo:
        for c in parents.get(todo.pop(), []):
            out.append(c)
            todo.append(c)
    return out


def _name(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/comm").read_text().strip()
    except OSError:
        return ""


class LocalCluster:
    """A head and worker nodes, each ``ray start --block`` with ``cpus`` CPUs in its own working folder."""

    def __init__(self, root: Path, cpus: int = 1) -> None:
        self.root = root
        self.tmp = tempfile.mkdtemp(prefix="uvbray-", dir="/tmp")  # short: Ray's socket paths must fit 107 bytes
        self.env = {**os.environ, "RAY_TMPDIR": self.tmp, "RAY_USAGE_STATS_ENABLED": "0"}
        self.nodes: list[subprocess.Popen[bytes]] = []
        self._logs: list[Any] = []
        self.address = f"127.0.0.1:{free_port()}"
        self.cpus = cpus

    def __enter__(self) -> LocalCluster:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def start(self, name: str, head: bool = False, timeout: float = 90) -> subprocess.Popen[bytes]:
        """Start a node in ``root/name`` and wait until the cluster counts it."""
        cwd = self.root / name
        cwd.mkdir(parents=True, exist_ok=True)
        # every node on 127.0.0.1: the address the driver reaches them by, with or without a network
        where = (["--head", "--port", self.address.rsplit(":", 1)[1], "--include-dashboard=false"] if head
                 else ["--address", self.address])
        where += ["--node-ip-address", "127.0.0.1"]
        cmd = [str(RAY), "start", *where, "--num-cpus", str(self.cpus), "--object-store-memory", str(80 << 20),
               "--disable-usage-stats", "--block"]
        log = open(cwd / "ray-start.log", "wb")
        self._logs.append(log)
        proc = subprocess.Popen(cmd, cwd=cwd, env=self.env, stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)
        self.nodes.append(proc)
        self._wait_for(len(self.nodes), proc, name, timeout)
        return proc

    def _wait_for(self, n: int, proc: subprocess.Popen[bytes], name: str, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        probe = ("import ray,sys; ray.init(address=sys.argv[1], log_to_driver=False, configure_logging=False); "
                 "print(sum(1 for x in ray.nodes() if x['Alive']))")
        while time.monotonic() < deadline:
            if proc.poll() is not None:
                raise RuntimeError(f"ray start exited with {proc.returncode}")
            if b"Ray runtime started" in (self.root / name / "ray-start.log").read_bytes():
                res = subprocess.run([sys.executable, "-c", probe, self.address], env=self.env, capture_output=True,
                                     text=True, timeout=60)
                if res.returncode == 0 and res.stdout.strip().splitlines()[-1:] == [str(n)]:
                    return
            time.sleep(0.5)
        raise RuntimeError(f"the cluster did not count {n} nodes within {timeout} s")

    def raylet(self, proc: subprocess.Popen[bytes]) -> int:
        """The pid of the raylet of the node ``proc`` started."""
        return next(c for c in _children(proc.pid) if _name(c) == "raylet")

    def close(self) -> None:
        """Kill every process of every node (worker nodes first), then remove the Ray files."""
        for proc in reversed(self.nodes):
            pids = [proc.pid, *_children(proc.pid)]
            for sig in (signal.SIGTERM, signal.SIGKILL):
                for pid in pids:
                    try:
                        os.kill(pid, sig)
                    except ProcessLookupError:
                        pass
                try:  # the node's session: what Ray re-parented too
                    os.killpg(proc.pid, sig)
                except ProcessLookupError:
                    pass
                if sig == signal.SIGTERM:
                    try:
                        proc.wait(timeout=5)
                    except subprocess.TimeoutExpired:
                        pass
                    time.sleep(0.5)
            proc.wait(timeout=10)
        for log in self._logs:
            log.close()
        shutil.rmtree(self.tmp, ignore_errors=True)
