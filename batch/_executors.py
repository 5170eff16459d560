"""Where per-run work runs: in-process, a local process pool, or a Dask cluster.

Executors only compute: ``map_unordered(fn, tasks)`` yields ``(index, result)`` as tasks
finish, and the caller (the runner, the one writer of the campaign HDF5) stores each
result.  ``fn`` must be a module-level function and tasks and results picklable.
A task that raises yields the exception object as its result, so one failing run
never stops the others.
"""

from __future__ import annotations

import contextlib
import os
import uuid
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

from metro.core import interrupts_deferred

from ._exceptions import BatchError

EXECUTORS: tuple[str, ...] = ("local", "dask")
# Imported once by the fork server (what a worker's first task would import anyway).
_PRELOAD: tuple[str, ...] = ("numpy", "pandas", "scipy.optimize", "metro.kinematics", "metro.metrology",
                             "metro.batch._steps")


def default_jobs() -> int:
    """Return the number of CPU cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


# Thread counts of the BLAS/OpenMP libraries in pool workers: N single-threaded workers
# instead of N workers each starting as many threads as there are cores.
_WORKER_THREAD_ENV: dict[str, str] = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
                                      "MKL_NUM_THREADS": "1"}


@contextlib.contextmanager
def _worker_environment() -> Iterator[None]:
    """Set the worker thread limits while the pool (and its fork server) starts."""
    saved = {key: os.environ.get(key) for key in _WORKER_THREAD_ENV}
    os.environ.update(_WORKER_THREAD_ENV)
    try:
        yield
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def _guarded(fn: Callable[[Any], Any], task: Any) -> Any:
    try:
        return fn(task)
    except Exception as exc:  # noqa: BLE001 - returned to the parent, which reports it
        return exc


@dataclass(frozen=True)
class LocalExecutor:
    """Run tasks in this process (``jobs == 1``) or a local process pool.

    The pool starts its workers from a fork server, which imports the calling
    script's main module: a script that runs a campaign with ``jobs > 1`` needs the
    usual ``if __name__ == "__main__":`` guard (the ``metro`` command has it).

    Parameters
    ----------
    jobs : int
        Worker processes; 1 runs the tasks in-process, one after the other.
    """

    jobs: int = 1

    @property
    def description(self) -> str:
        """Human-readable description for progress output."""
        return "in-process" if self.jobs == 1 else f"local pool, {self.jobs} processes"

    def map_unordered(self, fn: Callable[[Any], Any],
                      tasks: Sequence[Any]) -> Iterator[tuple[int, Any]]:
        """Yield ``(index, result or exception)`` for each task as it completes."""
        if self.jobs <= 1 or len(tasks) <= 1:
            for index, task in enumerate(tasks):
                yield index, _guarded(fn, task)
            return
        import concurrent.futures
        import multiprocessing

        # forkserver: workers start clean (no copy of a parent that may hold torch
        # threads or an open HDF5 handle); the server imports the pipeline once, so each
        # worker is a cheap fork of it instead of a fresh interpreter.
        context = multiprocessing.get_context(os.environ.get("METRO_MP_CONTEXT", "forkserver"))
        if context.get_start_method() == "forkserver":
            context.set_forkserver_preload(list(_PRELOAD))
        workers = min(self.jobs, len(tasks))
        # workers ignore Ctrl-C (the terminal sends it to the whole process group): the parent
        # alone handles it, cancels the tasks not yet started and lets the running ones end
        with concurrent.futures.ProcessPoolExecutor(max_workers=workers, mp_context=context,
                                                    initializer=_ignore_interrupts) as pool:
            try:
                # The workers start while submitting. A Ctrl-C then is held back until every
                # worker is started and known to the pool (one cut off half-way would print a
                # traceback of its own once the pool is gone), and the processes start with
                # SIGINT blocked (the fork server, while it imports, included).
                with _worker_environment(), interrupts_deferred(), _sigint_blocked():
                    futures = {pool.submit(_guarded, fn, task): i for i, task in enumerate(tasks)}
                for future in concurrent.futures.as_completed(futures):
                    try:
                        result = future.result()
                    except Exception as exc:  # noqa: BLE001 - a worker died (killed, OOM)
                        result = BatchError(f"worker process failed ({type(exc).__name__}: {exc})")
                    yield futures[future], result
            except BaseException:  # interrupted (or the caller stopped early): no new task starts
                pool.shutdown(wait=True, cancel_futures=True)
                raise


@dataclass(frozen=True)
class DaskExecutor:
    """Run tasks on an existing Dask distributed cluster.

    Parameters
    ----------
    scheduler : str
        Scheduler address (``tcp://host:8786``), or a ``distributed.Client`` /
        ``LocalCluster`` object's address.
    connect_timeout_s : float
        How long to wait for the scheduler before giving up.
    """

    scheduler: str
    connect_timeout_s: float = 10.0

    @property
    def description(self) -> str:
        """Human-readable description for progress output."""
        return f"dask cluster at {self.scheduler}"

    def map_unordered(self, fn: Callable[[Any], Any],
                      tasks: Sequence[Any]) -> Iterator[tuple[int, Any]]:
        """Yield ``(index, result or exception)`` for each task as it completes."""
        try:
            from distributed import Client, as_completed
        except ImportError:
            raise BatchError("executor dask needs the 'distributed' package "
                                "(pip install 'metro-toolkit[dask]')") from None
        try:
            client = Client(self.scheduler, timeout=f"{self.connect_timeout_s}s",
                            set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise BatchError(f"scheduler {self.scheduler}: cannot connect to the Dask "
                                f"scheduler ({exc})") from None
        try:
            futures = [client.submit(_guarded, fn, task, pure=False, key=f"metro-run-{i}-{uuid.uuid4().hex}")
                       for i, task in enumerate(tasks)]
            index = {future.key: i for i, future in enumerate(futures)}
            for future in as_completed(futures, loop=client.loop):
                try:
                    result = future.result()
                except Exception as exc:  # noqa: BLE001 - a worker was lost
                    result = BatchError(f"dask worker failed ({type(exc).__name__}: {exc})")
                yield index[future.key], result
        finally:
            client.close()


def make_executor(kind: str = "local", jobs: int | None = None,
                  scheduler: str | None = None) -> LocalExecutor | DaskExecutor:
    """Build an executor: local worker processes or a Dask cluster.

    Parameters
    ----------
    kind : str
        ``local`` or ``dask``.
    jobs : int or None
        Local worker processes; default: the number of cores.
    scheduler : str or None
        Dask scheduler address (required for ``dask``).

    Returns
    -------
    LocalExecutor or DaskExecutor
    """
    if kind == "local":
        if scheduler is not None:
            raise BatchError("scheduler: only used with executor dask")
        jobs = default_jobs() if jobs is None else jobs
        if jobs < 1:
            raise BatchError(f"jobs: must be at least 1, got {jobs}")
        return LocalExecutor(jobs=jobs)
    if kind == "dask":
        if not scheduler:
            raise BatchError("executor dask needs a scheduler address (e.g. tcp://host:8786)")
        return DaskExecutor(scheduler=scheduler)
    raise BatchError(f"executor: expected one of {', '.join(EXECUTORS)}, got {kind!r}")


def _ignore_interrupts() -> None:
    """Worker initializer: SIGINT is the parent's to handle (docs/reliability.md)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextlib.contextmanager
def _sigint_blocked() -> Iterator[None]:
    """Block SIGINT in this thread while the pool starts its processes.

    A started process inherits the blocked mask across exec, so a Ctrl-C sent to the whole
    process group cannot interrupt the fork server while it imports (a traceback on the
    terminal); the signal still reaches this process, through its other threads or once
    the mask is restored (:func:`core.interrupts_deferred` holds it back until then).
    """
    import signal
    import threading

    if os.name != "posix" or threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)
