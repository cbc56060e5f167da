"""``fxbench export-estimator RUN_DIR --method METHOD``: one estimator of a run as an FMU.

Exit status: 0 written and valid; 1 the FMU could not be built or fmpy's validator found
problems; 2 a user error (no such run, method, case, wheel; an estimator without a fixed model).
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from ..estimator_fmu.build import EstimatorFmuError, build_fmu
from ..estimator_fmu.model import KINDS
from ..estimator_fmu.record import Selected, SelectionError, select_model
from ..rundir import RunDirError

__all__ = ["configure_parser", "main", "default_path"]

EPILOG = """\
The FMU reproduces the estimator exactly as the run tuned and identified it: one co-simulation
step of the run's sample time is one sample (inputs U [V], i [A], w [rad/s]; output Fx_hat [N]);
its model, gains and initial state are tunable parameters. It carries its C sources and a
Linux binary and needs no Python. Online-adapting estimators (mode 3) are refused.

Default output: RUN_DIR/estimator_fmus/<method>__<case>[__<variant>][__r<repeat>]__<wheel>.fmu (FMI 3.0),
RUN_DIR/estimator_fmus/fmi2/... (FMI 2.0). The path is printed on the last line.

exit status: 0 written and valid; 1 build failure or validation problems; 2 user error.
"""


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``fxbench export-estimator``."""
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = EPILOG
    parser.add_argument("run_dir", metavar="RUN_DIR", help="run directory written by 'fxbench run'")
    parser.add_argument("--method", required=True, help="method id, e.g. pio_model, kalman, csir")
    parser.add_argument(
        "--case", default=None, help="disturbance case whose tuning to export (default: the run's first)"
    )
    parser.add_argument("--variant", default=None, help="plant variant (default: nominal)")
    parser.add_argument(
        "--repeat", type=int, default=None, help="repeat of the cell, when the run has several (default: 0)"
    )
    parser.add_argument("--wheel", default=None, help="wheel FL, FR, RL or RR (default: FL)")
    parser.add_argument(
        "--manoeuvre", default=None, help="validation manoeuvre, when the manoeuvres' estimators differ"
    )
    parser.add_argument("--fmi-version", choices=("3.0", "2.0"), default="3.0")
    parser.add_argument(
        "--out", metavar="PATH", default=None, help="the .fmu file to write, or a folder for the default name"
    )


def _name_parts(method: str, sel: Selected) -> list[str]:
    """method, case, variant (unless nominal), ``r<repeat>`` (unless 0), wheel of the selection."""
    variant = [sel.variant] if sel.variant != "nominal" else []
    return [method, sel.case] + variant + ([f"r{sel.repeat}"] if sel.repeat else []) + [sel.wheel]


def default_path(run_dir: Path, method: str, sel: Selected, fmi_version: str) -> Path:
    """``RUN_DIR/estimator_fmus/[fmi2/]<method>__<case>[__<variant>][__r<repeat>]__<wheel>.fmu``
    for the selected model ``sel`` (:func:`~testbench.estimator_fmu.record.select_model`)."""
    parts = _name_parts(method, sel)
    folder = run_dir / "estimator_fmus"
    if fmi_version == "2.0":
        folder = folder / "fmi2"
    return folder / ("__".join(parts) + ".fmu")


def _error(msg: str, code: int = 2) -> int:
    print(f"fxbench export-estimator: error: {msg}", file=sys.stderr)
    return code


def main(args: argparse.Namespace) -> int:
    """Export the selected estimator; returns the exit status."""
    from fmpy.validation import validate_fmu

    try:
        sel = select_model(
            args.run_dir,
            args.method,
            case=args.case,
            variant=args.variant,
            wheel=args.wheel,
            manoeuvre=args.manoeuvre,
            repeat=args.repeat,
        )
    except (RunDirError, SelectionError) as exc:
        return _error(str(exc))
    name = default_path(Path(args.run_dir), args.method, sel, args.fmi_version)
    out = name
    if args.out is not None:
        out = Path(args.out)
        if out.is_dir() or args.out.endswith(("/", "\\")):
            out = out / name.name
        elif out.suffix != ".fmu":
            return _error(f"--out {args.out!r}: expected a .fmu file name or a folder")
    blocking = next((p for p in out.parents if p.exists() and not p.is_dir()), None)
    if blocking is not None:
        return _error(
            f"{blocking} is a file, not a folder: cannot write {out} there (move the file away or give --out)"
        )
    if out.is_dir():
        return _error(f"{out} is a folder: cannot write the FMU there (give --out)")
    ident = re.sub(r"\W", "_", "_".join(["fxbench"] + _name_parts(args.method, sel)))
    model = sel.model
    kind = KINDS[model.kind]
    text = (
        f"fxbench estimator {model.method} ({kind.summary}), tuned and identified in run "
        f"{Path(model.info['run_dir']).name}, case {sel.case}, variant {sel.variant}, "
        f"wheel {sel.wheel}"
    )
    try:
        build_fmu(model, out, args.fmi_version, model_identifier=ident, description=text)
    except EstimatorFmuError as exc:
        return _error(str(exc), 1)
    problems = validate_fmu(str(out))
    print(f"{model.method}, case {sel.case}, variant {sel.variant}, wheel {sel.wheel} (from {', '.join(sel.cells)})")
    print(f"  {kind.name}: {kind.summary}")
    print(
        f"  FMI {args.fmi_version} Co-Simulation, step Ts = {model.Ts:g} s; inputs U [V], "
        f"i [A], w [rad/s]; output Fx_hat [N]; {len(model.flat_parameters())} tunable "
        "parameters"
    )
    print(f"  fmpy validation: {len(problems)} problem(s)")
    for p in problems:
        print(f"    {p}")
    print(out)
    return 1 if problems else 0
