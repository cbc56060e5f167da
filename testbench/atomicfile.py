"""The temporary file of an atomic write: created beside its target with the permissions a plain
``open()`` gives (``0o666`` less the umask, and a default ACL of the folder applies), so a file
moved into place with :func:`os.replace` is readable by whom the folder's files are readable by.

``tempfile.mkstemp`` creates its file with mode ``0o600`` whatever the umask: a run directory or
an FMU written that way could not be read by colleagues or a web server serving a shared folder.
"""

from __future__ import annotations

import errno
import os
import secrets
from pathlib import Path

__all__ = ["temporary_beside"]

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
