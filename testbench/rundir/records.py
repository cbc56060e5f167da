"""The typed records of a run directory: one definition per JSON file, used by its writer and
its reader.

=================  ===========================  =============================================
file               record                       written by
=================  ===========================  =============================================
status.json        :class:`CellStatus`          the scheduler, when a cell ends (last)
tuning.json        :class:`TuningRecord`        identification cells (one
                   (:class:`MethodTuning` per   :class:`MethodTuning` per method, with its
                   method)                      :class:`IdentificationQuality`)
estimators.json    :class:`EstimatorsRecord`    validation cells
metadata.json      :class:`RunMetadata`         the campaign, before the cells and at the end
=================  ===========================  =============================================

Why dataclasses with explicit ``to_json``/``from_json`` (not msgspec or pydantic): the records
are few and flat; the writer's bytes stay under our control (key order, NaN written as null by
:func:`~testbench.rundir.writing.json_bytes`); and a reader of a run directory must collect
every problem of every file and name the file, which a small checker of the declared field
types does in a few lines, without a further dependency.

Every record carries ``format_version`` (:data:`FORMAT_VERSION`). A file without it is a run of
an fxbench before the field, of today's layout: version 1. A file of another version is refused
with one line naming the file, its version and the version this fxbench reads
(:class:`RecordVersionError`). Optional fields are omitted from the file when None (absent and
None read the same); keys a record does not declare go to ``other`` where the record keeps them
(hand-written display hints of a status, keys of a newer minor addition), and are a problem
elsewhere.
"""

from __future__ import annotations

import dataclasses
import json
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, TypeVar, Union

from .errors import RunDirError

__all__ = [
    "FORMAT_VERSION",
    "RecordVersionError",
    "Record",
    "CellStatus",
    "IdentificationQuality",
    "IdentifiedModel",
    "MethodTuning",
    "TuningRecord",
    "EstimatorsRecord",
    "RunMetadata",
    "read_json",
    "read_record",
]

#: the version of the run-directory records this fxbench writes and reads
FORMAT_VERSION = 1
#: the key of the version in every record
VERSION_KEY = "format_version"

R = TypeVar("R", bound="Record")


class RecordVersionError(RunDirError):
    """A record written in another format version than this fxbench reads."""


def _version_of(raw: Mapping[str, Any], source: str, legacy: str | None = None) -> None:
    version = raw.get(VERSION_KEY, raw.get(legacy) if legacy else None)
    version = 1 if version is None else version  # before the field: today's layout
    if version != FORMAT_VERSION:
        from .. import __version__

        raise RecordVersionError(
            f"{source}: written in run-directory format version {version!r}; this fxbench "
            f"({__version__}) reads version {FORMAT_VERSION}: use the fxbench that wrote the run"
        )


def _matches(value: Any, tp: Any) -> bool:
    """Whether a JSON value fits the declared type ``tp`` (containers: their outer type, and
    the values of ``dict[str, <Record>]``)."""
    if tp is Any:
        return True
    origin = typing.get_origin(tp)
    if origin in (Union, types.UnionType):
        return any(_matches(value, a) for a in typing.get_args(tp))
    if tp is type(None):
        return value is None
    if tp is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if tp is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if isinstance(tp, type) and issubclass(tp, Record):
        return isinstance(value, (Mapping, tp))
    if origin is dict:
        return isinstance(value, Mapping)
    if origin is list:
        return isinstance(value, (list, tuple))
    return isinstance(value, tp)


_NAMES = {str: "a string", int: "an integer", float: "a number", bool: "true or false", type(None): "null"}


def _type_name(tp: Any) -> str:
    """``tp`` in words: ``"an integer or null"``."""
    if typing.get_origin(tp) in (Union, types.UnionType):
        return " or ".join(_type_name(a) for a in typing.get_args(tp))
    if tp in _NAMES:
        return _NAMES[tp]
    origin = typing.get_origin(tp)
    if origin is dict or (isinstance(tp, type) and issubclass(tp, Record)):
        return "an object"
    if origin is list:
        return "a list"
    return str(tp)


@dataclass(frozen=True)
class Record:
    """Base of the records: ``to_json`` and ``from_json`` from the declared fields.

    Subclasses declare their fields (types as JSON values: str, int, float, bool, dict, list,
    a nested record, ``X | None``); ``_keep_null`` names the optional fields written as null
    when None; a field named ``other`` (dict) takes the undeclared keys."""

    _keep_null: ClassVar[tuple[str, ...]] = ()

    @classmethod
    def json_keys(cls) -> list[str]:
        """The keys the record writes and reads (``other`` aside)."""
        return [f.name for f in dataclasses.fields(cls) if f.name != "other"]

    def to_json(self) -> dict[str, Any]:
        """The JSON object of the record (nested records as objects, None fields omitted
        unless in ``_keep_null``, ``other`` after the declared keys)."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name == "other":
                out.update({k: v for k, v in value.items() if k not in out})
                continue
            if value is None and f.default is None and f.name not in self._keep_null:
                continue
            out[f.name] = _encode(value)
        return out

    @classmethod
    def from_json(cls: type[R], raw: Any, source: str) -> R:
        """The record of a JSON object read from ``source`` (a file name, for the messages).

        Raises
        ------
        RecordVersionError
            The object is of another format version.
        RunDirError
            Not an object, a required key missing, or a value of another type; every problem in
            one message.
        """
        if isinstance(raw, cls):
            return raw
        if not isinstance(raw, Mapping):
            raise RunDirError(f"{source}: expected a JSON object, got {type(raw).__name__}")
        _version_of(raw, source, getattr(cls, "_legacy_version_key", None))
        hints = typing.get_type_hints(cls)
        fields = {f.name: f for f in dataclasses.fields(cls)}
        problems: list[str] = []
        kw: dict[str, Any] = {}
        missing = [
            n
            for n, f in fields.items()
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING and n not in raw
        ]
        if missing:
            problems.append(f"missing key(s) {missing}; keys present: {sorted(raw)}")
        for name, value in raw.items():
            if name == VERSION_KEY or name == getattr(cls, "_legacy_version_key", None):
                continue
            if name not in fields or name == "other":
                kw.setdefault("other", {})[name] = value
                continue
            tp = hints[name]
            if not _matches(value, tp):
                problems.append(f"{name!r} must be {_type_name(tp)}, got {value!r:.60}")
                continue
            kw[name] = _decode(value, tp, name, problems)
        if "other" in kw and "other" not in fields:
            problems.append(f"unknown key(s) {sorted(kw.pop('other'))}; expected {cls.json_keys()}")
        if problems:
            raise RunDirError(f"{source}: " + "; ".join(problems))
        return cls(**kw)


def _encode(value: Any) -> Any:
    if isinstance(value, Record):
        return value.to_json()
    if isinstance(value, dict):
        return {k: _encode(v) for k, v in value.items()}
    return value


def _decode(value: Any, tp: Any, where: str, problems: list[str]) -> Any:
    """Nested records of ``value`` (``Record``, ``Record | None``, ``dict[str, Record]``);
    ``where`` names the value inside its file (``methods.csir``) in the problems found."""
    args = [a for a in typing.get_args(tp) if a is not type(None)]
    inner = args[0] if typing.get_origin(tp) in (Union, types.UnionType) and len(args) == 1 else tp
    if isinstance(inner, type) and issubclass(inner, Record) and value is not None:
        return _nested(inner, value, where, problems)
    if typing.get_origin(inner) is dict:
        sub = typing.get_args(inner)[1] if typing.get_args(inner) else Any
        if isinstance(sub, type) and issubclass(sub, Record):
            return {k: _nested(sub, v, f"{where}.{k}", problems) for k, v in value.items()}
    return value


def _nested(kind: type[R], value: Any, where: str, problems: list[str]) -> R | None:
    try:
        return kind.from_json(value, where)
    except RecordVersionError:
        raise
    except RunDirError as exc:
        problems.append(str(exc))
        return None


def read_json(path: Path) -> Any:
    """Read a JSON file, naming the file on failure."""
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise RunDirError(f"{path} does not exist") from None
    except OSError as exc:
        raise RunDirError(f"{path}: cannot read ({exc.strerror})") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise RunDirError(f"{path} is not valid JSON: {exc}") from None


def read_record(path: Path, kind: type[R]) -> R:
    """The record ``kind`` of the JSON file at ``path``.

    Raises
    ------
    RunDirError
        The file is missing, not JSON, or not such a record (:meth:`Record.from_json`).
    """
    return kind.from_json(read_json(path), str(path))


# ----------------------------------------------------------------------------- status.json
@dataclass(frozen=True)
class CellStatus(Record):
    """``cells/<cell_id>/status.json``: a cell's identity and outcome, written last.

    Attributes
    ----------
    cell_id, manoeuvre, case, kind : str
        Identity of the cell; kind is ``"identification"``, ``"validation"`` or ``"tracking"``.
    state : str
        ``"done"`` or ``"failed"`` (anything else is shown as is, e.g. an interrupted cell).
    error : str or None
        Error message of a failed cell.
    wall_time_s : float or None
        Wall time of the cell [s].
    variant : str
        Plant variant (``"nominal"`` when the status has none: a run from before the axis).
    repeat : int
        Repeat number (0 when the status has none).
    seed, samples, duration_s
        The cell's seed, samples simulated, scenario duration [s].
    numeric_threads : dict
        BLAS/OpenMP library -> threads while the cell ran (1).
    plant_parameters : dict
        The FMU parameters the plant ran with.
    error_ratio : dict
        RMS(measured - true) / RMS(true) per channel (``U``, ``i``, ``w``, ``Fx``) [-].
    method_failures : dict
        ``"<method>/<wheel>"`` -> why that estimator failed inside a finished cell.
    hyperparameters : dict
        Per method the point it ran with (and, identification cells, its tuning score).
    memory_sweep : list
        Tracking cells: the delay/spread trade-off (``testbench.campaign.tracking``).
    traces_kept, trace_precision, training_hash : bool, str, str
        Whether ``traces.parquet`` was kept; ``"float32"`` when its estimates were rounded; the
        content hash of the training data of an identification cell that kept no traces.
    files : dict
        Name -> content hash (``"sha256:<hex>"``) of every file the cell wrote.
    other : dict
        Keys the record does not declare (display hints such as ``zoom_window`` [s] or
        ``events`` [s], written by other tools), kept as they are.
    """

    cell_id: str
    manoeuvre: str
    case: str
    kind: str
    state: str
    error: str | None = None
    wall_time_s: float | None = None
    variant: str = "nominal"
    repeat: int = 0
    format_version: int = FORMAT_VERSION
    seed: int | None = None
    samples: int | None = None
    duration_s: float | None = None
    numeric_threads: dict[str, int] | None = None
    plant_parameters: dict[str, Any] | None = None
    error_ratio: dict[str, Any] | None = None
    method_failures: dict[str, str] | None = None
    hyperparameters: dict[str, Any] | None = None
    memory_sweep: list[Any] | None = None
    traces_kept: bool | None = None
    trace_precision: str | None = None
    training_hash: str | None = None
    files: dict[str, str] | None = None
    other: dict[str, Any] = field(default_factory=dict)

    _keep_null: ClassVar[tuple[str, ...]] = ("error", "wall_time_s")

    @classmethod
    def from_json(cls, raw: Any, source: str) -> CellStatus:
        if isinstance(raw, Mapping):
            repeat = raw.get("repeat", 0)
            if isinstance(repeat, bool) or not isinstance(repeat, int) or repeat < 0:
                raise RunDirError(f"{source}: 'repeat' must be an integer >= 0, got {repeat!r}")
            if raw.get("variant") in (None, ""):  # a run from before the axis
                raw = {**raw, "variant": "nominal"}
        return super().from_json(raw, source)

    @property
    def extra(self) -> dict[str, Any]:
        """Every key beyond the cell's identity and outcome that the status holds (the set
        optional fields, then ``other``): what the report shows as is."""
        core = {"cell_id", "manoeuvre", "case", "kind", "state", "error", "wall_time_s", "variant", "repeat"}
        out = {k: v for k, v in self.to_json().items() if k not in core and k != VERSION_KEY}
        return out


# ----------------------------------------------------------------------------- tuning.json
@dataclass(frozen=True)
class IdentificationQuality(Record):
    """How close a method's winning identified model is to the plant's own discrete model
    (``estimators.quality.identification_quality``): eigenvalues paired with the reference
    ones and their distance, the force column ``B_Fx`` against the reference ``Dd`` [rad/s per
    N, A per N] and their ratio [-], the one-step prediction RMS error ``[i [A], w [rad/s]]``
    of both models on the held-out run over ``prediction_samples`` steps, and ``reference_R``
    (mean, min, max winding resistance [Ohm] of the training runs, where the reference model is
    taken)."""

    eigenvalues_re: list[float]
    eigenvalues_im: list[float]
    reference_eigenvalues_re: list[float]
    reference_eigenvalues_im: list[float]
    eigenvalue_distance: float | None
    force_column: list[float]
    reference_force_column: list[float]
    force_ratio: list[Any]
    prediction_rmse: list[Any] | None = None
    reference_prediction_rmse: list[Any] | None = None
    prediction_samples: int | None = None
    reference_R: dict[str, float] | None = None
    other: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class IdentifiedModel(Record):
    """The winning identified model (physical coordinates, C = I): ``A`` (2x2), the input
    columns ``B_U`` and ``B_Fx``, and the eigenvalues of ``A``."""

    A: list[list[float]]
    B_U: list[float]
    B_Fx: list[float]
    eigenvalues_re: list[float]
    eigenvalues_im: list[float]


@dataclass(frozen=True)
class MethodTuning(Record):
    """One method's tuning record (docs/runs.md, section 6): the ranges searched (``space``),
    the keywords held ``fixed``, ``budget``, ``seed`` of the tuner, ``evaluations``, every
    trial (``trials``: knob values, score, stage, error), the hyperparameter point and score of
    every trial (``points``, ``scores``; None: failed), ``errors`` (trial -> message),
    ``chosen`` (the point), ``chosen_index``, ``chosen_knobs``, ``at_edge`` (per knob ``"low"``,
    ``"high"`` or False), ``meas_std`` (``[i [A], w [rad/s]]`` when estimated from the data)
    and, identified methods, ``model`` and ``quality``. ``chosen`` is required (null: nothing
    chosen); a method that could not be tuned has only empty ``points``, ``scores``, ``errors``."""

    chosen: dict[str, Any] | None
    points: list[Any] = field(default_factory=list)
    scores: list[Any] = field(default_factory=list)
    errors: dict[Any, str] = field(default_factory=dict)
    chosen_index: int | None = None
    space: dict[str, Any] | None = None
    fixed: dict[str, Any] | None = None
    budget: int | None = None
    seed: int | None = None
    evaluations: int | None = None
    trials: list[Any] | None = None
    chosen_knobs: dict[str, Any] | None = None
    at_edge: dict[str, Any] | None = None
    meas_std: list[float] | None = None
    model: IdentifiedModel | None = None
    quality: IdentificationQuality | None = None
    other: dict[str, Any] = field(default_factory=dict)

    _keep_null: ClassVar[tuple[str, ...]] = ("chosen", "chosen_index")

    @property
    def chosen_score(self) -> float | None:
        """The score of the chosen point (None when nothing was chosen)."""
        return None if self.chosen_index is None else self.scores[self.chosen_index]


@dataclass(frozen=True)
class TuningRecord(Record):
    """``cells/<identification cell>/tuning.json``: per method its :class:`MethodTuning`. The
    file is one object, method id -> record, beside ``format_version``."""

    methods: dict[str, MethodTuning]
    format_version: int = FORMAT_VERSION

    def to_json(self) -> dict[str, Any]:
        return {VERSION_KEY: self.format_version, **{m: t.to_json() for m, t in self.methods.items()}}

    @classmethod
    def from_json(cls, raw: Any, source: str) -> TuningRecord:
        if isinstance(raw, cls):
            return raw
        if not isinstance(raw, Mapping):
            raise RunDirError(f"{source}: expected a JSON object, got {type(raw).__name__}")
        _version_of(raw, source)
        methods = {k: v for k, v in raw.items() if k != VERSION_KEY}
        return super().from_json({"methods": methods}, source)


# ----------------------------------------------------------------------------- estimators.json
@dataclass(frozen=True)
class EstimatorsRecord(Record):
    """``cells/<validation cell>/estimators.json``: what each method's estimators started from,
    per wheel, and the sample time ``Ts`` [s]. An entry is the estimator model's record
    (``testbench.estimator_fmu.model.EstimatorModel``, which reads it), or ``{"refused": why}``
    (no fixed model), or ``{"error": why}`` (not built). Its version was ``format`` before
    ``format_version`` (both 1)."""

    Ts: float
    methods: dict[str, dict[str, dict[str, Any]]]
    format_version: int = FORMAT_VERSION

    _legacy_version_key: ClassVar[str] = "format"


# ----------------------------------------------------------------------------- metadata.json
@dataclass(frozen=True)
class RunMetadata(Record):
    """``metadata.json``: the run's record (docs/architecture.md, "Run directory").

    Every field is optional (a run of an older fxbench lacks some). ``state`` and ``cells``
    (cell id -> ``"pending"``, ``"done"``, ``"failed"``, ``"missing"``) are written before the
    first cell and at the end; ``methods`` are the methods that ran, ``method_order`` their
    display order, ``method_labels`` (method -> label) what the report shows and
    ``identified_methods`` those identified from the dynamometer data (written by the campaign,
    which knows the estimators: the report does not import them); ``tuning`` has the procedure
    and, in ``chosen``, per identification cell (its id without the manoeuvre) and method the
    tuning summary; ``runs`` has every start of the run (``--resume``), each with start, end,
    wall time [s] and state."""

    fxbench: str | None = None
    config_name: str | None = None
    quick: bool | None = None
    state: str | None = None
    versions: dict[str, Any] | None = None
    git: dict[str, Any] | None = None
    fmus: dict[str, Any] | None = None
    seeds: dict[str, Any] | None = None
    methods: list[str] | None = None
    method_order: list[str] | None = None
    method_labels: dict[str, str] | None = None
    identified_methods: list[str] | None = None
    estimator_fmus: dict[str, Any] | None = None
    estimators: dict[str, Any] | None = None
    cases: list[str] | None = None
    variants: dict[str, Any] | None = None
    repeats: int | None = None
    disturbance: dict[str, Any] | None = None
    tuning: dict[str, Any] | None = None
    config: dict[str, Any] | None = None
    executor: dict[str, Any] | None = None
    runs: list[Any] | None = None
    start_time: str | None = None
    end_time: str | None = None
    wall_time_s: float | None = None
    cells: dict[str, str] | None = None
    format_version: int = FORMAT_VERSION
    other: dict[str, Any] = field(default_factory=dict)
