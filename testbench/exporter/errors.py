"""Exception classes of the Modelica -> FMU exporter, one per kind of failure.

Every message names the file, model, variable or construct concerned, what was expected and
what arrived, so that ``fxbench export`` can print it without a traceback.
"""

from __future__ import annotations


class ExportError(RuntimeError):
    """Base class of all exporter errors (user-facing: printed without traceback)."""


class ModelicaSourceError(ExportError, FileNotFoundError):
    """A Modelica source file or folder is missing or unreadable."""


class ModelicaSyntaxError(ExportError, SyntaxError):
    """A Modelica source file does not parse; carries ``filename`` and ``lineno``."""

    def __init__(self, message: str, filename: str, lineno: int | None, column: int | None = None):
        where = f"{filename}:{lineno}" if lineno is not None else filename
        if column is not None and lineno is not None:
            where += f":{column}"
        super().__init__(f"Modelica syntax error in {where}: {message}")
        self.msg = message
        self.filename = filename
        self.lineno = lineno
        self.offset = column

    def __str__(self) -> str:
        return str(self.args[0])


class UnknownModelError(ExportError, ValueError):
    """The requested model name is not one of the known models / classes."""


class UnsupportedConstructError(ExportError, ValueError):
    """The Modelica model uses a construct the pymoca + casadi backend cannot translate."""


class AlgebraicLoopError(UnsupportedConstructError):
    """The flattened model contains a nonlinear algebraic loop (not solved by this backend)."""


class BackendUnavailableError(ExportError):
    """The requested backend needs a tool (omc, a C compiler) that is not installed here."""


class CompileError(ExportError):
    """The C compiler failed on the generated FMU sources."""
