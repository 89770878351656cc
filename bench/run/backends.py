"""Where groups run: one :class:`Backend` interface, one loop (:func:`drive`) over it.

- :class:`InProcess` (``--backend local --jobs 1``): each group in this process, in turn;
- :class:`ProcessPool` (``--backend local --jobs N``): ``N`` spawned worker processes, each limited to
  ``threads`` torch/BLAS threads, killed with the runner (Linux);
- :class:`RayCluster` (``--backend ray``): the same groups as Ray tasks of ``threads`` CPUs each, on a local
  Ray instance or the cluster at ``--address`` (``pip install uavbench[ray]``).

Either way the driver writes every file: a group goes out as a :class:`~bench.run.carry.Task` (its maps'
content, its cached model's bytes) and comes back as records and a trained model's bytes, which the backend
settles into the model cache before handing the records (or the group's exception) back to :func:`drive`.
:func:`drive` submits no more groups than the backend has slots, so every ``start`` line of the progress is
true. On Ray a task whose node dies is run again elsewhere (:data:`RAY_RETRIES`); only the driver writes, so
no record is lost or written twice.
"""

from __future__ import annotations

import socket
import time
import traceback
from collections.abc import Callable, Hashable, Iterable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any, TextIO

from bench.results.record import Record
from bench.run.carry import make_task, run_task, settle
from bench.run.groups import Group, worker_init
from bench.run.progress import Progress

#: how often Ray runs a group again after its worker or node died (not after the group's own exception)
RAY_RETRIES = 3

#: what the driver does with a finished group: (group, its records or None, seconds, one-line error or None)
Finished = Callable[[Group, "list[Record] | None", float, "str | None"], None]


class Backend:
    """Runs groups somewhere: ``slots`` at a time; a context manager around the run."""

    slots: int = 1

    def __enter__(self) -> Backend:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def submit(self, group: Group) -> Hashable:
        """Start ``group``; a handle to wait on."""
        raise NotImplementedError

    def wait(self, handles: list[Any]) -> Iterable[Any]:
        """Block until at least one of ``handles`` is done; those done."""
        raise NotImplementedError

    def result(self, handle: Any) -> list[Record]:
        """The records of a finished group (raises what the group raised)."""
        raise NotImplementedError

    def where(self, running: int) -> str:
        """Where the groups run, for the progress line ("" for this machine)."""
        return ""


class _Call:
    """A group to run in this process when its result is asked for."""

    def __init__(self, task: Any) -> None:
        self.task = task


class InProcess(Backend):
    """One group at a time, in this process (tracebacks of failures go to ``stream``)."""

    def __init__(self, models_dir: str, threads: int, stream: TextIO) -> None:
        self.models_dir, self.threads, self.stream = models_dir, threads, stream

    def submit(self, group: Group) -> _Call:
        return _Call(make_task(group, self.models_dir))

    def wait(self, handles: list[Any]) -> Iterable[Any]:
        return handles

    def result(self, handle: Any) -> list[Record]:
        try:
            return settle(run_task(handle.task, self.threads), self.models_dir)
        except Exception:
            traceback.print_exc(file=self.stream)
            raise


class ProcessPool(Backend):
    """``jobs`` spawned worker processes (a clean interpreter each: no forked torch thread pools)."""

    def __init__(self, models_dir: str, jobs: int, threads: int) -> None:
        self.models_dir, self.slots, self.threads = models_dir, jobs, threads
        self._pool: ProcessPoolExecutor | None = None

    def __enter__(self) -> ProcessPool:
        import multiprocessing as mp

        self._pool = ProcessPoolExecutor(max_workers=self.slots, mp_context=mp.get_context("spawn"),
                                         initializer=worker_init, initargs=(self.threads,))
        return self

    def __exit__(self, *exc: object) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True)

    def submit(self, group: Group) -> Future[Any]:
        assert self._pool is not None
        return self._pool.submit(run_task, make_task(group, self.models_dir), self.threads)

    def wait(self, handles: list[Any]) -> Iterable[Any]:
        return wait(handles, return_when=FIRST_COMPLETED)[0]

    def result(self, handle: Any) -> list[Record]:
        return settle(handle.result(), self.models_dir)


class RayCluster(Backend):
    """Ray tasks of ``threads`` CPUs; a local Ray instance of ``jobs x threads`` CPUs unless ``address``."""

    def __init__(self, models_dir: str, jobs: int, threads: int, address: str | None,
                 ray_init: dict[str, Any]) -> None:
        try:
            import ray
        except ImportError:
            raise ValueError("--backend ray needs Ray: pip install 'uavbench[ray]'") from None
        self.ray, self.models_dir, self.jobs, self.threads = ray, models_dir, jobs, threads
        self.address, self.ray_init = address, ray_init
        self.started_here = False
        self._seen_at, self._nodes, self._cpus = -1e9, 0, 0

    def __enter__(self) -> RayCluster:
        ray = self.ray
        self.started_here = not ray.is_initialized()
        if self.started_here:
            kw: dict[str, Any] = {"address": self.address, "include_dashboard": False, "log_to_driver": False,
                                  "configure_logging": False, **self.ray_init}
            if self.address is None:  # "local": a new instance, never a cluster a `ray start` left running here
                kw["address"] = "local"
                kw.setdefault("num_cpus", self.jobs * self.threads)
            else:
                kw["address"] = cluster_address(self.address)
            # workers import uavbench from their own environment (pip install -e . / uavbench[ray] there)
            try:
                ray.init(**kw)
            except (ConnectionError, TimeoutError) as exc:
                raise ValueError(f"--address {self.address}: {one_line(exc)}; {ATTACH_HINT}") from None
        try:
            self._remote = ray.remote(num_cpus=self.threads, max_retries=RAY_RETRIES)(run_task)
            self.slots = self.jobs
            self.where(0)
        except BaseException:
            self.__exit__()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        if self.started_here:
            self.ray.shutdown()

    def submit(self, group: Group) -> Any:
        return self._remote.remote(make_task(group, self.models_dir), self.threads)

    def wait(self, handles: list[Any]) -> Iterable[Any]:
        return self.ray.wait(handles, num_returns=1)[0]

    def result(self, handle: Any) -> list[Record]:
        return settle(self.ray.get(handle), self.models_dir)

    def where(self, running: int) -> str:
        """``ray: N nodes, U/C CPUs in use`` (the cluster asked at most every few seconds); on a cluster the
        slots follow the CPUs of the nodes alive, so a node that joins is used and one lost is not waited for."""
        now = time.monotonic()
        if now - self._seen_at > 5:
            alive = [n for n in self.ray.nodes() if n.get("Alive")]
            self._nodes = len(alive)
            self._cpus = int(sum(n.get("Resources", {}).get("CPU", 0) for n in alive))
            self._seen_at = now
            if self.address is not None:
                self.slots = max(1, self._cpus // self.threads)
        nodes = f"{self._nodes} node{'s' if self._nodes != 1 else ''}"
        return f"ray: {nodes}, {running * self.threads}/{self._cpus} CPUs in use"


#: how to attach to a cluster, said when none answers
ATTACH_HINT = ("start one with `ray start --head --port 6379` (and `ray start --address HEAD:6379` on every other "
               "node), then pass --address HEAD:6379 (or auto on one of its nodes); leave --address out for a Ray "
               "instance of this machine alone")


def cluster_address(address: str, timeout: float = 5.0) -> str:
    """The ``host:port`` of the cluster at ``address`` (``auto``: the one started on this machine), checked to
    answer within ``timeout`` seconds (Ray itself waits minutes for a GCS that is not there);
    ``ValueError`` (one line, with :data:`ATTACH_HINT`) when none does. A ``ray://`` client address is
    checked and returned as given."""
    target = address
    if address.startswith("ray://"):
        target = address[len("ray://"):]
    else:
        try:
            from ray._private.services import canonicalize_bootstrap_address_or_die

            target = canonicalize_bootstrap_address_or_die(address)
        except ImportError:  # another Ray's layout: probe what was given
            pass
        except (ConnectionError, ValueError) as exc:
            raise ValueError(f"--address {address}: no Ray cluster found ({one_line(exc)}); {ATTACH_HINT}") from None
    host, _, port = target.rpartition(":")
    if not host or not port.isdigit():
        raise ValueError(f"--address {address}: expected HOST:PORT (e.g. 10.0.0.1:6379), ray://HOST:PORT or auto")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout).close()
    except OSError as exc:
        raise ValueError(f"--address {address}: no Ray cluster answers at {target} "
                         f"({exc.strerror or type(exc).__name__}); {ATTACH_HINT}") from None
    return address if address.startswith("ray://") else target


def drive(backend: Backend, groups: list[Group], prog: Progress, finished: Finished) -> None:
    """Run every group on ``backend``, ``backend.slots`` at a time, calling ``finished`` as each ends (one
    failing group never stops the others)."""
    queue = list(groups)
    running: dict[Any, tuple[Group, float]] = {}
    with backend:
        while queue or running:
            while queue and len(running) < backend.slots:  # submit only what can start, so "start" is true
                g = queue.pop(0)
                prog.jobs, prog.where = backend.slots, backend.where(len(running) + 1)
                prog.start(g)
                running[backend.submit(g)] = (g, time.perf_counter())
            for handle in list(backend.wait(list(running))):
                g, t = running.pop(handle)
                prog.where = backend.where(len(running))
                try:
                    recs = backend.result(handle)
                except Exception as exc:  # noqa: BLE001 - one failing cell must not stop a 45-minute run
                    finished(g, None, time.perf_counter() - t, one_line(exc))
                    continue
                finished(g, recs, time.perf_counter() - t, None)


def one_line(exc: BaseException) -> str:
    """``Type: last line of the message``: what the progress and the summary say of a failed group."""
    msg = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {msg[-1] if msg else ''}"
