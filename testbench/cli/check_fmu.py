"""``fxbench check-fmu PATH``: inspect, validate and briefly simulate any FMU.

Prints the FMI version, interfaces (Model Exchange / Co-Simulation), platforms with binaries,
the inputs, outputs and parameters (name, type with array dimensions, unit, start), the
problems found by ``fmpy.validation.validate_fmu``, for our own FMUs whether they are stale
against ``modelica/``, and a short lockstep simulation through :class:`testbench.plant.Plant`
with a table of the outputs.  The simulation runs in a child process
(:mod:`testbench.plant.isolation`): a crash of the FMU's native code, or a run longer than
``--timeout``, is reported as a failure of that FMU; more than :data:`MAX_STEPS` steps are
refused before anything runs.

Exit status: 0 when everything checked out; 1 when the FMU was read but has problems
(validation problems, stale, no binary for this platform, the simulation failed, crashed or
timed out); 2 when it cannot be checked at all (file missing, not an FMU, bad mapping file,
bad options).
"""

from __future__ import annotations

import argparse
import io
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, TextIO

from testbench.plant.errors import (
    FMUFileError,
    FMUPlatformError,
    ParameterError,
    PlantError,
)
from testbench.plant.fmu_file import binary_platforms, read_fmu_description
from testbench.plant.inspection import SOLVERS
from testbench.plant.isolation import IsolationTimeout, run_isolated
from testbench.plant.lockstep import Plant
from testbench.plant.signal_map import (
    MappingError,
    SignalMap,
    default_map,
    identity_map,
    load_mapping,
    plant_kind_of,
    resolve,
)
from testbench.plant.variables import dimensions, n_elements

DEFAULT_STOP_TIME = 0.1  # s, unless the FMU's default experiment stops earlier
DEFAULT_STEP = 1e-3  # s, unless the FMU's default experiment says otherwise
TABLE_COLUMNS = 6
MAX_STEPS = 1_000_000  # steps of the test simulation: a check, not a simulation tool
DEFAULT_TIMEOUT = 120.0  # s of wall clock for the test simulation


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``fxbench check-fmu``."""
    parser.add_argument("path", type=Path, metavar="PATH", help="the .fmu file")
    parser.add_argument(
        "--mapping", type=Path, metavar="TOML", help="signal mapping file for a third-party FMU (docs/fmu-exchange.md)"
    )
    parser.add_argument(
        "--stop-time",
        type=float,
        metavar="S",
        default=None,
        help=f"length of the test simulation [s] (default {DEFAULT_STOP_TIME}, "
        "or the FMU's default stop time if shorter)",
    )
    parser.add_argument(
        "--step",
        type=float,
        metavar="S",
        default=None,
        help=f"lockstep sample time [s] (default: the FMU's default step size, else {DEFAULT_STEP})",
    )
    parser.add_argument(
        "--solver", choices=SOLVERS, default="cvode", help="integrator for Model Exchange (default cvode)"
    )
    parser.add_argument(
        "--interface",
        choices=("me", "cs"),
        default=None,
        help="interface to simulate when the FMU has both (default me)",
    )
    parser.add_argument(
        "--input",
        action="append",
        default=[],
        metavar="SIGNAL=VALUE",
        help="hold an input signal at VALUE during the test simulation (repeatable; default: the FMU's start values)",
    )
    parser.add_argument(
        "--timeout",
        type=float,
        metavar="S",
        default=DEFAULT_TIMEOUT,
        help="wall-clock limit of the test simulation [s] (default "
        f"{DEFAULT_TIMEOUT:g}); it runs in a child process, so a crash or "
        "hang of the FMU's binary is reported, not fatal",
    )
    parser.add_argument("--no-simulate", action="store_true", help="skip the test simulation")


def _parse_inputs(items: list[str]) -> dict[str, float]:
    values = {}
    for item in items:
        name, sep, value = item.partition("=")
        try:
            if not sep or not name.strip():
                raise ValueError
            values[name.strip()] = float(value)
        except ValueError:
            raise ValueError(f"--input expects SIGNAL=VALUE with a number, got {item!r}") from None
    return values


def _fmt(value: Any) -> str:
    if value is None:
        return "-"
    try:
        x = float(value)
    except (TypeError, ValueError):
        return str(value)
    return f"{x:.6g}"


def _table(rows: list[list[str]], out: TextIO, indent: str = "  ") -> None:
    if not rows:
        return
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    for r in rows:
        print(indent + "  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip(), file=out)


def _type(v: Any) -> str:
    """The type, with the dimensions of an array (``Float64[3x2]``)."""
    dims = dimensions(v)
    return f"{v.type}[{'x'.join(map(str, dims))}]" if dims else str(v.type)


def _fmt_start(v: Any, most: int = 6) -> str:
    """The start value; for an array its elements (the first ``most``, then their count)."""
    if not dimensions(v) or v.start is None:
        return _fmt(v.start)
    parts = str(v.start).split()
    shown = " ".join(_fmt(x) for x in parts[:most])
    return shown + (f" ... ({len(parts)} values)" if len(parts) > most else "")


def _variables(md: Any, causality: str) -> list[Any]:
    return [v for v in md.modelVariables if v.causality == causality]


def _unit(v: Any) -> str:
    if v.unit:
        return v.unit
    if v.declaredType is not None and getattr(v.declaredType, "unit", None):
        return v.declaredType.unit
    return ""


def _describe(md: Any, path: Path, out: TextIO) -> None:
    interfaces = [
        n for n, a in (("Model Exchange", md.modelExchange), ("Co-Simulation", md.coSimulation)) if a is not None
    ]
    if getattr(md, "scheduledExecution", None) is not None:
        interfaces.append(
            "Scheduled Execution"
            + (
                ""
                if interfaces
                else " only (fxbench steps Model Exchange and Co-Simulation FMUs: this one "
                "cannot run as a plant or an estimator)"
            )
        )
    print(f"FMU            {path}", file=out)
    print(f"Model          {md.modelName}" + (f"  ({md.description})" if md.description else ""), file=out)
    print(f"FMI version    {md.fmiVersion}", file=out)
    print(f"Interfaces     {', '.join(interfaces) or 'none'}", file=out)
    print(f"Platforms      {', '.join(binary_platforms(path)) or 'none'}", file=out)
    print(
        f"Generated by   {md.generationTool or '-'}"
        + (f", {md.generationDateAndTime}" if md.generationDateAndTime else ""),
        file=out,
    )
    nx = sum(n_elements(d.variable) for d in md.derivatives)
    arrays = sum(1 for d in md.derivatives if dimensions(d.variable))
    in_arrays = (
        (
            f" ({sum(n_elements(d.variable) for d in md.derivatives if dimensions(d.variable))} "
            f"of them in {arrays} array variable{'s' if arrays > 1 else ''})"
        )
        if arrays
        else ""
    )
    print(f"States         {nx} continuous{in_arrays}, {md.numberOfEventIndicators or 0} event indicators", file=out)
    for title, causality in (("Inputs", "input"), ("Outputs", "output"), ("Parameters", "parameter")):
        vs = _variables(md, causality)
        n = sum(n_elements(v) for v in vs)
        count = f"{len(vs)}, {n} elements" if n != len(vs) else f"{len(vs)}"
        print(f"\n{title} ({count})", file=out)
        rows = [["name", "type", "unit", "start", "description"]]
        rows += [[v.name, _type(v), _unit(v) or "-", _fmt_start(v), v.description or ""] for v in vs]
        if vs:
            _table(rows, out)


def _staleness(path: Path) -> tuple[str, bool]:
    """(line to print, stale?) for our FMUs; ('', False) for anyone else's."""
    from testbench.exporter import ModelicaSourceError, fmu_metadata, fmu_source_hash, is_stale

    try:
        meta = fmu_metadata(path)
    except Exception:  # noqa: BLE001 - the exporter's own file errors; zip checked already
        return "", False
    if not meta:
        return "", False
    digest = fmu_source_hash(path) or "none recorded"
    try:
        stale = is_stale(path)
    except ModelicaSourceError as exc:  # no modelica/ to compare with: not checked, not stale
        return f"Modelica hash  {digest[:16]}... not checked: {exc}", False
    verdict = (
        ("STALE: built from other Modelica sources or another exporter version; rebuild with `fxbench export`")
        if stale
        else "up to date with modelica/"
    )
    return f"Modelica hash  {digest[:16]}... {verdict}", stale


def _signal_map(md: Any, mapping: Path | None) -> tuple[SignalMap, str]:
    if mapping is not None:
        smap = load_mapping(mapping)
        return smap, f"mapping file {mapping}"
    if plant_kind_of(md.modelName):
        return default_map(md), f"built-in map of {plant_kind_of(md.modelName)}"
    if str(md.generationTool or "").startswith("fxbench"):  # e.g. an exported estimator
        return identity_map(md), (
            "none (an FMU generated by fxbench, not a plant: simulating its own inputs and outputs)"
        )
    return identity_map(md), "none (third-party FMU: simulating its own inputs and outputs)"


def _plan(md: Any, args: argparse.Namespace) -> tuple[float, int]:
    """(step [s], number of steps) of the test simulation.

    Raises
    ------
    ValueError
        A non-positive step or stop time, or more than :data:`MAX_STEPS` steps (naming the
        options to change).
    """
    de = md.defaultExperiment
    step = args.step or (de.stepSize if de and de.stepSize else None) or DEFAULT_STEP
    stop = args.stop_time
    if stop is None:
        stop = DEFAULT_STOP_TIME
        if de and de.stopTime and float(de.stopTime) > 0:
            stop = min(stop, float(de.stopTime))
    step, stop = float(step), float(stop)
    if not (step > 0 and math.isfinite(step)) or not (stop > 0 and math.isfinite(stop)):
        raise ValueError(f"--step and --stop-time must be positive seconds, got {step} and {stop}")
    n = stop / step
    if n > MAX_STEPS:
        raise ValueError(
            f"--stop-time {stop:g} s at --step {step:g} s is {n:.3g} steps; the test simulation "
            f"of check-fmu takes at most {MAX_STEPS:,} (lower --stop-time or raise --step)"
        )
    return step, max(1, int(round(n)))


class UnknownInputError(ValueError):
    """``--input`` names a signal the FMU does not have as an input (a usage error, exit 2)."""


def _simulate(
    path: Path, smap: SignalMap, args: argparse.Namespace, step: float, n: int, emit: Callable[[str], None]
) -> None:
    """The test simulation (run in a child process by :func:`_simulate_isolated`)."""
    inputs = _parse_inputs(args.input)
    with Plant.from_fmu(path, signals=smap, solver=args.solver, interface=args.interface) as plant:
        unknown = [k for k in inputs if k not in plant.input_names]
        if unknown:
            raise UnknownInputError(
                f"--input: {', '.join(unknown)} not an input signal; inputs "
                f"are {', '.join(plant.input_names) or 'none'}"
            )
        plant.reset(0.0, inputs=inputs)
        solver = f", solver {plant.solver}" if plant.solver else ""
        held = ", ".join(f"{k}={v:g}" for k, v in inputs.items()) or "their start values"
        emit(f"\nSimulation ({plant.interface}{solver}, {n} steps of {step:g} s, inputs held at {held})\n")
        marks = sorted({round(k * n / (TABLE_COLUMNS - 1)) for k in range(TABLE_COLUMNS)})
        columns = {0: plant.output_array()} if 0 in marks else {}
        for k in range(1, n + 1):
            plant.advance(step)
            if k in marks:
                columns[k] = plant.output_array()
        rows = [["signal"] + [f"t={k * step:.4g}" for k in columns]]
        for j, name in enumerate(plant.output_names):
            rows.append([name] + [_fmt(col[j]) for col in columns.values()])
        table = io.StringIO()
        _table(rows, table)
        emit(table.getvalue())
        bad = [
            name
            for j, name in enumerate(plant.output_names)
            if not all(math.isfinite(col[j]) for col in columns.values())
        ]
        if bad:
            raise PlantError(f"non-finite outputs in the simulation: {', '.join(bad)}")


def _simulate_isolated(path: Path, smap: SignalMap, args: argparse.Namespace, step: float, n: int, out: TextIO) -> None:
    """:func:`_simulate` in a child process: a crash of the FMU's native code or a run past
    ``--timeout`` is raised as a PlantError here instead of ending check-fmu."""

    def emit(text: str) -> None:
        out.write(text)
        out.flush()

    try:
        run_isolated(
            _simulate,
            (path, smap, args, step, n),
            timeout=args.timeout,
            what=f"the simulation of {path.name}",
            emit=emit,
        )
    except IsolationTimeout as exc:
        raise IsolationTimeout(f"{exc} (--timeout; or shorten --stop-time)") from None


def check(args: argparse.Namespace, out: TextIO | None = None, err: TextIO | None = None) -> int:
    """Run the checks, printing to ``out``/``err`` (default stdout/stderr); return the exit
    status (see the module docstring)."""
    from fmpy.validation import validate_fmu

    out = sys.stdout if out is None else out
    err = sys.stderr if err is None else err

    try:  # usage errors first, before any output
        _parse_inputs(args.input)
        for flag, value in (("--step", args.step), ("--stop-time", args.stop_time), ("--timeout", args.timeout)):
            if value is not None and not (value > 0 and math.isfinite(value)):
                raise ValueError(f"{flag} must be a positive number of seconds, got {value}")
    except ValueError as exc:
        print(f"error: {exc}", file=err)
        return 2

    path: Path = args.path
    try:
        md = read_fmu_description(path)
        step, n = _plan(md, args)
    except (FMUFileError, ValueError) as exc:
        print(f"error: {exc}", file=err)
        return 2
    _describe(md, path, out)
    problems = 0

    stale_line, stale = _staleness(path)
    if stale_line:
        print(f"\n{stale_line}", file=out)
    problems += stale

    try:
        smap, where = _signal_map(md, args.mapping)
        resolve(smap, md)
    except MappingError as exc:
        print(f"\nerror: {exc}", file=err)
        return 2
    print(f"\nSignal map     {where}", file=out)
    missing = smap.missing_signals()
    if missing:
        print(f"  not mapped (a run that needs one of them is refused): {', '.join(missing)}", file=out)

    try:
        found = validate_fmu(str(path))
    except Exception as exc:  # noqa: BLE001 - fmpy raises bare exceptions
        found = [f"validation could not run: {exc}"]
    print(f"\nValidation     {len(found)} problem(s)", file=out)
    for p in found:
        print(f"  - {p}", file=out)
    problems += len(found)

    if not args.no_simulate:
        try:
            _simulate_isolated(path, smap, args, step, n, out)
        except UnknownInputError as exc:
            print(f"\nerror: {exc}", file=err)
            return 2
        except FMUPlatformError as exc:
            print(f"\nerror: {exc}", file=err)
            return 1
        except (PlantError, ParameterError, MappingError, ValueError, FMUFileError) as exc:
            print(f"\nerror: simulation failed: {exc}", file=err)
            return 1
    if problems:
        print(f"\n{problems} problem(s) found", file=out)
        return 1
    print("\nOK", file=out)
    return 0


def main(args: argparse.Namespace) -> int:
    """Entry point of ``fxbench check-fmu``."""
    return check(args)


if __name__ == "__main__":  # python -m testbench.cli.check_fmu PATH ...
    _parser = argparse.ArgumentParser(prog="fxbench check-fmu", description=__doc__.splitlines()[0])
    configure_parser(_parser)
    sys.exit(main(_parser.parse_args()))
