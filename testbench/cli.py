"""The ``fxbench`` command line: one subcommand per concern, each in its own module.

Each module named in :data:`COMMANDS` provides ``configure_parser(parser)`` and
``main(args) -> int``; this file only dispatches, and imports the module of the chosen
subcommand alone, so one subcommand's dependencies never break another.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from . import __version__

#: subcommand -> (module implementing it, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "export": ("testbench.exporter.cli", "build plant FMUs from the Modelica sources"),
    "check-fmu": ("testbench.plant.check_fmu", "inspect, validate and briefly simulate any FMU"),
    "export-estimator": ("testbench.estimator_fmu.cli",
                         "export an estimator of a run as a co-simulation FMU"),
    "run": ("testbench.run_command", "run a MiL campaign and write its report"),
    "report": ("testbench.report.cli", "(re)build the HTML report of a run directory"),
    "compare": ("testbench.report.baseline_cli",
                "compare a run with a baseline run: regressions per cell, page, JUnit"),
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
    return int(args._module.main(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
