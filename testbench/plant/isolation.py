"""Run work on a third-party FMU in a child process, so that a crash of its native code (a
segfault, an abort) or a hang is reported as a failure of that FMU instead of killing the
caller.

:func:`run_isolated` runs ``target(*args, emit)`` in a child process (forked where the
platform allows, so nothing is re-imported).  ``emit(text)`` streams text to the parent as it
is produced, so what was printed before a crash is not lost.  The child's return value comes
back; an exception raised in the child is raised again in the parent; a child that dies
raises :class:`NativeCrash`, one that outlives ``timeout`` is killed and raises
:class:`IsolationTimeout`. The child's temporary files (an FMU's extracted folder) go to a
folder the parent removes after the child ended, however it ended, and the child dies with
its parent (:mod:`testbench.lifeline`).
"""

from __future__ import annotations

import multiprocessing
import pickle
import shutil
import signal
import tempfile
import time
from collections.abc import Callable
from typing import Any

from testbench.lifeline import die_with_parent, started_here
from testbench.plant.errors import PlantError

__all__ = ["NativeCrash", "IsolationTimeout", "run_isolated"]


class NativeCrash(PlantError):
    """The child process running an FMU died (its native code crashed or aborted).

    Attributes
    ----------
    output : str
        What the child emitted before it died.
    """

    def __init__(self, message: str, output: str = ""):
        super().__init__(message)
        self.output = output


class IsolationTimeout(PlantError):
    """The child process did not finish within its time limit and was killed."""

    def __init__(self, message: str, output: str = ""):
        super().__init__(message)
        self.output = output


def _signal_name(exitcode: int) -> str:
    if exitcode < 0:
        try:
            return signal.Signals(-exitcode).name
        except ValueError:
            return f"signal {-exitcode}"
    return f"exit status {exitcode}"


def _child(conn: Any, target: Callable[..., Any], args: tuple, lifeline: tuple[int, bool], tmpdir: str) -> None:
    def emit(text: str) -> None:
        conn.send(("out", text))

    die_with_parent(*lifeline)
    tempfile.tempdir = tmpdir  # the FMU's extracted folder: the parent removes it after any end
    try:
        result = target(*args, emit)
        conn.send(("ok", result))
    except BaseException as exc:  # noqa: BLE001 - handed to the parent
        try:
            payload = pickle.dumps(exc)
        except Exception:  # noqa: BLE001 - an exception that does not pickle
            payload = pickle.dumps(PlantError(f"{type(exc).__name__}: {exc}"))
        conn.send(("error", payload))
    finally:
        conn.close()


def _context() -> Any:
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("fork" if "fork" in methods else "spawn")


def run_isolated(
    target: Callable[..., Any],
    args: tuple,
    *,
    timeout: float | None,
    what: str,
    emit: Callable[[str], None] | None = None,
) -> Any:
    """``target(*args, emit)`` in a child process; its return value.

    Parameters
    ----------
    target : callable
        Module-level function (picklable where the child is spawned); its last argument is
        ``emit(text)``.
    args : tuple
        Its other arguments.
    timeout : float or None
        Wall-clock limit [s] of the child; None for none.
    what : str
        What runs, for the messages (e.g. ``"the simulation of FMU x.fmu"``).
    emit : callable, optional
        Receives the child's emitted text in the parent, as it arrives.

    Raises
    ------
    NativeCrash
        The child died without a result (segfault, abort, killed).
    IsolationTimeout
        The child ran longer than ``timeout``.
    Exception
        Whatever ``target`` raised in the child.
    """
    ctx = _context()
    receiver, sender = ctx.Pipe(duplex=False)
    tmpdir = tempfile.mkdtemp(prefix="fxbench-isolated-")
    proc = ctx.Process(target=_child, args=(sender, target, args, started_here(), tmpdir), daemon=True)
    try:
        proc.start()
    except BaseException:
        shutil.rmtree(tmpdir, ignore_errors=True)
        raise
    sender.close()
    output: list[str] = []
    deadline = None if timeout is None else time.monotonic() + timeout
    try:
        while True:
            remaining = None if deadline is None else max(0.0, deadline - time.monotonic())
            if not receiver.poll(remaining):
                proc.kill()
                raise IsolationTimeout(f"{what} did not finish within {timeout:g} s", "".join(output))
            try:
                kind, payload = receiver.recv()
            except EOFError:
                proc.join()
                raise NativeCrash(
                    f"{what} crashed in native code ({_signal_name(proc.exitcode)}, in the child process that ran it)",
                    "".join(output),
                ) from None
            if kind == "out":
                output.append(payload)
                if emit is not None:
                    emit(payload)
            elif kind == "ok":
                return payload
            else:
                raise pickle.loads(payload)
    finally:
        receiver.close()
        proc.join(timeout=5)
        if proc.is_alive():
            proc.kill()
            proc.join()
        shutil.rmtree(tmpdir, ignore_errors=True)
