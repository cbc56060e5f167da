"""Testbench signals bound to FMU variables: signal maps and mapping files.

The testbench speaks in the signal names of :mod:`testbench.signals` (``U_FL``, ``i_FL``,
``w_FL``, ``Fx_FL``, ``vx``, ...).  An FMU names its variables as its authoring tool pleases.
A :class:`SignalMap` joins the two:

* for our own FMUs (``Vehicle4WIDEV``, ``ChassisDynamometer``, ``ElectricDriveWheel``) the
  Modelica top-level variables carry exactly the signal names, so the built-in map
  (:func:`builtin_map`) is the identity over the declared signal list of the model;
* for a third-party FMU a small TOML file (:func:`load_mapping`, format in
  ``docs/fmu-exchange.md``) names the FMU variable behind each signal, optionally with a
  scale and an offset: ``signal = scale * variable + offset``.

A binding names a scalar variable or one element of an FMI 3.0 array variable (``y[2]``,
``A[1,2]``: 1-based, row-major; :mod:`testbench.plant.variables`).

:func:`resolve` checks a map against an FMU's model description and reports every missing or
mistyped variable at once, each with its closest matches.  This module reads TOML and no FMU
binaries; the model description comes from the caller (``fmpy.read_model_description``).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any

from pydantic import AfterValidator, Field

from testbench.plant.variables import element_names, n_elements, split_element
from testbench.schema import Table, choice, close_matches, matching, nonzero, raise_problems, shorthand, validated
from testbench.signals import PLANT_SIGNALS
from testbench.tomlfile import read_toml

_SIGNAL_NAME = r"[A-Za-z_][A-Za-z0-9_]*"
_REAL_TYPES = ("Real", "Float64", "Float32")


class MappingError(ValueError):
    """A signal map does not fit the FMU, or is malformed."""


class MappingFileError(MappingError):
    """A mapping file cannot be read: missing, not TOML, or with an invalid entry."""


@dataclass(frozen=True)
class SignalBinding:
    """One testbench signal bound to one FMU variable.

    The testbench value is ``scale * fmu_value + offset`` (for inputs the inverse is applied
    before the value is written to the FMU).

    Parameters
    ----------
    signal : str
        Testbench signal name, e.g. ``"U_FL"``.
    variable : str
        FMU variable name, e.g. ``"car.motorFL.v"``.
    scale : float
        Factor from FMU value to signal value [-]; nonzero.
    offset : float
        Offset added after scaling, in the signal's unit.
    """

    signal: str
    variable: str
    scale: float = 1.0
    offset: float = 0.0

    @property
    def is_identity(self) -> bool:
        """True when the value passes unchanged (scale 1, offset 0)."""
        return self.scale == 1.0 and self.offset == 0.0


@dataclass(frozen=True)
class SignalMap:
    """Inputs and outputs of a plant as testbench signals bound to FMU variables.

    Parameters
    ----------
    inputs, outputs : tuple of SignalBinding
        In the order the plant reports them.
    plant_kind : str or None
        Which testbench plant this FMU stands for (a key of :data:`PLANT_SIGNALS`), if known.
    source : str
        Where the map came from (``"built-in"`` or the mapping file path), for messages.
    """

    inputs: tuple[SignalBinding, ...]
    outputs: tuple[SignalBinding, ...]
    plant_kind: str | None = None
    source: str = "built-in"
    model: str | None = field(default=None)

    @property
    def input_signals(self) -> tuple[str, ...]:
        """Names of the input signals, in order."""
        return tuple(b.signal for b in self.inputs)

    @property
    def output_signals(self) -> tuple[str, ...]:
        """Names of the output signals, in order."""
        return tuple(b.signal for b in self.outputs)

    def missing_signals(self) -> tuple[str, ...]:
        """Signals the declared plant kind has but this map does not provide."""
        if self.plant_kind is None:
            return ()
        ins, outs = PLANT_SIGNALS[self.plant_kind]
        have = set(self.input_signals) | set(self.output_signals)
        return tuple(s for s in ins + outs if s not in have)


def _suggest(name: str, candidates: Iterable[str]) -> str:
    found = close_matches(name, candidates, n=5, parts=True)
    return f" Close matches: {', '.join(found)}." if found else " No close match."


def plant_kind_of(model_name: str | None) -> str | None:
    """Our plant kind for an FMU's ``modelName`` (``FxBench.Vehicle4WIDEV`` or bare), else None."""
    if not model_name:
        return None
    last = model_name.split(".")[-1]
    return last if last in PLANT_SIGNALS else None


def builtin_map(plant_kind: str) -> SignalMap:
    """The identity map over the declared signals of one of our plants.

    Parameters
    ----------
    plant_kind : str
        ``"Vehicle4WIDEV"``, ``"ChassisDynamometer"`` or ``"ElectricDriveWheel"``
        (a dotted Modelica name such as ``"FxBench.Vehicle4WIDEV"`` is accepted).

    Raises
    ------
    MappingError
        If the model is not one of ours.
    """
    kind = plant_kind_of(plant_kind)
    if kind is None:
        raise MappingError(
            f"no built-in signal map for model {plant_kind!r}; built-in maps exist for "
            f"{', '.join(PLANT_SIGNALS)}.{_suggest(str(plant_kind), PLANT_SIGNALS)} "
            "For a third-party FMU pass a mapping file (see docs/fmu-exchange.md)."
        )
    ins, outs = PLANT_SIGNALS[kind]
    return SignalMap(
        inputs=tuple(SignalBinding(s, s) for s in ins),
        outputs=tuple(SignalBinding(s, s) for s in outs),
        plant_kind=kind,
        source="built-in",
    )


class _Binding(Table):
    """One signal's FMU variable: ``signal = scale * variable + offset``."""

    variable: str = Field(..., min_length=1, description="the FMU variable name")
    scale: Annotated[float, AfterValidator(nonzero)] = 1.0
    offset: float = 0.0


_Bindings = dict[
    Annotated[str, matching(_SIGNAL_NAME, "a signal name (letters, digits, _; not starting with a digit)")],
    Annotated[
        _Binding,
        shorthand("variable", 'a variable name or a table { variable = "...", scale = 1.0, offset = 0.0 }'),
    ],
]


class _Meta(Table):
    """``[fmu]``: which testbench plant the FMU stands for, its expected ``modelName``."""

    plant: Annotated[str, choice(list(PLANT_SIGNALS), "plant")] | None = None
    model: str | None = None


class MappingTables(Table):
    """A signal mapping file (docs/fmu-exchange.md)."""

    fmu: _Meta = _Meta()
    inputs: _Bindings = Field({}, description="of signal = variable")
    outputs: _Bindings = Field({}, description="of signal = variable")


def load_mapping(
    path: str | Path, signals: tuple[tuple[str, ...], tuple[str, ...]] | None = None, what: str = ""
) -> SignalMap:
    """Read a third-party FMU's signal mapping from a TOML file.

    ``signals`` (inputs, outputs) are the signals a map of ``what`` may bind (an estimator
    FMU's: it names no plant); None: those of its ``[fmu] plant``, any without one.

    Format (see ``docs/fmu-exchange.md``)::

        [fmu]
        plant = "ElectricDriveWheel"   # optional: which testbench plant it stands for
        model = "MyWheel"              # optional: expected modelName of the FMU

        [inputs]
        U = "drive.v"
        Fx = { variable = "tire.F", scale = -1.0 }

        [outputs]
        i = "drive.i"
        w = { variable = "hub.rpm", scale = 0.10471975511965977 }

    Raises
    ------
    MappingFileError
        Missing or unreadable file, not UTF-8, TOML syntax error (with line and column,
        :func:`testbench.tomlfile.read_toml`), unknown section or key,
        bad value, a signal name not known for the declared plant kind, a duplicate signal.
    """
    path = Path(path)
    data = read_toml(path, MappingFileError, "mapping file")
    tables = validated(MappingTables, data, str(path), MappingFileError, "invalid signal mapping")
    problems: list[str] = []
    kind = tables.fmu.plant
    if signals is not None and kind is not None:
        problems.append(f"{path} [fmu].plant: {what}'s map names no plant, got {kind!r}")
    named = signals or (PLANT_SIGNALS[kind] if kind is not None else None)
    sections: dict[str, tuple[SignalBinding, ...]] = {}
    for section in ("inputs", "outputs"):
        table: dict[str, _Binding] = getattr(tables, section)
        allowed = named[0 if section == "inputs" else 1] if named is not None else table
        problems += [
            f"{path} [{section}].{signal}: not an {section[:-1]} signal of {what or kind}.{_suggest(signal, allowed)}"
            for signal in table
            if signal not in allowed
        ]
        sections[section] = tuple(SignalBinding(k, b.variable, b.scale, b.offset) for k, b in table.items())
    problems += [f"{path}: signal {s!r} is mapped twice" for s in sorted(set(tables.inputs) & set(tables.outputs))]
    if not sections["inputs"] and not sections["outputs"]:
        problems.append(f"{path}: maps no signal; add [inputs] and/or [outputs] entries")
    raise_problems(MappingFileError, "invalid signal mapping", problems)
    return SignalMap(
        inputs=sections["inputs"],
        outputs=sections["outputs"],
        plant_kind=kind,
        source=str(path),
        model=tables.fmu.model,
    )


def default_map(model_description: Any) -> SignalMap:
    """The built-in map for one of our FMUs, identified by its ``modelName``.

    Raises
    ------
    MappingError
        If the FMU is not one of ours (then a mapping file is needed).
    """
    name = getattr(model_description, "modelName", None)
    if name is None or plant_kind_of(name) is None:
        raise MappingError(
            f"FMU model {name!r} is not one of the fxbench plants "
            f"({', '.join(PLANT_SIGNALS)}); give a signal mapping file "
            "(TOML, see docs/fmu-exchange.md)"
        )
    return builtin_map(name)


@dataclass(frozen=True)
class VariableElement:
    """The FMU variable behind a binding, and which element of it (0 for a scalar).

    Attributes
    ----------
    variable : fmpy ModelVariable
    index : int
        Row-major, 0-based position of the element in the variable's values.
    """

    variable: Any
    index: int = 0


def identity_map(model_description: Any) -> SignalMap:
    """All real inputs and outputs of an FMU under their own names (for inspection).

    Used by ``fxbench check-fmu`` to simulate an FMU that has neither a built-in map nor a
    mapping file; signal names are then the FMU variable names, and every element of an array
    variable is a signal of its own (``y[1]``, ``y[2]``, ...).
    """
    ins: list[SignalBinding] = []
    outs: list[SignalBinding] = []
    for v in model_description.modelVariables:
        if v.type in _REAL_TYPES and v.type != "Float32" and v.causality in ("input", "output"):
            group = ins if v.causality == "input" else outs
            group.extend(SignalBinding(name, name) for name in element_names(v))
    return SignalMap(tuple(ins), tuple(outs), None, "the FMU's own inputs and outputs")


def resolve(signal_map: SignalMap, model_description: Any) -> dict[str, VariableElement]:
    """Look up the FMU variable of every binding; collect all problems into one error.

    Inputs must be variables with causality ``input``; outputs may be any real variable
    (output, local, state) of the FMU.  All variables must be real (FMI 2 ``Real``, FMI 3
    ``Float64``/``Float32``).  A binding names a scalar variable or one element of an FMI 3
    array variable, ``name[i]`` / ``name[i,j]`` with 1-based indices (row-major).

    Parameters
    ----------
    signal_map : SignalMap
    model_description : fmpy.model_description.ModelDescription

    Returns
    -------
    dict
        Bound name (``variable`` of the binding) -> :class:`VariableElement`.

    Raises
    ------
    MappingError
        Naming every missing, mistyped, wrong-causality or wrongly indexed variable with
        close matches.
    """
    variables = {v.name: v for v in model_description.modelVariables}
    problems: list[str] = []
    if signal_map.model is not None and signal_map.model != model_description.modelName:
        problems.append(
            f"mapping is for model {signal_map.model!r} but the FMU's modelName is {model_description.modelName!r}"
        )
    found: dict[str, VariableElement] = {}
    for section, bindings in (("inputs", signal_map.inputs), ("outputs", signal_map.outputs)):
        for b in bindings:
            ref = _resolve_binding(section, b, variables)
            if isinstance(ref, str):
                problems.append(ref)
            else:
                found[b.variable] = ref
    if problems:
        raise MappingError(
            f"signal map ({signal_map.source}) does not fit FMU model "
            f"{model_description.modelName!r}:\n  - " + "\n  - ".join(problems)
        )
    return found


def _inputs(variables: Mapping[str, Any]) -> list[str]:
    return [n for n, v in variables.items() if v.causality == "input"]


def _resolve_binding(section: str, b: SignalBinding, variables: Mapping[str, Any]) -> VariableElement | str:
    """The element bound by ``b``, or the problem with it."""
    what = f"{section[:-1]} signal {b.signal!r}"
    hit = split_element(b.variable, variables)
    if hit is None:
        pool = _inputs(variables) if section == "inputs" else list(variables)
        return f"{what}: FMU has no variable {b.variable!r}." + _suggest(b.variable, pool or variables)
    if isinstance(hit, str):
        return f"{what}: {hit}"
    var, index = hit
    if var.type not in _REAL_TYPES:
        return f"{what}: variable {b.variable!r} is of type {var.type}, expected a real (Real/Float64/Float32)"
    if section == "inputs" and var.causality != "input":
        inputs = _inputs(variables)
        hint = close_matches(b.variable, inputs, n=5, parts=True)
        hint_text = (
            f" Close matches: {', '.join(hint)}."
            if hint
            else f" FMU inputs: {', '.join(inputs[:10]) or 'none'}" + (", ..." if len(inputs) > 10 else "") + "."
        )
        return (
            f"input signal {b.signal!r}: variable {b.variable!r} has causality "
            f"{var.causality!r}, expected 'input'.{hint_text}"
        )
    if b.variable == var.name and n_elements(var) != 1:
        dims = "x".join(str(int(d)) for d in var.shape)
        return (
            f"{what}: variable {b.variable!r} is an array of dimensions [{dims}]; map one "
            f"element, e.g. {element_names(var)[0]!r}"
        )
    return VariableElement(var, index)
