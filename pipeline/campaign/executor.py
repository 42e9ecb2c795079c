"""Where a campaign's runs execute: in this process, on a local process pool, or as Ray tasks.

:func:`execute_run` is the unit of work — one :class:`~pipeline.campaign.spec.RunSpec` in, one table row out —
and never raises: a run that fails becomes a row with its message. Every executor maps it over runs and
yields ``(run, row)`` as runs finish; a worker that dies (segfault, out of memory, a killed node) yields a
``crashed`` row, which is reported but not recorded, so restarting the campaign retries it.

Process pool: ``forkserver`` workers on POSIX (``spawn`` elsewhere), never ``fork``: forking a parent that has
started threads (numba's threading layer, tqdm's monitor, Ray's client threads) can deadlock the child.
Each worker loads the compiled numba kernels from numba's on-disk cache once and then runs many runs.

Ray: the same function as a Ray task (``ray.init(address=...)``; without an address a private local instance
with a small object store and no dashboard, shut down afterwards). It cannot be bound to 127.0.0.1: Ray 2.61
maps ``_node_ip_address="127.0.0.1"`` to the machine's reachable address (``resolve_ip_for_localhost``) and
its GCS, raylet and worker gRPC servers listen on all interfaces whatever the node address (checked with
``ss -ltnp``); the dashboard, the only HTTP service, is not started. A remote cluster's
nodes need this package installed (``pip install washout-workbench``) the way any Ray job needs its code.
Runs are deterministic, so every executor gives the same rows (wall times apart).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from pipeline.campaign.spec import RunSpec
from pipeline.campaign.table import failure_row, row_from_result
from pipeline.errors import InputError

Row = dict[str, Any]

RAY_OBJECT_STORE_BYTES = 100 * 1024**2
"""Object store of a private local Ray instance: rows are small, and the shared machine's memory is not ours."""


def execute_run(run: RunSpec) -> Row:
    """Run one parameter set through the pipeline and return its row (a failure row if it raised)."""
    from pipeline.errors import WorkbenchError
    from pipeline.files.params import params_from_dict
    from pipeline.runner import StagedPipeline

    start, cpu = time.perf_counter(), time.process_time()
    try:
        params = params_from_dict(run.params)
        result = StagedPipeline(retain=False).run(params)
        row = row_from_result(run, result, time.perf_counter() - start)
    except WorkbenchError as exc:
        row = failure_row(run, str(exc), time.perf_counter() - start)
    except Exception as exc:  # a bug or a numerical failure in one run must not end the campaign
        row = failure_row(run, f"{type(exc).__name__}: {exc}", time.perf_counter() - start)
    row["cpu_time_s"] = time.process_time() - cpu  # of this worker process: what a busy machine does not inflate
    return row


def _crashed(run: RunSpec, why: str) -> Row:
    return failure_row(run, f"worker died while this run was in flight ({why}); not recorded: restart the "
                            "campaign to retry it", 0.0, status="crashed")


class InlineExecutor:
    """Runs one after another in this process (tests, debugging, the GUI's smallest tunes)."""

    workers = 1

    def map(self, runs: Iterable[RunSpec]) -> Iterator[tuple[RunSpec, Row]]:
        for run in runs:
            yield run, execute_run(run)

    def close(self) -> None:
        pass


def pool_context() -> multiprocessing.context.BaseContext:
    """``forkserver`` where available (POSIX), else ``spawn``; never ``fork`` (see the module docstring)."""
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")


def _warm_worker(parent: int | None = None) -> None:
    """Worker initialiser: die with the campaign's process (``parent``), then import the pipeline once, so the first
    run's time is not an import."""
    if parent is not None:
        die_with(parent)
    import pipeline.runner  # noqa: F401


PARENT_POLL_S = 0.5


def die_with(parent: int) -> None:
    """End this process when process ``parent`` ends (issue 21, L5: after ``kill -9`` of a sweep its forkserver
    workers, ~340 MB each, lived on).  A pool worker's own parent is the forkserver, not the campaign's process,
    so two mechanisms: Linux's ``prctl(PR_SET_PDEATHSIG, SIGKILL)`` (the kernel kills this process when its
    parent thread exits), and a daemon thread that polls ``parent`` every 0.5 s and exits when it is gone."""
    import ctypes
    import signal
    import sys
    import threading
    import time

    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            pr_set_pdeathsig = 1  # <linux/prctl.h>
            ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, int(signal.SIGKILL), 0, 0, 0)

    def watch() -> None:
        while True:
            time.sleep(PARENT_POLL_S)
            try:
                os.kill(parent, 0)
            except ProcessLookupError:
                os._exit(1)
            except PermissionError:  # the pid was reused by another user's process: ours is gone
                os._exit(1)

    threading.Thread(target=watch, name="die-with-parent", daemon=True).start()


SINGLE_THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")
"""Thread-pool sizes of the numerical libraries, set to 1 in pool workers (as Ray does for a 1-CPU task): one
run per core, with no BLAS threads competing for the same cores."""


@contextlib.contextmanager
def _single_threaded_children() -> Iterator[None]:
    """Child processes started inside this block see ``SINGLE_THREAD_ENV`` = 1 (unless the user set them)."""
    added = [name for name in SINGLE_THREAD_ENV if name not in os.environ]
    os.environ.update(dict.fromkeys(added, "1"))
    try:
        yield
    finally:
        for name in added:
            os.environ.pop(name, None)


class PoolExecutor:
    """A local process pool of ``workers`` processes, at most ``in_flight`` (default 2 × workers) runs in flight."""

    def __init__(self, workers: int, in_flight: int | None = None) -> None:
        self.workers = max(1, int(workers))
        self.in_flight = in_flight or 2 * self.workers
        self._pool = self._start()

    def _start(self) -> Any:
        """A new pool whose workers are all started (inside the single-thread environment) and imported."""
        from concurrent.futures import ProcessPoolExecutor

        with _single_threaded_children():
            pool = ProcessPoolExecutor(self.workers, mp_context=pool_context(), initializer=_warm_worker,
                                       initargs=(os.getpid(),))
            for future in [pool.submit(_warm_worker) for _ in range(self.workers)]:
                future.result()
        return pool

    def map(self, runs: Iterable[RunSpec]) -> Iterator[tuple[RunSpec, Row]]:
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool

        pending = iter(runs)
        in_flight: dict[Any, RunSpec] = {}
        held: list[RunSpec] = []  # runs a broken pool refused at submit: they run on the fresh pool
        window = self.in_flight

        def fill() -> None:
            while len(in_flight) < window:
                run = held.pop(0) if held else next(pending, None)
                if run is None:
                    return
                try:
                    in_flight[self._pool.submit(execute_run, run)] = run
                except BrokenProcessPool:  # a worker died since the last wait: the runs in flight will say so
                    held.insert(0, run)
                    if in_flight:
                        return
                    self._restart()

        fill()
        while in_flight:
            done, _ = wait(in_flight, return_when=FIRST_COMPLETED)
            broken = False
            for future in done:
                run = in_flight.pop(future)
                try:
                    yield run, future.result()
                except BrokenProcessPool as exc:
                    broken = True
                    yield run, _crashed(run, str(exc) or "process pool broken")
            if broken:  # every other run in flight died with the pool: report them, start a fresh pool
                for run in list(in_flight.values()):
                    yield run, _crashed(run, "process pool broken")
                in_flight.clear()
                self._restart()
            fill()

    def _restart(self) -> None:
        """Drop a broken pool and start a fresh one."""
        self._pool.shutdown(wait=False, cancel_futures=True)
        self._pool = self._start()

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


class RayExecutor:
    """The runs as Ray tasks on the cluster at ``address``, or on a private local instance when it is None."""

    def __init__(self, address: str | None, workers: int, in_flight: int | None = None) -> None:
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # no usage-report prompt or upload
        import logging

        try:
            import ray
        except ImportError:
            raise InputError("--ray: Ray is not installed; pip install 'washout-workbench[ray]' (or ray)") from None
        self._ray = ray
        self._owns = not ray.is_initialized()
        if self._owns:
            if address:
                ray.init(address=address, logging_level=logging.WARNING, log_to_driver=True)
            else:
                # local workers inherit this process's environment (PYTHONPATH included): no runtime_env,
                # which would cost seconds of start-up for nothing
                ray.init(num_cpus=max(1, int(workers)), include_dashboard=False,
                         object_store_memory=RAY_OBJECT_STORE_BYTES, logging_level=logging.WARNING)
        self.workers = max(1, int(ray.cluster_resources().get("CPU", workers)))
        self.in_flight = in_flight or 2 * self.workers
        self._task = ray.remote(num_cpus=1, max_retries=1)(execute_run)

    def map(self, runs: Iterable[RunSpec]) -> Iterator[tuple[RunSpec, Row]]:
        ray = self._ray
        pending = deque(runs)
        in_flight: dict[Any, RunSpec] = {}
        window = self.in_flight
        while pending or in_flight:
            while pending and len(in_flight) < window:
                run = pending.popleft()
                in_flight[self._task.remote(run)] = run
            done, _ = ray.wait(list(in_flight), num_returns=1)
            for ref in done:
                run = in_flight.pop(ref)
                try:
                    yield run, ray.get(ref)
                except ray.exceptions.RayError as exc:
                    yield run, _crashed(run, type(exc).__name__)

    def close(self) -> None:
        if self._owns:
            self._ray.shutdown()


Executor = InlineExecutor | PoolExecutor | RayExecutor


def make_executor(workers: int = 1, ray: bool = False, address: str | None = None) -> Executor:
    """``ray``: Ray tasks (at ``address`` or local); else a process pool of ``workers``, or inline when 0."""
    if ray:
        return RayExecutor(address, workers)
    if workers <= 0:
        return InlineExecutor()
    return PoolExecutor(workers)


@contextlib.contextmanager
def executor(workers: int = 1, ray: bool = False, address: str | None = None) -> Iterator[Executor]:
    """:func:`make_executor` as a context manager that always closes it."""
    chosen = make_executor(workers, ray, address)
    try:
        yield chosen
    finally:
        chosen.close()


ProgressCallback = Callable[[Row, int, int], None]
"""on_row(row, finished so far, total)."""
