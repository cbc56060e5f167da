"""The working directory of the process, which fmpy changes while it loads an FMU's library.

fmpy 0.3.32 (``fmpy.fmi1._FMU.__init__``, the base of every FMU class) reads the working
directory, changes it to the library's folder (``binaries/<platform>/`` of the extracted FMU)
for ``LoadLibrary`` and changes it back to what it read, and not at all when the load fails.
The working directory belongs to the process, not to a thread: two threads loading plants at
once read each other's library folder as "the directory to go back to", and a plant's
``close`` later deletes that folder, so the process is left in a deleted directory (and the
next load fails: ``No such file or directory``). :data:`CWD_LOCK` serialises every change of
the working directory fxbench makes or causes (the loads here, the exporter's casadi calls),
and :func:`library_load` puts the directory back whatever fmpy did.

Another thread that opens a relative path during a load still sees the library's folder for
that moment (milliseconds): pass absolute paths when plants are loaded on several threads.
"""

from __future__ import annotations

import contextlib
import os
import threading
from collections.abc import Iterator

__all__ = ["CWD_LOCK", "library_load"]

CWD_LOCK = threading.RLock()
"""Held by every piece of fxbench that changes the working directory of the process."""


@contextlib.contextmanager
def library_load() -> Iterator[None]:
    """Hold :data:`CWD_LOCK` around fmpy's load of an FMU library; the working directory is
    the one before the load afterwards, also when the load failed."""
    with CWD_LOCK:
        before = os.getcwd()
        try:
            yield
        finally:
            os.chdir(before)
