"""Executors of cells: in-process, local processes, or a Dask distributed cluster.

A cell is a pure task, ``execute_cell(task) -> CellOutcome`` (configuration in, results out);
the executors only differ in where it runs. The campaign writes the returned results, so workers
never write into the run directory (a Dask worker may be another machine; it needs the FMU files
at the same paths, e.g. a shared file system).

Progress: a worker reports samples done through a queue (a ``multiprocessing`` manager queue for
local processes, a ``distributed.Queue`` for Dask), drained by the campaign's progress bars.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import pickle
import queue as queue_mod
import shutil
import signal
import sys
import tempfile
import time
import uuid
from collections.abc import Callable, Iterable
from multiprocessing.managers import SyncManager
from typing import Any

from ..lifeline import die_with_parent, started_here

__all__ = [
    "ExecutorError",
    "InlineExecutor",
    "ProcessExecutor",
    "DaskExecutor",
    "check_scheduler_address",
    "probe_scheduler",
    "make_executor",
]


class ExecutorError(RuntimeError):
    """The executor could not be started (e.g. no Dask scheduler at the address)."""


class _Done:
    """A finished task, with the interface the campaign uses of a future."""

    def __init__(self, value: Any = None, error: BaseException | None = None) -> None:
        self._value, self._error = value, error

    def done(self) -> bool:
        return True

    def result(self) -> Any:
        if self._error is not None:
            raise self._error
        return self._value

    def cancel(self) -> bool:
        return False


class InlineExecutor:
    """Runs every task in the calling process, at submission (``--jobs 1`` with
    ``FXBENCH_CELLS_IN_PROCESS=1``: no process contains a crash)."""

    name = "inline"
    #: cells it runs at once (the scheduler submits no more)
    slots = 1
    #: cells submitted beyond ``slots``, waiting in the executor (none: it runs at submission)
    ahead = 0

    def __init__(self) -> None:
        self._progress: Callable[[str, int], None] | None = None

    def progress_channel(self, sink: Callable[[str, int], None]) -> Any:
        """Return the object a task uses to report progress; ``sink(cell_id, n)`` receives it."""
        self._progress = sink
        return _DirectChannel(sink)

    def poll_progress(self) -> list[tuple[str, int]]:
        """Progress messages waiting (none: inline progress is delivered directly)."""
        return []

    def submit(self, fn: Callable[..., Any], *args: Any) -> _Done:
        try:
            return _Done(fn(*args))
        except Exception as exc:  # the task itself records its errors; this is a bug guard
            return _Done(error=exc)

    def wait(self, futures: Iterable[Any], timeout: float) -> tuple[list[Any], list[Any]]:
        futs = list(futures)
        return futs, []

    def is_broken(self, exc: BaseException) -> bool:
        """Whether ``exc`` means the executor itself died (never, in process)."""
        return False

    def restart(self) -> None:
        pass

    def shutdown(self, cancel: bool = False) -> None:
        pass


class _DirectChannel:
    def __init__(self, sink: Callable[[str, int], None]) -> None:
        self._sink = sink

    def put(self, item: tuple[str, int]) -> None:
        self._sink(*item)


def _warm_worker(parent_pid: int, main_thread: bool, tmpdir: str | None = None) -> None:
    """Initializer of a pool's worker process: follow the parent's death
    (:func:`testbench.lifeline.die_with_parent`: a ``kill -9`` of ``fxbench run`` takes its
    workers with it), then import what a cell runs on and load the
    estimators' compiled kernels (numba's cache, about 2.5 s) before the first cell arrives, so
    that a worker started early (:meth:`ProcessExecutor.start`) does this while the campaign
    still prepares instead of in its first cell. Never fails: a problem shows in the cell that
    meets it. Temporary files (a plant FMU's extracted folder) go to ``tmpdir``, which the
    parent removes when the pool ends: a worker that dies in native code cannot clean up."""
    die_with_parent(parent_pid, main_thread)
    if tmpdir is not None:
        tempfile.tempdir = tmpdir
    try:
        from estimators._jit import kernels

        from . import cells  # noqa: F401

        kernels()
    except Exception:  # pragma: no cover - the first cell reports it
        pass


def _nothing() -> None:
    """A task that makes the pool start a worker process (it starts them on submission)."""


class ProcessExecutor:
    """A pool of ``jobs`` local worker processes (spawned: no state shared with the parent);
    each worker imports the cell code and loads the compiled kernels when it starts."""

    name = "processes"

    def __init__(self, jobs: int) -> None:
        self._ctx = multiprocessing.get_context("spawn")
        self._jobs = jobs
        self.slots = jobs  # cells it runs at once
        # one cell more per worker waits in the pool's queue: a worker that finishes starts its
        # next cell at once instead of waiting until the campaign has received and written the
        # last outcome and submitted the next cell (0.1-0.25 s per cell)
        self.ahead = jobs
        # the manager process follows the parent's death as the workers do (_warm_worker)
        self._manager = SyncManager(ctx=self._ctx)
        self._manager.start(die_with_parent, started_here())
        self._queue: Any = self._manager.Queue()  # a manager proxy; None once the manager died
        # the workers' temporary files: removed at shutdown, whatever became of the workers
        self._tmpdir = tempfile.mkdtemp(prefix="fxbench-workers-")
        # the pool's worker processes as seen at each submission: a broken pool may drop them
        # from its own table before crash_detail asks how they ended
        self._seen: dict[int, Any] = {}
        self._pool = self._new_pool()

    def _new_pool(self) -> cf.ProcessPoolExecutor:
        return cf.ProcessPoolExecutor(
            max_workers=self._jobs,
            mp_context=self._ctx,
            initializer=_warm_worker,
            initargs=(*started_here(), self._tmpdir),
        )

    def start(self) -> None:
        """Start every worker now (they warm up, :func:`_warm_worker`) instead of at the first
        cells' submission."""
        for _ in range(self._jobs):
            self._pool.submit(_nothing)
        self._note_workers()

    def _note_workers(self) -> None:
        self._seen.update(getattr(self._pool, "_processes", None) or {})

    def is_broken(self, exc: BaseException) -> bool:
        """Whether ``exc`` means a worker process died (the pool is then unusable)."""
        return isinstance(exc, cf.process.BrokenProcessPool)

    def crash_detail(self) -> str:
        """How the pool's dead workers ended, e.g. ``"SIGSEGV (Segmentation fault)"`` (the
        workers the pool itself stops after a crash, with SIGTERM, are left out)."""
        ends = set()
        self._note_workers()
        for proc in list(self._seen.values()):
            # The pool saw its pipe close; the process may still be exiting, and the pool's own
            # manager thread reaps it at the same time: a waitpid that loses that race reports
            # nothing (ECHILD) until the winner has stored the exit code, so poll, not one join.
            deadline = time.monotonic() + 5.0
            while proc.exitcode is None and time.monotonic() < deadline:
                proc.join(timeout=0.05)
            code = proc.exitcode
            if code is None or code == 0 or code == -signal.SIGTERM:
                continue
            if code < 0:
                try:
                    name = signal.Signals(-code).name
                except ValueError:
                    name = f"signal {-code}"
                ends.add(f"{name} ({signal.strsignal(-code) or 'unknown signal'})")
            else:
                ends.add(f"exit status {code}")
        return ", ".join(sorted(ends))

    def restart(self) -> None:
        """Replace a broken pool by a fresh one (same number of workers)."""
        self._pool.shutdown(wait=False, cancel_futures=True)
        self._seen = {}
        self._pool = self._new_pool()

    def progress_channel(self, sink: Callable[[str, int], None]) -> Any:
        return _ManagerChannel(self._queue)

    def poll_progress(self) -> list[tuple[str, int]]:
        out = []
        while self._queue is not None:
            try:
                out.append(self._queue.get_nowait())
            except queue_mod.Empty:
                return out
            except (EOFError, OSError) as exc:  # the manager process is gone
                self._queue = None
                print(
                    f"fxbench run: the worker pool's manager process died ({exc!r}): progress "
                    "within cells is no longer shown; the cells go on",
                    file=sys.stderr,
                )
        return out

    def submit(self, fn: Callable[..., Any], *args: Any) -> cf.Future:
        fut = self._pool.submit(fn, *args)
        self._note_workers()
        return fut

    def wait(self, futures: Iterable[Any], timeout: float) -> tuple[list[Any], list[Any]]:
        done, pending = cf.wait(list(futures), timeout=timeout, return_when=cf.FIRST_COMPLETED)
        return list(done), list(pending)

    def shutdown(self, cancel: bool = False) -> None:
        workers = list((getattr(self._pool, "_processes", None) or {}).values())
        if cancel:
            # terminate running workers too (Ctrl-C): finished cells are already written
            for p in workers:
                p.terminate()
        self._pool.shutdown(wait=not cancel, cancel_futures=cancel)
        try:
            self._manager.shutdown()
        except Exception:  # pragma: no cover - manager already gone
            pass
        if cancel:  # the terminated workers may still be exiting
            for p in workers:
                p.join(timeout=5)
        shutil.rmtree(self._tmpdir, ignore_errors=True)


def check_scheduler_address(address: str) -> None:
    """Refuse (:class:`ExecutorError`) what is not a scheduler address: ``[scheme://]HOST:PORT``
    with a scheme dask.distributed knows and a port in 1..65535 (checked before connecting: a
    malformed address otherwise ends in a timeout and a traceback from the client's clean-up)."""
    from distributed.comm import parse_address
    from distributed.comm.addressing import parse_host_port
    from distributed.comm.registry import backends

    def refuse(why: str) -> ExecutorError:
        return ExecutorError(
            f"--scheduler {address!r} is not a scheduler address ({why}); "
            "expected [tcp://]HOST:PORT, e.g. tcp://127.0.0.1:8786"
        )

    try:
        scheme, loc = parse_address(address)
    except ValueError as exc:
        raise refuse(str(exc)) from None
    if scheme not in backends:
        raise refuse(f"unknown scheme {scheme!r}; known: {sorted(backends)}")
    if scheme in ("tcp", "tls"):
        try:
            host, port = parse_host_port(loc)
        except ValueError as exc:
            raise refuse(str(exc)) from None
        if not host or any(c.isspace() for c in host):
            raise refuse(f"no host name: {host!r}")
        if not 0 < int(port) < 65536:
            raise refuse(f"port {port} is not in 1..65535")


#: how long a scheduler may take to greet a new connection [s]
GREETING_TIMEOUT_S = 10.0


def probe_scheduler(address: str, timeout: float | None = None) -> None:
    """Refuse (:class:`ExecutorError`) a ``tcp://`` peer that does not speak Dask's protocol,
    before the client connects: a Dask scheduler greets a new connection at once with a
    handshake message (8 bytes: its length, then 8 bytes: its number of frames). A peer that
    sends nothing (an HTTP server waiting for a request) made the client wait silently for over
    a minute; one that sends something else (a banner) made it allocate what its first 8 bytes
    said (``MemoryError: Unable to allocate 3.07 EiB``). Other schemes are left to the client."""
    import socket
    import struct

    from distributed.comm import parse_address
    from distributed.comm.addressing import parse_host_port

    timeout = GREETING_TIMEOUT_S if timeout is None else timeout
    scheme, loc = parse_address(address)
    if scheme != "tcp":
        return
    host, port = parse_host_port(loc)
    try:
        sock = socket.create_connection((host, port), timeout=timeout)
    except OSError as exc:
        raise ExecutorError(f"cannot connect to the Dask scheduler at {address!r}: {exc}") from None
    got, closed = b"", False
    try:
        deadline = time.monotonic() + timeout
        while len(got) < 16 and time.monotonic() < deadline:
            sock.settimeout(max(0.01, deadline - time.monotonic()))
            try:
                chunk = sock.recv(16 - len(got))
            except TimeoutError:
                break
            except OSError as exc:
                raise ExecutorError(
                    f"--scheduler {address!r}: the connection failed ({exc}); is it a Dask scheduler?"
                ) from None
            if not chunk:
                closed = True
                break
            got += chunk
    finally:
        sock.close()
    if len(got) < 16:
        said = (
            f"it sent {got!r} and closed the connection"
            if closed
            else f"it sent {got!r} within {timeout:g} s"
            if got
            else f"it sent nothing within {timeout:g} s"
        )
        raise ExecutorError(
            f"--scheduler {address!r} is not a Dask scheduler ({said}; a Dask "
            "scheduler greets at once); expected the address of 'dask scheduler', "
            "e.g. tcp://127.0.0.1:8786"
        )
    length, frames = struct.unpack("<QQ", got)
    if not (16 <= length <= 2**24 and 1 <= frames <= 2**10):
        raise ExecutorError(
            f"--scheduler {address!r} is not a Dask scheduler (it answered "
            f"{got!r}, not Dask's protocol); expected the address of 'dask "
            "scheduler', e.g. tcp://127.0.0.1:8786"
        )


class DaskExecutor:
    """Submits tasks to a dask.distributed scheduler at ``address`` (``--scheduler``)."""

    name = "dask"
    #: no bound: the cluster's own scheduler queues the cells (in the order submitted)
    slots = None

    def __init__(self, address: str) -> None:
        try:
            from distributed import Client, Queue
        except ImportError as exc:  # pragma: no cover - dependency of the package
            raise ExecutorError("--scheduler needs dask.distributed: pip install 'dask[distributed]'") from exc
        check_scheduler_address(address)
        probe_scheduler(address)
        try:
            self._client = Client(address, timeout="10s", set_as_default=False)
        except (OSError, TimeoutError, ValueError) as exc:
            raise ExecutorError(f"cannot connect to the Dask scheduler at {address!r}: {exc}") from None
        self._queue_name = f"fxbench-progress-{uuid.uuid4().hex}"
        self._queue = Queue(self._queue_name, client=self._client)

    def progress_channel(self, sink: Callable[[str, int], None]) -> Any:
        return _DaskChannel(self._queue_name)

    def poll_progress(self) -> list[tuple[str, int]]:
        out: list[tuple[str, int]] = []
        try:
            n = self._queue.qsize()
            if n:
                got = self._queue.get(batch=n)
                out.extend(tuple(x) for x in got)
        except Exception:  # pragma: no cover - scheduler gone
            pass
        return out

    def submit(self, fn: Callable[..., Any], *args: Any) -> Any:
        return self._client.submit(fn, *args, pure=False)

    def wait(self, futures: Iterable[Any], timeout: float) -> tuple[list[Any], list[Any]]:
        # poll the futures' states (distributed.wait would need a default client)
        futs = list(futures)
        deadline = time.monotonic() + timeout
        while True:
            done = [f for f in futs if f.done()]
            if done or time.monotonic() >= deadline:
                return done, [f for f in futs if not f.done()]
            time.sleep(0.02)

    def is_broken(self, exc: BaseException) -> bool:
        """Dask reschedules the tasks of a dead worker itself (KilledWorker after retries)."""
        return False

    def restart(self) -> None:
        pass

    def shutdown(self, cancel: bool = False) -> None:
        self._client.close()


class _ManagerChannel:
    """Picklable progress channel of the local pool: the manager queue's proxy travels as bytes
    and connects on the first ``put`` in the worker. Unpickling a proxy connects to the manager
    process; done by the pool when it unpickles the task, a refused connection (the manager
    died) killed the worker and with it the pool, and every remaining cell failed as if its FMU
    had crashed. Now a dead manager costs the progress messages only."""

    def __init__(self, proxy: Any) -> None:
        self._blob = pickle.dumps(proxy)
        self._q: Any = None
        self._dead = False

    def __getstate__(self) -> dict:
        return {"_blob": self._blob, "_q": None, "_dead": False}

    def put(self, item: tuple[str, int]) -> None:
        if self._dead:
            return
        try:
            if self._q is None:
                self._q = pickle.loads(self._blob)
            self._q.put(item)
        except Exception:  # manager gone: progress is best-effort, never fails a cell
            self._dead = True


class _DaskChannel:
    """Picklable progress channel: looks the named queue up on the worker."""

    def __init__(self, name: str) -> None:
        self.name = name
        self._q: Any = None  # distributed.Queue, looked up on first use

    def __getstate__(self) -> dict:
        return {"name": self.name, "_q": None}

    def put(self, item: tuple[str, int]) -> None:
        if self._q is None:
            from distributed import Queue

            self._q = Queue(self.name)
        self._q.put(list(item))


#: environment variable: ``1`` runs the cells of ``--jobs 1`` in the calling process (for a
#: debugger or a profiler; a crash of an FMU's native code then ends the run)
IN_PROCESS_ENV = "FXBENCH_CELLS_IN_PROCESS"


def make_executor(jobs: int, scheduler: str | None) -> InlineExecutor | ProcessExecutor | DaskExecutor:
    """The executor for ``--jobs`` / ``--scheduler``. ``--jobs 1`` is one worker process too,
    so that a crash in native code fails its cell instead of ending the run, unless
    :data:`IN_PROCESS_ENV` is ``1``."""
    if scheduler:
        return DaskExecutor(scheduler)
    if jobs <= 1 and os.environ.get(IN_PROCESS_ENV) == "1":
        return InlineExecutor()
    return ProcessExecutor(max(1, jobs))
