"""The lock a run holds on its run directory while it writes it."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from .errors import RunDirError

__all__ = ["run_dir_lock"]


class run_dir_lock:
    """Hold ``run_dir/.lock`` while a run writes the directory: a second ``fxbench run`` on the
    same directory (two ``--resume`` at once) is refused instead of writing the same cells twice.

    An advisory lock (``fcntl.flock``; where the platform has none, nothing is locked); the
    operating system drops it when the holding process dies. The file is removed when the run
    ends (``__exit__``, while still locked); a ``.lock`` left by a killed run is stale: nobody
    holds its lock, :meth:`holder` reports None and :meth:`stale` its recorded pid, and the next
    run takes it over. Use as a context manager.

    Raises
    ------
    RunDirError
        Another process holds the lock (the message gives its pid).
    """

    def __init__(self, run_dir: Path) -> None:
        self.path = Path(run_dir) / ".lock"
        self._fh: Any = None

    def __enter__(self) -> run_dir_lock:
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX
            return self
        for _ in range(100):
            fh = open(self.path, "a+", encoding="utf-8")
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                fh.seek(0)
                holder = fh.read().strip() or "unknown pid"
                fh.close()
                raise RunDirError(
                    f"{self.path.parent} is in use by another fxbench run ({holder}); wait until it ends, or stop it"
                ) from None
            try:  # the holder before us may have removed the file between our open and flock
                same = os.fstat(fh.fileno()).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            fh.close()
        else:  # pragma: no cover - a hundred runs ending in between
            raise RunDirError(f"{self.path}: cannot take the lock (the file keeps being replaced)")
        fh.seek(0)
        fh.truncate()
        fh.write(f"pid {os.getpid()}\n")
        fh.flush()
        self._fh = fh
        return self

    def __exit__(self, *exc: object) -> None:
        if self._fh is not None:
            import fcntl

            try:
                os.unlink(self.path)
            except OSError:
                pass
            fcntl.flock(self._fh, fcntl.LOCK_UN)
            self._fh.close()
            self._fh = None

    @staticmethod
    def holder(run_dir: Path) -> str | None:
        """``"pid N"`` of the process running in ``run_dir`` now, or None."""
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX
            return None
        path = Path(run_dir) / ".lock"
        if not path.is_file():
            return None
        try:
            fh = open(path, "r+", encoding="utf-8")
        except FileNotFoundError:  # removed by its run ending just now
            return None
        with fh:
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                return fh.read().strip() or "unknown pid"
            fcntl.flock(fh, fcntl.LOCK_UN)
        return None

    @staticmethod
    def stale(run_dir: Path) -> str | None:
        """What a stale ``.lock`` records (``"pid N"``): the file of a run that was killed (its
        lock released by the operating system, the file left behind), or None when there is no
        such file or a running process holds it."""
        path = Path(run_dir) / ".lock"
        if not path.is_file() or run_dir_lock.holder(run_dir) is not None:
            return None
        try:
            return path.read_text(encoding="utf-8").strip() or "unknown pid"
        except OSError:
            return None
