"""Helper processes that die with their parent.

A process killed with SIGKILL (``kill -9``, the kernel's out-of-memory killer, a CI runner
ending a job) runs no clean-up, so the processes it started (the local pool's workers and its
manager, the child that runs an estimator FMU) would live on with parent pid 1, holding the
parent's stdout and stderr open: anything reading them (``| tee``, a CI log, ``communicate()``)
would never see their end. :func:`die_with_parent`, called first thing in such a child, makes it
follow its parent: on Linux the kernel sends it SIGKILL when the parent dies
(``prctl(PR_SET_PDEATHSIG)``), and everywhere a daemon thread polls the parent's pid and ends
the process when it changed (the parent died and the child was re-parented).
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
import time

__all__ = [
    "LIFELINE_ENV",
    "die_with_parent",
    "die_with_parent_from_env",
    "lifeline_env",
    "parent_death_signal",
    "started_here",
]

#: prctl option of Linux: the signal the calling process gets when its parent thread dies
PR_SET_PDEATHSIG = 1

#: how often the polling thread looks at the parent's pid [s]
POLL_S = 0.5

#: environment variable of a child started as a command (not by multiprocessing):
#: ``<parent pid>:<1 if started by the parent's main thread, else 0>``
LIFELINE_ENV = "FXBENCH_LIFELINE"


def parent_death_signal(sig: int = signal.SIGKILL) -> bool:
    """Ask the Linux kernel to send ``sig`` to this process when its parent dies; False where
    that is not available (not Linux, no libc). The kernel sends it when the *thread* that
    created this process ends: :func:`die_with_parent` uses it only for a child started by its
    parent's main thread."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def die_with_parent(parent_pid: int, main_thread: bool = True) -> None:
    """End this process when the process ``parent_pid`` (its parent) dies.

    Parameters
    ----------
    parent_pid : int
        The parent's pid as the parent saw it (``os.getpid()`` there, passed to the child).
    main_thread : bool
        Whether the parent started this process from its main thread: only then is the
        kernel's death signal used (it follows the creating thread, not the process).

    A parent that died before this call is noticed at once (the process exits with status 1).
    """
    if main_thread:
        parent_death_signal()
    if os.getppid() != parent_pid:
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(POLL_S)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, name="fxbench-lifeline", daemon=True).start()


def started_here() -> tuple[int, bool]:
    """``(pid, main_thread)`` of the calling process, the arguments a child it starts passes to
    :func:`die_with_parent`."""
    return os.getpid(), threading.current_thread() is threading.main_thread()


def lifeline_env() -> dict[str, str]:
    """The environment entry that a command started by this process reads with
    :func:`die_with_parent_from_env`."""
    pid, main_thread = started_here()
    return {LIFELINE_ENV: f"{pid}:{int(main_thread)}"}


def die_with_parent_from_env() -> None:
    """:func:`die_with_parent` with the parent named by :data:`LIFELINE_ENV` (nothing when the
    variable is absent: a command started by hand)."""
    pid, _, main_thread = os.environ.get(LIFELINE_ENV, "").partition(":")
    if pid.isdigit():
        die_with_parent(int(pid), main_thread == "1")
