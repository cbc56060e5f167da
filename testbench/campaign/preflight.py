"""Checks of a campaign before its first cell runs, and before its run directory is made.

What a cell would otherwise find after minutes (or after every other cell ran) is found here,
all at once, as a :class:`~testbench.campaign.runner.CampaignError` (``fxbench run`` exits 2):

* every plant FMU is a readable FMU with a binary for this machine, its signal mapping loads and
  covers every signal the loop reads and the drivers set, the scenarios' ``[plant_parameters]``
  are parameters of the FMU with valid values, the model-based methods find their EDWM
  parameters (:meth:`testbench.plant.Plant.inspect`: no native code runs);
* the campaign has cells (cases, manoeuvres and methods are not empty);
* every cell's traces fit in this machine's memory (samples times trace columns);
* both ends of every method's search space build its method (:func:`estimators.hyperparameters.check_hyperparameters`
  on the nominal model), and the identified methods run their validation cells at the sample
  time they were identified at.

Scenario timing (``score_from`` within every run, ``dt`` below the run length) is checked when
the scenario is read (:mod:`testbench.scenarios`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

from estimators.hyperparameters import check_hyperparameters
from estimators.registry import IDENTIFIED_METHODS, METHODS
from estimators.validation import format_bytes, machine_memory

from ..scenarios import Scenario
from ..sim.loop import CellError, SignalLayout, check_scenario_signals
from .cell_task import CellTask
from .config import CampaignConfig
from .methods import nominal_params, split_hyper
from .search_space import SpaceError, check_space, hyperparameters

__all__ = ["PreflightError", "check_config", "check_plants", "check_tasks", "trace_bytes"]

#: copies of a cell's traces alive at once (the loop's arrays, the table, its Parquet buffer)
TRACE_COPIES = 3


class PreflightError(ValueError):
    """The campaign cannot run as configured (every problem listed, one per line)."""

    def __init__(self, problems: list[str]) -> None:
        super().__init__("the campaign cannot run:\n  " + "\n  ".join(problems))
        self.problems = problems


def _source(cfg: CampaignConfig) -> str:
    return str(cfg.source) if cfg.source is not None else "the built-in configuration"


def _one_line(exc: BaseException) -> str:
    return " ".join(part.strip() for part in str(exc).splitlines() if part.strip())


def check_plants(cfg: CampaignConfig, fmus: Mapping[str, Mapping[str, Any]]) -> None:
    """The plant FMUs, their signal maps and the scenarios' parameters (no binary is loaded).

    Raises
    ------
    PreflightError
    """
    from ..plant import Plant

    problems: list[str] = []
    seen: set[tuple] = set()
    for scen in (cfg.identification, *cfg.manoeuvres):
        fmu = fmus[scen.plant]
        key = (
            fmu["path"],
            fmu.get("signals"),
            tuple(sorted(scen.plant_parameters.items())),
            scen.kind,
            tuple(scen.segments),
        )
        if key in seen:
            continue
        seen.add(key)
        where = f"scenario {scen.name!r} ({scen.source}), plant {scen.plant}"
        try:
            _, smap = Plant.inspect(fmu["path"], fmu.get("signals"), scen.plant_parameters, solver=cfg.solver)
        except ValueError as exc:  # FMUFileError, MappingError, ParameterError
            problems.append(f"{where}: {_one_line(exc)}")
            continue
        try:
            check_scenario_signals(scen, smap.input_signals, smap.output_signals)
        except CellError as exc:
            problems.append(_one_line(exc))
        try:
            nominal_params(fmu["path"], scen.plant_parameters)
        except ValueError as exc:
            problems.append(f"{where}: {_one_line(exc)}")
    if problems:
        raise PreflightError(problems)


def trace_bytes(scenario: Scenario, methods: tuple[str, ...]) -> int:
    """Memory a cell's traces take while it runs [bytes] (all runs, every trace column)."""
    columns = len(SignalLayout.of(scenario).columns(methods)) + 2  # segment, scored
    samples = sum(scenario.samples(seg) for seg in scenario.segments)
    return 8 * samples * columns * TRACE_COPIES


def check_config(cfg: CampaignConfig) -> None:
    """Cells to run, their sizes and the identified methods' sample time (before any FMU or
    driver is touched: a run of 1e9 s would already fill the memory building its driver).

    Raises
    ------
    PreflightError
    """
    problems: list[str] = []
    src = _source(cfg)
    for key, values in (("cases", cfg.cases), ("manoeuvres", cfg.manoeuvres), ("methods", cfg.methods)):
        if not values:
            problems.append(f"{src} [campaign].{key}: needs at least one entry (the campaign would run nothing)")
    memory = machine_memory()
    for scen in (cfg.identification, *cfg.manoeuvres):
        need = trace_bytes(scen, cfg.methods)
        if memory is not None and need > memory:
            samples = sum(scen.samples(seg) for seg in scen.segments)
            problems.append(
                f"{scen.source} [scenario]: a cell of {scen.name!r} has {samples:,} samples "
                f"({scen.duration:g} s at dt = {scen.dt:g} s) and its traces would need "
                f"{format_bytes(need)}, more than this machine has ({format_bytes(memory)}); "
                "shorten the runs or raise dt"
            )
    for scen in (cfg.identification, *cfg.manoeuvres):
        for table, obj in (
            ("driver", scen.driver),
            ("steering", scen.steering),
            ("sensors", scen.sensors),
            ("scenario", scen.dt),
            ("plant_parameters", scen.plant_parameters),
        ):
            bad = _non_finite(obj, "")
            if bad:
                problems.append(
                    f"{scen.source} [{table}]: non-finite value(s) (NaN or inf) in {', '.join(bad)}; "
                    "every time, speed, angle and parameter must be a finite number"
                )
    identified = [m for m in cfg.methods if m in IDENTIFIED_METHODS]
    for scen in cfg.manoeuvres:
        if identified and scen.dt != cfg.identification.dt:
            problems.append(
                f"{scen.source} [scenario].dt: {scen.dt:g} s differs from the identification "
                f"scenario's {cfg.identification.dt:g} s ({cfg.identification.source}); the "
                f"identified methods {identified} run at the sample time they were identified at"
            )
    if problems:
        raise PreflightError(problems)


def _non_finite(obj: Any, key: str, depth: int = 0) -> list[str]:
    """The keys (dotted, ``[i]`` for list entries) of the non-finite floats in a scenario's
    table (a dataclass, a mapping, a sequence or a number); a NaN in a ``speed_profile`` passed
    the scenario's reader and failed every cell ("cannot convert float NaN to integer")."""
    if depth > 6 or obj is None or isinstance(obj, (bool, str)):
        return []
    if isinstance(obj, float):
        return [] if math.isfinite(obj) else [key or "value"]
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        out: list[str] = []
        for f in dataclasses.fields(obj):
            if not f.name.startswith("_"):
                out += _non_finite(getattr(obj, f.name), f"{key}.{f.name}" if key else f.name, depth + 1)
        return out
    if isinstance(obj, Mapping):
        return [k for name, v in obj.items() for k in _non_finite(v, f"{key}.{name}" if key else str(name), depth + 1)]
    if isinstance(obj, (list, tuple)):
        return [k for i, v in enumerate(obj) for k in _non_finite(v, f"{key}[{i}]", depth + 1)]
    return []


def check_tasks(cfg: CampaignConfig, tasks: Mapping[str, CellTask]) -> None:
    """Both ends of every search space build their method (on the nominal model of the identification
    scenario's plant), and every plant variant's parameters are valid for its FMU.

    Raises
    ------
    PreflightError
    """
    from ..plant import Plant

    ident = next((t for t in tasks.values() if t.kind == "identification"), None)
    problems = _grid_problems(cfg, ident) if ident is not None else []
    seen: set[tuple] = set()
    for task in tasks.values():
        params = task.plant_parameters
        if not params or params == task.scenario.plant_parameters:
            continue
        key = (task.fmu_path, task.signals, tuple(sorted(params.items())))
        if key in seen:
            continue
        seen.add(key)
        try:
            Plant.inspect(task.fmu_path, task.signals, params, solver=cfg.solver)
        except ValueError as exc:
            problems.append(f"plant variant {task.variant!r} of scenario {task.scenario.name!r}: {_one_line(exc)}")
    if problems:
        raise PreflightError(problems)


def _grid_problems(cfg: CampaignConfig, task: CellTask) -> list[str]:
    """The ends of every method's search space (every knob at its low end, then at its high
    end), built on the nominal model; a measurement noise ``"from_data"`` is estimated when
    the cell runs and checked here with a stand-in."""
    out = []
    for method in task.methods:
        if method not in METHODS:  # an external estimator FMU: checked when it is loaded
            continue
        spec = task.spaces.get(method, {"space": {}, "fixed": {}})
        try:
            knobs = check_space(method, spec["space"])
        except SpaceError as exc:
            out.append(f"{_source(cfg)} [tuning.space.{method}]: {_one_line(exc)}")
            continue
        fixed = dict(spec["fixed"])
        if fixed.get("meas_std") == "from_data":
            fixed["meas_std"] = (1.0, 1.0)
        for end in ("low", "high"):
            values = {k: kn.value(0.0 if end == "low" else 1.0) for k, kn in knobs.items()}
            point = hyperparameters(method, values, fixed, task.scenario.dt)
            ident_kw, est_kw = split_hyper(method, point)
            try:
                check_hyperparameters(method, task.scenario.dt, task.params, ident_kw, est_kw)
            except (ValueError, RuntimeError) as exc:
                out.append(f"{_source(cfg)} [tuning] {method}, every knob at its {end} end {values}: {_one_line(exc)}")
            if not knobs:
                break
    return out
