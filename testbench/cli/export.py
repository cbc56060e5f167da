"""``fxbench export [MODEL ...] [--backend casadi|openmodelica] [--out DIR] [--fmi-version V]``."""

from __future__ import annotations

import argparse
import sys
import time

from ..exporter.api import BACKENDS, MODELS, export_model
from ..exporter.errors import ExportError, ModelicaSourceError


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``fxbench export`` to ``parser``."""
    parser.add_argument(
        "models", nargs="*", metavar="MODEL", help=f"models to export (default: all of {', '.join(MODELS)})"
    )
    parser.add_argument(
        "--backend",
        choices=BACKENDS,
        default="casadi",
        help="casadi: pymoca + casadi, FMI 3.0 ME + CS (default); openmodelica: omc through OMPython, FMI 2.0 ME + CS",
    )
    parser.add_argument(
        "--out",
        metavar="DIR",
        default=None,
        help="output folder (default: fmu/ of a clone; an installed wheel: the "
        "package folder, or ~/.cache/fxbench/fmu when it is not writable)",
    )
    parser.add_argument(
        "--modelica-dir",
        metavar="DIR",
        default=None,
        help="folder with the Modelica sources (default: modelica/ of a clone, or the copy a wheel ships)",
    )
    parser.add_argument(
        "--fmi-version",
        choices=("3.0", "2.0"),
        default=None,
        help="FMI version (casadi backend: 3.0, default, into DIR; or 2.0 through the "
        "FMI 2 wrapper, into DIR/fmi2/, the FMI 3.0 file kept beside it)",
    )


def main(args: argparse.Namespace) -> int:
    """Export the requested models; exit 2 for an unknown model or missing Modelica sources,
    1 when an export failed."""
    models = args.models or list(MODELS)
    unknown = [m for m in models if m not in MODELS]
    if unknown:
        print(
            f"fxbench export: error: unknown model(s) {', '.join(unknown)}; known models: {', '.join(MODELS)}",
            file=sys.stderr,
        )
        return 2
    for name in models:
        t0 = time.perf_counter()
        try:
            path = export_model(
                name,
                out_dir=args.out,
                backend=args.backend,
                fmi_version=args.fmi_version,
                modelica_dir=args.modelica_dir,
            )
        except ExportError as exc:
            print(f"fxbench export: error: {name}: {exc}", file=sys.stderr)
            return 2 if isinstance(exc, ModelicaSourceError) else 1
        print(f"{path}  ({time.perf_counter() - t0:.1f} s)")
    return 0
