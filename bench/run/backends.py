"""Where groups run: one :class:`Backend` interface, one loop (:func:`drive`) over it.

- :class:`InProcess` (``--backend local --jobs 1``): each group in this process, in turn;
- :class:`ProcessPool` (``--backend local --jobs N``): ``N`` spawned worker processes, each limited to
  ``threads`` torch/BLAS threads, killed with the runner (Linux);
- :class:`RayCluster` (``--backend ray``): the same groups as Ray tasks of ``threads`` CPUs each, on a local
  Ray instance or the cluster at ``--address`` (``pip install uavbench[ray]``).

Either way the driver writes the records: a backend only hands each group's records (or its exception)
back to :func:`drive`, which submits no more groups than the backend has slots, so every ``start`` line
of the progress is true.
"""

from __future__ import annotations

import time
import traceback
from collections.abc import Callable, Hashable, Iterable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any, TextIO

from bench.results.record import Record
from bench.run.groups import Group, run_group, worker_init
from bench.run.progress import Progress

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


class _Call:
    """A group to run in this process when its result is asked for."""

    def __init__(self, group: Group) -> None:
        self.group = group


class InProcess(Backend):
    """One group at a time, in this process (tracebacks of failures go to ``stream``)."""

    def __init__(self, models_dir: str, threads: int, stream: TextIO) -> None:
        self.models_dir, self.threads, self.stream = models_dir, threads, stream

    def submit(self, group: Group) -> _Call:
        return _Call(group)

    def wait(self, handles: list[Any]) -> Iterable[Any]:
        return handles

    def result(self, handle: Any) -> list[Record]:
        try:
            return run_group(handle.group, self.models_dir, self.threads)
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

    def submit(self, group: Group) -> Future[list[Record]]:
        assert self._pool is not None
        return self._pool.submit(run_group, group, self.models_dir, self.threads)

    def wait(self, handles: list[Any]) -> Iterable[Any]:
        return wait(handles, return_when=FIRST_COMPLETED)[0]

    def result(self, handle: Any) -> list[Record]:
        return list(handle.result())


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

    def __enter__(self) -> RayCluster:
        ray = self.ray
        self.started_here = not ray.is_initialized()
        if self.started_here:
            kw: dict[str, Any] = {"address": self.address, "include_dashboard": False, "log_to_driver": False,
                                  "configure_logging": False, **self.ray_init}
            if self.address is None:
                kw.setdefault("num_cpus", self.jobs * self.threads)
            # workers import uavbench from their own environment (pip install -e . / uavbench[ray] there)
            ray.init(**kw)
        try:
            self._remote = ray.remote(num_cpus=self.threads)(run_group)
            self.slots = (self.jobs if self.address is None else
                          max(self.jobs, int(ray.cluster_resources().get("CPU", self.jobs)) // self.threads))
        except BaseException:
            self.__exit__()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        if self.started_here:
            self.ray.shutdown()

    def submit(self, group: Group) -> Any:
        return self._remote.remote(group, self.models_dir, self.threads)

    def wait(self, handles: list[Any]) -> Iterable[Any]:
        return self.ray.wait(handles, num_returns=1)[0]

    def result(self, handle: Any) -> list[Record]:
        return list(self.ray.get(handle))


def drive(backend: Backend, groups: list[Group], prog: Progress, finished: Finished) -> None:
    """Run every group on ``backend``, ``backend.slots`` at a time, calling ``finished`` as each ends (one
    failing group never stops the others)."""
    queue = list(groups)
    running: dict[Any, tuple[Group, float]] = {}
    with backend:
        while queue or running:
            while queue and len(running) < backend.slots:  # submit only what can start, so "start" is true
                g = queue.pop(0)
                prog.start(g)
                running[backend.submit(g)] = (g, time.perf_counter())
            for handle in list(backend.wait(list(running))):
                g, t = running.pop(handle)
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
