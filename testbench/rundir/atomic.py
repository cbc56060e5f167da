"""The temporary file of an atomic write: created beside its target with the permissions a plain
``open()`` gives (``0o666`` less the umask, and a default ACL of the folder applies), so a file
moved into place with :func:`os.replace` is readable by whom the folder's files are readable by.

``tempfile.mkstemp`` creates its file with mode ``0o600`` whatever the umask: a run directory or
an FMU written that way could not be read by colleagues or a web server serving a shared folder.

Also :func:`atomic_write_bytes`, the one writer every file of a run directory goes through.
"""

from __future__ import annotations

import errno
import os
import secrets
from pathlib import Path

from .errors import RunDirError

__all__ = ["temporary_beside", "atomic_write_bytes", "atomic_write_text"]


_FLAGS = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0) | getattr(os, "O_CLOEXEC", 0)


def temporary_beside(path: Path) -> tuple[int, Path]:
    """A new empty file ``.<name>.<random>.tmp`` in the folder of ``path``, open for writing.

    Returns
    -------
    (int, Path)
        The file descriptor (the caller closes it) and the file's path.

    Raises
    ------
    OSError
        The folder is missing or not writable.
    """
    path = Path(path)
    for _ in range(100):
        tmp = path.parent / f".{path.name}.{secrets.token_hex(4)}.tmp"
        try:
            return os.open(tmp, _FLAGS, 0o666), tmp
        except FileExistsError:
            continue
    raise FileExistsError(errno.EEXIST, "no unused temporary file name", str(path.parent))


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temporary file in the same folder + os.replace);
    the file gets the permissions of a plain ``open()`` (``0o666`` less the umask)."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = temporary_beside(path)
    except OSError as exc:  # read-only folder, full disk: name the file (was: a raw errno)
        raise RunDirError(f"cannot write {path}: {exc.strerror or exc}") from None
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        if isinstance(exc, OSError):
            raise RunDirError(f"cannot write {path}: {exc.strerror or exc}") from None
        raise


def atomic_write_text(path: Path, text: str) -> None:
    """Write UTF-8 ``text`` to ``path`` atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))
