"""The one error of run directories: a file missing, malformed or not writable."""

from __future__ import annotations

__all__ = ["RunDirError"]


class RunDirError(ValueError):
    """A run directory is missing a file, holds a malformed one, or cannot be created."""
