"""The ``fxbench`` command line: one subcommand per concern, each in its own module.

Each module named in :data:`COMMANDS` provides ``configure_parser(parser)`` and
``main(args) -> int``; this file only dispatches, and imports the module of the chosen
subcommand alone, so one subcommand's dependencies never break another.

Exit status, every command: 0 success; 1 a check failed (a criterion, a cell, a worse value, an
unfinished run); 2 a user error (one line naming what was wrong and what is valid); 3 an
internal error, a bug of fxbench (one line; the traceback is written to a file, or to stderr
with ``FXBENCH_TRACEBACK=1``); 130 interrupted (Ctrl-C); 143 terminated (``fxbench run``,
SIGTERM). Nothing prints a traceback on the console unless asked to.
"""

from __future__ import annotations

import argparse
import errno
import importlib
import os
import sys
import tempfile
import traceback

from .. import __version__

#: subcommand -> (module implementing it, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "export": ("testbench.cli.export", "build plant FMUs from the Modelica sources"),
    "check-fmu": ("testbench.cli.check_fmu", "inspect, validate and briefly simulate any FMU"),
    "export-estimator": ("testbench.cli.export_estimator", "export an estimator of a run as a co-simulation FMU"),
    "run": ("testbench.cli.run", "run a MiL campaign and write its report"),
    "report": ("testbench.cli.report", "(re)build the HTML report of a run directory"),
    "compare": ("testbench.cli.compare", "compare a run with a baseline run: regressions per cell, page, JUnit"),
}


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """Parser with every subcommand listed; only ``command``'s module is imported."""
    parser = argparse.ArgumentParser(
        prog="fxbench",
        description="fxbench: model-in-the-loop testbench for longitudinal tire force estimation.",
    )
    parser.add_argument("--version", action="version", version=f"fxbench {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module_name, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if name == command:
            module = importlib.import_module(module_name)
            module.configure_parser(p)
            p.set_defaults(_module=module)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    command = next((a for a in argv if not a.startswith("-")), None)
    parser = build_parser(command if command in COMMANDS else None)
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    try:
        return int(args._module.main(args) or 0)
    except KeyboardInterrupt:
        print(f"fxbench {args.command}: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:
        if exc.errno in ENVIRONMENT_ERRNOS:
            return _environment_error(args.command, exc)
        return _internal_error(args.command, exc)
    except Exception as exc:  # the last guard: a bug is reported in one line, not a traceback
        return _internal_error(args.command, exc)


#: errors of the machine, not of fxbench: a full disk or quota, a file too large, a read-only
#: or forbidden place (a user error, exit 2, naming the file where the error does)
ENVIRONMENT_ERRNOS = frozenset(
    getattr(errno, name) for name in ("ENOSPC", "EFBIG", "EDQUOT", "EROFS", "EACCES", "EPERM") if hasattr(errno, name)
)


def _environment_error(command: str, exc: OSError) -> int:
    """One line: what the system refused, and the file when the error names one."""
    where = f": {exc.filename}" if exc.filename else " (the file is not named by the system)"
    print(
        f"fxbench {command}: error: {exc.strerror or exc}{where}; free space or choose a writable place",
        file=sys.stderr,
    )
    return 2


#: exit status of an error of fxbench itself (a bug), not of its input
INTERNAL_ERROR = 3


def _internal_error(command: str, exc: Exception) -> int:
    """One line on stderr naming the error and where its traceback was written."""
    text = traceback.format_exc()
    if os.environ.get("FXBENCH_TRACEBACK"):
        sys.stderr.write(text)
        where = "traceback above"
    else:
        try:
            fd, path = tempfile.mkstemp(prefix=f"fxbench-{command}-", suffix=".traceback.txt")
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                fh.write(text)
            where = f"traceback in {path}"
        except OSError:
            where = "FXBENCH_TRACEBACK=1 shows the traceback"
    msg = " ".join(str(exc).split())
    msg = msg if len(msg) <= 300 else msg[:297] + "..."
    print(
        f"fxbench {command}: internal error: {type(exc).__name__}: {msg} ({where}; please report it)", file=sys.stderr
    )
    return INTERNAL_ERROR
