"""What :meth:`testbench.plant.Plant.from_fmu` checks before it loads an FMU's binary: the
options, the interface the solver asks for, a binary for this platform, the signal map and the
start values (no native code runs; :meth:`~testbench.plant.Plant.inspect`)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from testbench.plant.errors import FMUFileError
from testbench.plant.fmu_file import choose_interface, read_fmu_description, require_binary
from testbench.plant.integrators import ME_SOLVERS
from testbench.plant.parameters import validate_start_values
from testbench.plant.signal_map import SignalMap, default_map, load_mapping, resolve

__all__ = ["SOLVERS", "PlantOptions", "check_options", "inspect_fmu", "fmu_label", "interface_for_solver"]

SOLVERS = ME_SOLVERS + ("cs",)
"""``solver`` of :meth:`Plant.from_fmu`: an integrator of the plant for Model Exchange, or
``"cs"``: the FMU integrates itself (its Co-Simulation interface)."""


def inspect_fmu(
    path: Path,
    signals: SignalMap | str | Path | None,
    parameters: Mapping[str, Any] | None,
    interface: str | None,
    solver: str,
) -> tuple:
    """Model description, interface kind, signal map, resolved variables and start values of
    an FMU, checked without loading its binary (:meth:`Plant.inspect`)."""
    md = read_fmu_description(path)
    kind = choose_interface(md, interface_for_solver(solver, interface, md, path), path)
    iface = md.modelExchange if kind == "ModelExchange" else md.coSimulation
    require_binary(path, md, iface)
    if signals is None:
        smap = default_map(md)
    elif isinstance(signals, SignalMap):
        smap = signals
    else:
        smap = load_mapping(signals)
    variables = resolve(smap, md)
    return md, kind, smap, variables, validate_start_values(md, parameters or {}, fmu_label(path, md))


def fmu_label(path: Path, md: Any) -> str:
    """How messages name an FMU."""
    return f"FMU {path.name} ({md.modelName})"


@dataclass(frozen=True)
class PlantOptions:
    """Integration options of :meth:`Plant.from_fmu` (see there)."""

    solver: str
    rtol: float | None
    substeps: int
    max_num_steps: int
    directional_derivatives: bool


def check_options(opts: PlantOptions) -> None:
    """Raise ValueError for an unknown solver, substeps below 1 or rtol outside (0, 1)."""
    if opts.solver not in SOLVERS:
        raise ValueError(f"solver must be one of {', '.join(SOLVERS)}, got {opts.solver!r}")
    if not (isinstance(opts.substeps, int) and opts.substeps >= 1):
        raise ValueError(f"substeps must be an integer >= 1, got {opts.substeps!r}")
    if opts.rtol is not None and not (0.0 < opts.rtol < 1.0):
        raise ValueError(f"rtol must be in (0, 1), got {opts.rtol!r}")


def interface_for_solver(solver: str, interface: str | None, md: Any, path: Path) -> str | None:
    """The interface ``solver="cs"`` asks for (checked against ``interface`` and the FMU)."""
    if solver != "cs":
        return interface
    if interface is not None and interface.lower() not in ("cs", "cosimulation"):
        raise ValueError(
            f"solver 'cs' integrates inside the FMU (Co-Simulation); it contradicts interface={interface!r}"
        )
    if md.coSimulation is None:
        raise FMUFileError(
            f"{path}: solver 'cs' needs a Co-Simulation interface, and this FMU "
            f"has Model Exchange only; use solver 'cvode' (or 'rk4') for it"
        )
    return "CoSimulation"
