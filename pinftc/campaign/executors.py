"""Executors: where campaign runs (or any picklable tasks) are computed.

One small interface, three implementations::

    class Executor:
        workers: int                                   # parallel slots
        def map_unordered(fn, tasks, *, max_in_flight=None) -> Iterator[(task, value)]
        def close()                                    # also: with executor: ...
        def abort()                                    # stop now (after an interrupt)

``map_unordered(fn, tasks)`` calls ``fn(task)`` for every task and yields ``(task, value)``
pairs in completion order, each task exactly once. ``value`` is what ``fn`` returned, or a
:class:`TaskFailure` when ``fn`` raised or its worker died (the executor does not raise for
a task's failure). ``tasks`` is consumed lazily and at most ``max_in_flight`` tasks
(default ``2 * workers``) are submitted and not yet yielded, so memory stays bounded for any
number of tasks. Closing the generator early (``break``, an exception or a signal in the
consumer) cancels what was not started. ``fn`` must be a module-level function and each
task picklable (they travel to other processes or machines); a task may be a group (a
list) when ``fn`` takes one, as :func:`pinftc.campaign.runs.execute` does.

- :class:`SerialExecutor`: in this process, one task at a time (tests, debugging).
- :class:`ProcessExecutor`: local worker processes (``concurrent.futures`` with the
  forkserver start method, spawn where it is missing), one BLAS/OpenMP thread each, that
  end with the coordinator even when it is killed (:func:`die_with`). A
  killed worker breaks the pool: the pool is rebuilt and every task lost with it runs again
  once, alone; a task whose worker dies again then is a ``TaskFailure``.
- :class:`DaskExecutor`: a ``dask.distributed`` scheduler at an address, or a
  ``LocalCluster`` it starts (``address="local"``; processes, one thread each, 127.0.0.1).
  A lost worker is Dask's business: the scheduler runs its tasks again on the others. A
  task Dask gives up on (its workers died ``distributed.scheduler.allowed-failures`` + 1
  times, 4 by default: every task on a dying worker counts) runs again alone, once; if
  Dask gives up on it again it is a ``TaskFailure("KilledWorker", ...)``. With no worker at all for
  ``worker_timeout`` seconds, or the scheduler lost, it raises
  :class:`~pinftc.errors.ClusterLostError` rather than wait forever.

Campaigns (:class:`pinftc.Campaign`) and any other fan-out (gain tuning, batches) use them
through this interface only.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import logging
import multiprocessing
import os
import signal
import sys
import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import Any

from pinftc._validation import clamp_to_cores
from pinftc.errors import ClusterLostError, ParameterError, PinftcError

__all__ = [
    "DEFAULT_WORKER_TIMEOUT",
    "THREAD_VARIABLES",
    "DaskExecutor",
    "Executor",
    "ProcessExecutor",
    "SerialExecutor",
    "TaskFailure",
    "die_with",
    "limit_threads",
    "make_executor",
    "wait_for_exit",
]

THREAD_VARIABLES = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "BLIS_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
    "NUMEXPR_NUM_THREADS",
    "NUMBA_NUM_THREADS",
)
"""Environment variables that size BLAS/OpenMP/numba thread pools; workers get 1 each."""

DEFAULT_WORKER_TIMEOUT = 60.0
"""Seconds a Dask campaign waits with no worker connected before it stops (exit 1, rows
kept): long enough for a nanny to restart a crashed worker or a cluster to scale up."""

_CANCELLED = "the connection to the scheduler was lost (or it cancelled the tasks)"

_INSTALL_HINT = "pip install 'pinftc[cluster]' (or: pip install 'dask[distributed]')"


@dataclass(frozen=True)
class TaskFailure:
    """A task that did not return: ``fn`` raised, or its worker was lost.

    Attributes:
        error: Exception type name (``"BrokenProcessPool"`` for a dead worker).
        message: Its text.
    """

    error: str
    message: str

    def __str__(self) -> str:
        return f"{self.error}: {self.message}"


def limit_threads() -> None:
    """Make this process use one BLAS/OpenMP thread (worker initializer; idempotent).

    Local workers get the variables before they start (so before NumPy loads); this also
    sets them for any child process and, where threadpoolctl is installed, limits pools
    that are already running.
    """
    for name in THREAD_VARIABLES:
        os.environ[name] = "1"
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        return
    threadpool_limits(1)


def _init_local_worker(coordinator: int | None = None, parent_death: bool = False) -> None:
    limit_threads()
    # Ctrl-C goes to the whole process group: the coordinator decides what to stop.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if coordinator is not None:
        die_with(coordinator, parent_death=parent_death)


_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def _set_parent_death_signal() -> None:
    """Linux: SIGKILL this process when its parent (forkserver or coordinator) ends."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):  # no prctl: the watchdog alone
        return


def wait_for_exit(pid: int) -> None:
    """Return once process ``pid`` has ended (a zombie counts as ended)."""
    try:
        fd = os.pidfd_open(pid)  # Linux >= 5.3: readable once the process ends
    except ProcessLookupError:
        return
    except (AttributeError, OSError):
        fd = None
    if fd is not None:
        import select

        try:
            select.select([fd], [], [])
        finally:
            os.close(fd)
        return
    while _alive(pid):
        time.sleep(0.5)


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as f:
            return f.read().rsplit(")", 1)[1].split()[0] not in ("Z", "X")
    except FileNotFoundError:
        return False
    except OSError:  # no /proc: a signal 0 probe (a zombie still counts as alive there)
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:
            return True
        return True


def die_with(coordinator: int, *, parent_death: bool = True) -> None:
    """Make this worker process end when the coordinator ``coordinator`` (a pid) ends.

    ``kill -9`` of a coordinator runs none of its cleanup: its workers would wait forever
    for tasks, reparented to PID 1, and keep the forkserver and the resource tracker alive
    with them. So each worker (1) asks Linux for SIGKILL when its parent ends
    (``prctl(PR_SET_PDEATHSIG)``; with ``parent_death``: the forkserver, which itself ends
    with the coordinator (:mod:`pinftc.campaign._forkserver`), or a coordinator that
    started it from its main thread: the signal follows the parent *thread*) and (2) runs a
    daemon thread that waits for the coordinator to end (a pidfd; a 0.5 s poll where there
    is none) and then exits; that thread cannot run while a task holds the GIL (a compiled
    simulation), the signal can. The resource tracker ends by itself once no process holds
    its pipe.
    """
    parent = os.getppid()
    if parent_death:
        _set_parent_death_signal()
    if os.getppid() != parent or not _alive(coordinator):  # it ended before the signal was set
        os._exit(1)

    def watch() -> None:
        wait_for_exit(coordinator)
        os._exit(1)

    threading.Thread(target=watch, name="pinftc-die-with-coordinator", daemon=True).start()


class Executor(ABC):
    """See the module docstring for the contract."""

    workers: int = 1

    @abstractmethod
    def map_unordered(
        self, fn: Callable[[Any], Any], tasks: Iterable[Any], *, max_in_flight: int | None = None
    ) -> Iterator[tuple[Any, Any]]:
        """Yield ``(task, fn(task) or TaskFailure)`` in completion order (module docstring)."""

    def close(self) -> None:  # noqa: B027 (optional hook)
        """Release workers (idempotent)."""

    def abort(self) -> None:
        """Stop at once, abandoning running tasks (after an interrupt); default :meth:`close`."""
        self.close()

    def describe(self) -> str:
        """One line for progress output and the report."""
        return f"{type(self).__name__}({self.workers} workers)"

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _bound(self, max_in_flight: int | None) -> int:
        bound = 2 * self.workers if max_in_flight is None else max_in_flight
        if not (isinstance(bound, int) and not isinstance(bound, bool) and bound >= 1):
            raise ParameterError("max_in_flight", max_in_flight, "an integer >= 1")
        return bound


class SerialExecutor(Executor):
    """Every task in this process, in order (``max_in_flight`` is irrelevant)."""

    workers = 1

    def map_unordered(
        self, fn: Callable[[Any], Any], tasks: Iterable[Any], *, max_in_flight: int | None = None
    ) -> Iterator[tuple[Any, Any]]:
        """See :class:`Executor`."""
        self._bound(max_in_flight)
        for task in tasks:
            try:
                value = fn(task)
            except Exception as exc:
                value = TaskFailure(type(exc).__name__, str(exc))
            yield task, value


class ProcessExecutor(Executor):
    """Local worker processes (``concurrent.futures.ProcessPoolExecutor``).

    Args:
        workers: Number of processes (default: the machine's cores).
        start_method: ``"forkserver"`` (default where available) or ``"spawn"``; never
            fork, which would copy the coordinator's threads and locks.
    """

    def __init__(self, workers: int | None = None, start_method: str | None = None) -> None:
        given = workers
        workers = (os.cpu_count() or 1) if workers is None else workers
        if not (isinstance(workers, int) and not isinstance(workers, bool) and workers >= 1):
            raise ParameterError("workers", workers, "an integer >= 1")
        if given is not None:  # never thousands of processes
            workers = clamp_to_cores("workers", workers)
        methods = multiprocessing.get_all_start_methods()
        method = start_method or ("forkserver" if "forkserver" in methods else "spawn")
        if method not in ("forkserver", "spawn") or method not in methods:
            raise ParameterError("start_method", method, "'forkserver' or 'spawn'")
        self.workers = workers
        self.start_method = method
        self._pool: cf.ProcessPoolExecutor | None = None

    def describe(self) -> str:
        """See :meth:`Executor.describe`."""
        return f"{self.workers} local worker process(es) ({self.start_method})"

    def _get_pool(self) -> cf.ProcessPoolExecutor:
        if self._pool is None:
            # Workers inherit the environment at start: one thread each from the first
            # import on (the initializer runs only after NumPy has been imported).
            saved = {k: os.environ.get(k) for k in THREAD_VARIABLES}
            os.environ.update({k: "1" for k in THREAD_VARIABLES})
            try:
                context = multiprocessing.get_context(self.start_method)
                if self.start_method == "forkserver":
                    _preload_forkserver_watch(context)
                # Workers end with this process (die_with); under spawn their parent-death
                # signal follows the thread that starts them, so only the main thread's.
                main = threading.current_thread() is threading.main_thread()
                self._pool = cf.ProcessPoolExecutor(
                    self.workers,
                    mp_context=context,
                    initializer=_init_local_worker,
                    initargs=(os.getpid(), self.start_method == "forkserver" or main),
                )
                # Start every worker now, while the variables are set.
                for f in [self._pool.submit(os.getpid) for _ in range(self.workers)]:
                    f.result()
            finally:
                for k, v in saved.items():
                    if v is None:
                        os.environ.pop(k, None)
                    else:
                        os.environ[k] = v
        return self._pool

    def map_unordered(
        self, fn: Callable[[Any], Any], tasks: Iterable[Any], *, max_in_flight: int | None = None
    ) -> Iterator[tuple[Any, Any]]:
        """See :class:`Executor`."""
        bound = self._bound(max_in_flight)
        source = iter(tasks)
        retry: list[tuple[Any, int]] = []  # tasks lost with a dead worker, with their tries
        pending: dict[cf.Future[Any], tuple[Any, int]] = {}
        exhausted = False
        try:
            while True:
                while len(pending) < bound and (retry or not exhausted):
                    if any(tries for _, tries in pending.values()):
                        break  # a task lost with a dead worker is running again, alone
                    if retry:
                        if pending:
                            break
                        task, tries = retry.pop()
                    else:
                        try:
                            task, tries = next(source), 0
                        except StopIteration:
                            exhausted = True
                            break
                    try:
                        pending[self._get_pool().submit(fn, task)] = (task, tries)
                    except cf.process.BrokenProcessPool:
                        self._reset()
                        retry.append((task, tries))
                        break
                if not pending:
                    return
                done, _ = cf.wait(pending, return_when=cf.FIRST_COMPLETED)
                lost: list[tuple[Any, int]] = []
                for future in done:
                    task, tries = pending.pop(future)
                    exc = future.exception()
                    if isinstance(exc, cf.process.BrokenProcessPool):
                        lost.append((task, tries))
                    elif exc is not None:
                        yield task, TaskFailure(type(exc).__name__, str(exc))
                    else:
                        yield task, future.result()
                if lost:
                    # The pool is broken: every task in flight died with it. Each runs again
                    # alone, once; one that kills its worker again (so alone) is the culprit.
                    lost += list(pending.values())
                    pending.clear()
                    self._reset()
                    for task, tries in lost:
                        if tries:
                            yield task, TaskFailure("BrokenProcessPool", "the worker process died")
                        else:
                            retry.append((task, 1))
        finally:
            for future in pending:
                future.cancel()

    def _reset(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None

    def close(self) -> None:
        """Stop the workers once their running tasks end (queued ones are cancelled)."""
        if self._pool is not None:
            pool, self._pool = self._pool, None
            pool.shutdown(wait=True, cancel_futures=True)

    def abort(self) -> None:
        """Stop now: queued tasks cancelled, worker processes terminated."""
        if self._pool is not None:
            pool, self._pool = self._pool, None
            processes = list(getattr(pool, "_processes", {}).values())
            pool.shutdown(wait=False, cancel_futures=True)
            for process in processes:
                process.terminate()
            for process in processes:
                process.join(timeout=10)


def _preload_forkserver_watch(context: Any) -> None:
    """Have the forkserver (when this process starts it) end with this process."""
    from multiprocessing import forkserver

    modules = list(getattr(forkserver._forkserver, "_preload_modules", ["__main__"]))
    if _FORKSERVER_WATCH not in modules:
        context.set_forkserver_preload([*modules, _FORKSERVER_WATCH])


_FORKSERVER_WATCH = "pinftc.campaign._forkserver"


class DaskExecutor(Executor):
    """Tasks on a ``dask.distributed`` cluster.

    Args:
        address: A scheduler address (``"tcp://host:8786"``), or ``"local"`` to start a
            ``LocalCluster`` of ``workers`` processes with one thread each, on 127.0.0.1.
        workers: LocalCluster size (default: the machine's cores); ignored for an address
            (the cluster's own thread count is used).
        timeout: Seconds to wait for the scheduler.
        worker_timeout: Seconds with no worker connected (all lost, or none yet) after
            which :meth:`map_unordered` gives up with
            :class:`~pinftc.errors.ClusterLostError` [s]; workers that join meanwhile (a
            nanny's restart, a scaled cluster) resume the work.

    Raises:
        PinftcError: dask.distributed is not installed (with the install command).
        ClusterLostError: the scheduler cannot be reached: at once when nothing listens at
            a ``tcp://`` address (connection refused), else after ``timeout`` seconds.
        ParameterError: ``worker_timeout`` is not a finite number > 0, or ``address`` is
            not one Dask can parse.
    """

    def __init__(
        self,
        address: str,
        workers: int | None = None,
        timeout: float = 30.0,
        worker_timeout: float = DEFAULT_WORKER_TIMEOUT,
    ) -> None:
        if (
            isinstance(worker_timeout, bool)
            or not isinstance(worker_timeout, (int, float))
            or not 0 < worker_timeout < float("inf")
        ):
            raise ParameterError("worker_timeout", worker_timeout, "a finite number > 0 [s]")
        try:
            import distributed
        except ImportError:
            raise PinftcError(
                f"--dask needs dask.distributed, which is not installed: {_INSTALL_HINT}"
            ) from None
        if address == "local" and workers is not None:  # never thousands of processes
            if not (isinstance(workers, int) and not isinstance(workers, bool) and workers >= 1):
                raise ParameterError("workers", workers, "an integer >= 1")
            workers = clamp_to_cores("workers", workers)
        self.address = address
        self.worker_timeout = float(worker_timeout)
        self._poll = min(1.0, self.worker_timeout / 4)  # liveness checks while nothing ends [s]
        self._alone_since: float | None = None  # monotonic time since which no worker is seen
        self._cluster: Any = None
        self._holds_logs = False  # distributed's log level raised, until close
        try:
            if address == "local":
                n = (os.cpu_count() or 1) if workers is None else workers
                self._cluster = distributed.LocalCluster(
                    n_workers=n,
                    threads_per_worker=1,
                    processes=True,
                    host="127.0.0.1",
                    dashboard_address=None,
                    silence_logs=40,  # logging.ERROR: progress output stays readable
                )
                self.client = distributed.Client(self._cluster, timeout=timeout)
            else:
                _probe_scheduler(address, min(float(timeout), _PROBE_TIMEOUT))
                # Dask logs at INFO, some with tracebacks ("Batched Comm Closed" when the
                # scheduler goes away), over the progress output; pinftc reports the loss.
                _hold_dask_logs()
                self._holds_logs = True
                try:
                    self.client = distributed.Client(address, timeout=timeout)
                except ValueError as exc:  # not an address Dask can parse
                    raise ParameterError(
                        "dask", address, f"a scheduler address such as tcp://host:8786 ({exc})"
                    ) from None
            threads = self.client.nthreads()
            self.workers = max(1, sum(threads.values())) if threads else (workers or 1)
            # Workers rebuild robots from URDF paths and package dirs; limit their threads,
            # also in workers that join later (a nanny's restart, a scaled cluster).
            self.client.register_worker_callbacks(limit_threads)
        except (OSError, TimeoutError) as exc:
            self.close()
            raise _unreachable(address, exc) from None
        except BaseException:
            self.close()  # the client, the cluster and distributed's log level
            raise

    def describe(self) -> str:
        """See :meth:`Executor.describe`."""
        where = "a local Dask cluster" if self.address == "local" else self.address
        return f"Dask on {where} ({self.workers} worker threads)"

    def map_unordered(
        self, fn: Callable[[Any], Any], tasks: Iterable[Any], *, max_in_flight: int | None = None
    ) -> Iterator[tuple[Any, Any]]:
        """See :class:`Executor`.

        Raises:
            ClusterLostError: no worker for ``worker_timeout`` seconds, or the scheduler is
                lost; the tasks not yet yielded are cancelled.
        """
        from distributed import wait

        bound = self._bound(max_in_flight)
        source = iter(tasks)
        pending: dict[Any, tuple[Any, int]] = {}  # future -> (task, tries)
        retry: list[Any] = []  # tasks Dask gave up on (KilledWorker) with others beside them
        self._alone_since = None

        def fill() -> None:
            while len(pending) < bound:
                if any(tries for _, tries in pending.values()):
                    return  # a suspect runs alone
                if retry:
                    if not pending:
                        task = retry.pop()
                        pending[self.client.submit(fn, task, pure=False)] = (task, 1)
                    return
                try:
                    task = next(source)
                except StopIteration:
                    return
                pending[self.client.submit(fn, task, pure=False)] = (task, 0)

        try:
            fill()
            while pending:
                try:
                    wait(list(pending), timeout=self._poll, return_when="FIRST_COMPLETED")
                except TimeoutError:
                    self._check_workers(len(pending))
                    continue
                except cf.CancelledError:  # the client lost the scheduler (or it restarted)
                    raise self._lost(len(pending), _CANCELLED) from None
                # "lost" (its result died with a worker: Dask computes it again) stays pending
                for future in [f for f in pending if f.status in ("finished", "error")]:
                    value = self._value(future, len(pending))
                    task, tries = pending.pop(future)
                    future.release()
                    if (
                        isinstance(value, TaskFailure)
                        and value.error == "KilledWorker"
                        and not tries
                    ):
                        # Every task on a dying worker counts a death: an innocent one beside
                        # a task that kills its workers can run out too. Once more, alone.
                        retry.append(task)
                        continue
                    yield task, value
                fill()
        finally:
            for future in pending:
                future.cancel()

    def _value(self, future: Any, in_flight: int) -> Any:
        """The task's value or TaskFailure; waits (bounded) while a lost result is recomputed."""
        while True:
            if future.status == "error":
                exc = future.exception()
                return TaskFailure(type(exc).__name__, str(exc))
            try:
                return future.result(timeout=self._poll)
            except TimeoutError:
                if future.status == "error":
                    continue  # the task itself raised TimeoutError
                self._check_workers(in_flight)  # its worker died after finishing: recomputed
            except cf.CancelledError:
                raise self._lost(in_flight, _CANCELLED) from None
            except Exception as exc:  # the recomputed task raised
                return TaskFailure(type(exc).__name__, str(exc))

    def _check_workers(self, in_flight: int) -> None:
        """Raise ClusterLostError after ``worker_timeout`` s without any worker thread."""
        if self.client.status in ("closing", "closed"):
            raise self._lost(in_flight, "the client lost the scheduler")
        try:
            threads = sum(self.client.nthreads().values())
        except Exception:  # scheduler unreachable: the client reconnects or closes
            threads = 0
        now = time.monotonic()
        if threads:
            self._alone_since = None
        elif self._alone_since is None:
            self._alone_since = now
        elif now - self._alone_since >= self.worker_timeout:
            raise self._lost(
                in_flight, f"no worker has been connected for {self.worker_timeout:g} s"
            )

    def _lost(self, in_flight: int, why: str) -> ClusterLostError:
        return ClusterLostError(
            f"the Dask cluster at {self.address} is lost: {why}; {in_flight} task(s) in "
            "flight were not recorded. Start workers (or the scheduler) and rerun to resume"
        )

    def close(self) -> None:
        """Close the client (and the LocalCluster it started)."""
        try:
            client = getattr(self, "client", None)
            if client is not None:
                self.client = None  # type: ignore[assignment]
                if client.status == "running":
                    client.close()
                else:  # reconnecting to a lost scheduler: closing cancels that, which Dask
                    with _quiet("distributed.client"):  # logs as an error with a traceback
                        client.close()
            if self._cluster is not None:
                cluster, self._cluster = self._cluster, None
                cluster.close()
        finally:
            if self._holds_logs:
                self._holds_logs = False
                _release_dask_logs()


_PROBE_TIMEOUT = 5.0
"""Seconds the TCP probe of a scheduler address waits before leaving it to Dask's timeout."""


def _probe_scheduler(address: str, timeout: float) -> None:
    """Fail at once when nothing listens at a ``tcp://host:port`` scheduler address.

    ``distributed.Client`` retries a refused connection until its timeout (30 s) runs
    out; a refused or unroutable TCP connection here is final. Other schemes, a probe that
    times out (a slow network) and addresses Dask must judge are left to the client.

    Raises:
        ClusterLostError: the connection is refused or the host unreachable.
    """
    import socket
    from urllib.parse import urlsplit

    try:
        parts = urlsplit(address)
        host, port = parts.hostname, parts.port
    except ValueError:  # malformed: Dask's own parser says why
        return
    if parts.scheme != "tcp" or not host or port is None:
        return
    try:
        with socket.create_connection((host, port), timeout=timeout):
            return
    except (TimeoutError, socket.gaierror):  # slow, or a name for Dask to resolve
        return
    except OSError as exc:
        raise _unreachable(address, exc) from None


def _unreachable(address: str, exc: BaseException) -> ClusterLostError:
    why = getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
    return ClusterLostError(
        f"cannot reach the Dask scheduler at {address!r}: {why}; start it (dask scheduler) "
        "or check the address, then rerun"
    )


_DASK_LOGS = {"holders": 0, "former": logging.NOTSET}  # remote clients alive; level before


def _hold_dask_logs() -> None:
    """Raise the ``distributed`` logger to WARNING while any remote client lives."""
    if _DASK_LOGS["holders"] == 0:
        log = logging.getLogger("distributed")
        _DASK_LOGS["former"] = log.level
        log.setLevel(max(logging.WARNING, log.getEffectiveLevel()))
    _DASK_LOGS["holders"] += 1


def _release_dask_logs() -> None:
    """Undo one :func:`_hold_dask_logs`; the last one restores the former level."""
    _DASK_LOGS["holders"] -= 1
    if _DASK_LOGS["holders"] == 0:
        logging.getLogger("distributed").setLevel(_DASK_LOGS["former"])


@contextlib.contextmanager
def _quiet(logger: str) -> Iterator[None]:
    """Silence one logger for a while (restored after)."""
    log = logging.getLogger(logger)
    level = log.level
    log.setLevel(logging.CRITICAL + 1)
    try:
        yield
    finally:
        log.setLevel(level)


def make_executor(
    workers: int | None = None,
    dask: str | None = None,
    worker_timeout: float = DEFAULT_WORKER_TIMEOUT,
) -> Executor:
    """The executor for the CLI options: ``--dask ADDRESS|local``, else local processes.

    ``worker_timeout`` is :class:`DaskExecutor`'s (ignored without Dask).

    ``workers=1`` without Dask still uses one worker process (the coordinator stays free to
    record and report); use :class:`SerialExecutor` for in-process runs.
    """
    if dask is not None:
        return DaskExecutor(dask, workers, worker_timeout=worker_timeout)
    return ProcessExecutor(workers)
