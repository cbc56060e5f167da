"""Scenarios of the MiL runs as data: one TOML file per manoeuvre, loaded and validated here.

The built-in scenarios live next to this file (``*.toml``); a campaign configuration may name
further folders or files of its own (``scenario_dirs``). The schema, with every key, is in
``docs/runs.md``; in short::

    [scenario]            name, title, description, kind ("identification" | "validation" | "tracking"),
                          plant ("Vehicle4WIDEV" | "ChassisDynamometer"), dt [s], duration [s]
                          (vehicle), score_from [s], seed, eig_every [samples]
    [quick]               duration [s] (vehicle) | segment_duration [s], segments or
                          keep_segments (dynamometer)
    [plant_parameters]    FMU parameter start values by FMU name (e.g. thermal parameters)
    [driver]              see testbench.sim.driver (VehicleDriverSpec / DynoDriverSpec)
    [steering]            vehicle only, see testbench.sim.driver.SteeringProfile
    [[segments]]          dynamometer only: throttle [-], duration [s]; each a run from standstill
    [sensors]             see testbench.sim.sensors.SensorSpec
    [disturbance_reference]  U [V], i [A], w [rad/s], Fx [N]: reference levels r_c of the
                          disturbance cases (testbench.sim.disturbances)
    [tracking]            tracking scenarios only: eigenvalue, step_time [s], stationary
                          [t0, t1] [s] (testbench.scenarios.tracking)

A file of ``kind = "recorded"`` replays a measurement log instead (``[recorded]``: file, time,
channels; :mod:`testbench.scenarios.recorded`): a validation run (or, with ``role =
"identification"``, an identification run) with ``recorded`` set.

Every problem found in a file is reported at once, naming the file, the key, what was expected
and what arrived (:class:`ScenarioError`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from ..signals import WHEELS
from ..sim.driver import DriverError, DynoDriverSpec, DynoSegment, SteeringProfile, VehicleDriverSpec, as_points
from ..sim.sensors import SensorError, SensorSpec
from ..tomlfile import read_toml
from .tracking import read_tracking

__all__ = [
    "BUILTIN_DIR",
    "KINDS",
    "PLANTS",
    "Scenario",
    "ScenarioError",
    "available_scenarios",
    "load_scenario",
    "parse_scenario",
]

#: folder of the built-in scenarios
BUILTIN_DIR = Path(__file__).resolve().parent
KINDS = ("identification", "validation", "tracking")
PLANTS = ("Vehicle4WIDEV", "ChassisDynamometer")
#: channels that carry a disturbance reference level, and their units
REFERENCE_CHANNELS = {"U": "V", "i": "A", "w": "rad/s", "Fx": "N"}

_TABLES = {
    "scenario",
    "quick",
    "plant_parameters",
    "driver",
    "steering",
    "segments",
    "sensors",
    "disturbance_reference",
    "tracking",
}
_SCENARIO_KEYS = {
    "name": str,
    "title": str,
    "description": str,
    "kind": str,
    "plant": str,
    "dt": float,
    "duration": float,
    "score_from": float,
    "seed": int,
    "eig_every": int,
}
_REQUIRED = ("name", "kind", "plant", "dt", "seed")


class ScenarioError(ValueError):
    """A scenario file is invalid or a scenario name is unknown."""


@dataclass(frozen=True)
class Scenario:
    """One manoeuvre, fully specified.

    Attributes
    ----------
    name, title, description : str
    kind : {"identification", "validation", "tracking"}
        Identification runs give the identifier the measured Fx (dynamometer torque sensor);
        tracking runs too, on a plant whose parameters change in a known way (docs/runs.md).
    plant : {"Vehicle4WIDEV", "ChassisDynamometer"}
    dt : float
        Sample time [s].
    seed : int
        Base seed (PRBS, disturbance streams).
    score_from : float
        Samples earlier than this, within each run, are not scored [s].
    eig_every : int
        Eigenvalues are recorded every this many samples [-].
    plant_parameters : dict str -> float
        FMU parameter start values.
    driver : VehicleDriverSpec or DynoDriverSpec
    steering : SteeringProfile or None
    segments : tuple of DynoSegment
        The runs; a vehicle scenario has one run (throttle unused) of its duration.
    sensors : SensorSpec
    references : dict str -> float
        Disturbance reference levels of the channels ``U``, ``i``, ``w``, ``Fx``.
    source : Path or None
        File the scenario came from.
    quick : dict
        The ``[quick]`` table.
    recorded : testbench.scenarios.recorded.RecordedLog or None
        A replayed log (``kind = "recorded"`` in the file): no plant, driver or sensors run.
    """

    name: str
    title: str
    description: str
    kind: str
    plant: str
    dt: float
    seed: int
    score_from: float
    eig_every: int
    plant_parameters: dict[str, float]
    driver: VehicleDriverSpec | DynoDriverSpec
    steering: SteeringProfile | None
    segments: tuple[DynoSegment, ...]
    sensors: SensorSpec
    references: dict[str, float]
    source: Path | None = None
    quick: dict[str, Any] = field(default_factory=dict)
    #: tracking scenarios: the ``[tracking]`` table (:mod:`testbench.scenarios.tracking`)
    tracking: dict[str, Any] = field(default_factory=dict)
    recorded: Any = None

    @property
    def wheels(self) -> tuple[str, ...]:
        """Wheel names of the plant (``("FL",)`` for the dynamometer; a log's wheels)."""
        if self.recorded is not None:
            return self.recorded.wheels
        return WHEELS if self.plant == "Vehicle4WIDEV" else ("FL",)

    @property
    def duration(self) -> float:
        """Total simulated time over all runs [s]."""
        return float(sum(s.duration for s in self.segments))

    def samples(self, segment: DynoSegment) -> int:
        """Number of samples of one run."""
        return int(round(segment.duration / self.dt))

    def quick_version(self) -> Scenario:
        """The shorter scenario of ``--quick`` (``[quick]`` table; unchanged when absent, and for
        a recorded log)."""
        if self.recorded is not None:
            return self
        q = self.quick
        if self.plant == "Vehicle4WIDEV":
            d = float(q.get("duration", self.duration))
            return replace(self, segments=(replace(self.segments[0], duration=min(d, self.duration)),))
        if "keep_segments" in q:  # run numbers from 1, as in the file (validated at parse time)
            segs = tuple(self.segments[n - 1] for n in q["keep_segments"])
        else:
            segs = self.segments[: int(q.get("segments", len(self.segments)))]
        if "segment_duration" in q:
            segs = tuple(replace(s, duration=min(s.duration, float(q["segment_duration"]))) for s in segs)
        return replace(self, segments=tuple(segs))


def available_scenarios(extra: Iterable[Path | str] = ()) -> dict[str, Path]:
    """Scenario name -> file, built-in ones first, then ``extra`` folders or files (later wins).

    The name of a scenario is its file stem (the ``name`` key must agree).
    """
    found: dict[str, Path] = {}
    for p in sorted(BUILTIN_DIR.glob("*.toml")):
        found[p.stem] = p
    for item in extra:
        p = Path(item)
        if p.is_dir():
            for f in sorted(p.glob("*.toml")):
                found[f.stem] = f
        elif p.is_file():
            found[p.stem] = p
        else:
            raise ScenarioError(f"scenario folder or file {str(p)!r} does not exist")
    return found


def load_scenario(name_or_path: str | Path, extra: Iterable[Path | str] = ()) -> Scenario:
    """Load a scenario by name (built-in or in ``extra``) or by path of a TOML file.

    Raises
    ------
    ScenarioError
        Unknown name (the message lists the valid names) or an invalid file.
    """
    p = Path(name_or_path)
    if p.suffix == ".toml" and p.is_file():
        return parse_scenario(p)
    known = available_scenarios(extra)
    if str(name_or_path) not in known:
        raise ScenarioError(f"unknown scenario {str(name_or_path)!r}; valid scenarios: {sorted(known)}")
    return parse_scenario(known[str(name_or_path)])


def _convert(value: Any, typ: type, where: str, problems: list[str]) -> Any:
    if typ is float and isinstance(value, (int, float)) and not isinstance(value, bool):
        if not math.isfinite(float(value)):
            problems.append(f"{where}: expected a finite number, got {value!r}")
        return float(value)
    if typ is int and isinstance(value, int) and not isinstance(value, bool):
        return value
    if typ is str and isinstance(value, str):
        return value
    if typ is tuple and isinstance(value, list):
        return tuple(value)
    if typ is list and isinstance(value, list):
        return value
    problems.append(f"{where}: expected {typ.__name__}, got {value!r}")
    return None


def _table(data: Mapping[str, Any], key: str, where: str, problems: list[str]) -> dict[str, Any]:
    value = data.get(key, {})
    if not isinstance(value, dict):
        problems.append(f"{where}[{key}]: expected a table, got {value!r}")
        return {}
    return value


def _typed_keys(table: Mapping[str, Any], types: Mapping[str, type], where: str, problems: list[str]) -> dict[str, Any]:
    out = {}
    for key, value in table.items():
        if key not in types:
            problems.append(f"{where}: unknown key {key!r}; valid keys: {sorted(types)}")
            continue
        conv = _convert(value, types[key], f"{where}.{key}", problems)
        if conv is not None:
            out[key] = conv
    return out


def _dataclass_types(cls: type) -> dict[str, type]:
    mapping = {"float": float, "int": int, "str": str, "tuple": tuple, "PiecewiseLinear": list}
    out = {}
    for name, f in cls.__dataclass_fields__.items():
        if name.startswith("_"):
            continue
        ann = f.type if isinstance(f.type, str) else f.type.__name__
        base = ann.split("[")[0]
        out[name] = mapping.get(base, float)
    return out


def _read_head(data: Mapping[str, Any], path: Path, problems: list[str]) -> dict[str, Any]:
    """``[scenario]`` (and the unknown top-level tables). Raises when ``kind`` or ``plant`` is
    missing or invalid: the other tables are read according to them."""
    where = str(path)
    for key in data:
        if key not in _TABLES:
            problems.append(f"{where}: unknown table [{key}]; valid tables: {sorted(_TABLES)}")
    head = _typed_keys(_table(data, "scenario", where, problems), _SCENARIO_KEYS, f"{where} [scenario]", problems)
    for key in _REQUIRED:
        if key not in head and not any(f"[scenario].{key}:" in p for p in problems):
            problems.append(f"{where} [scenario]: missing required key {key!r}")
    if problems and not all(k in head for k in ("kind", "plant")):
        raise ScenarioError("invalid scenario:\n  " + "\n  ".join(problems))
    kind, plant = head.get("kind"), head.get("plant")
    if kind not in KINDS:
        problems.append(f"{where} [scenario].kind: expected one of {list(KINDS) + ['recorded']}, got {kind!r}")
    if plant not in PLANTS:
        problems.append(f"{where} [scenario].plant: expected one of {list(PLANTS)}, got {plant!r}")
    if "name" in head and head["name"] != path.stem:
        problems.append(f"{where} [scenario].name: must equal the file name stem {path.stem!r}, got {head['name']!r}")
    dt = head.get("dt", 1e-3)
    if not dt > 0:
        problems.append(f"{where} [scenario].dt: expected > 0 s, got {dt!r}")
    if head.get("seed", 0) < 0:
        problems.append(f"{where} [scenario].seed: expected a non-negative integer, got {head['seed']!r}")
    if kind not in KINDS or plant not in PLANTS:
        raise ScenarioError("invalid scenario:\n  " + "\n  ".join(problems))
    score_from = head.get("score_from", 0.5)
    if score_from < 0:
        problems.append(f"{where} [scenario].score_from: expected >= 0 s, got {score_from!r}")
    eig_every = head.get("eig_every", 10)
    if eig_every < 1:
        problems.append(f"{where} [scenario].eig_every: expected >= 1, got {eig_every!r}")
    return head


def _read_plant_parameters(data: Mapping[str, Any], where: str, problems: list[str]) -> dict[str, float]:
    """``[plant_parameters]``: FMU parameter name -> value."""
    params = {}
    for k, v in _table(data, "plant_parameters", where, problems).items():
        conv = _convert(v, float, f"{where} [plant_parameters].{k}", problems)
        if conv is not None:
            params[k] = conv
    return params


def _read_sensors(data: Mapping[str, Any], where: str, problems: list[str]) -> SensorSpec:
    """``[sensors]``."""
    try:
        return SensorSpec.from_mapping(_table(data, "sensors", where, problems), f"{where} [sensors]")
    except SensorError as exc:
        problems.append(str(exc))
        return SensorSpec()


def _read_references(data: Mapping[str, Any], kind: str, where: str, problems: list[str]) -> dict[str, float]:
    """``[disturbance_reference]``: U, i, w (and Fx on identification runs), each >= 0."""
    refs = _typed_keys(
        _table(data, "disturbance_reference", where, problems),
        {k: float for k in REFERENCE_CHANNELS},
        f"{where} [disturbance_reference]",
        problems,
    )
    needed = ("U", "i", "w") + (("Fx",) if kind in ("identification", "tracking") else ())
    for ch in needed:
        if ch not in refs:
            problems.append(f"{where} [disturbance_reference]: missing key {ch!r} ({REFERENCE_CHANNELS[ch]})")
        elif not refs[ch] >= 0:
            problems.append(f"{where} [disturbance_reference].{ch}: expected >= 0, got {refs[ch]!r}")
    return {k: float(v) for k, v in refs.items()}


@dataclass(frozen=True)
class _Drive:
    """What the plant-specific tables give: driver, steering, runs and the keys of ``[quick]``."""

    driver: VehicleDriverSpec | DynoDriverSpec | None
    steering: SteeringProfile | None
    segments: tuple[DynoSegment, ...]
    quick_types: dict[str, type]


def _read_vehicle(data: Mapping[str, Any], head: Mapping[str, Any], where: str, problems: list[str]) -> _Drive:
    """Vehicle scenario: ``[driver]`` (VehicleDriverSpec), ``[steering]``, one run of ``duration``."""
    if "segments" in data:
        problems.append(f"{where}: [[segments]] is for dynamometer scenarios only")
    driver = None
    kw = _typed_keys(
        _table(data, "driver", where, problems), _dataclass_types(VehicleDriverSpec), f"{where} [driver]", problems
    )
    if "speed_profile" not in kw:
        problems.append(f"{where} [driver]: missing required key 'speed_profile' ([[t, v], ...])")
    try:
        if "speed_profile" in kw:
            kw["speed_profile"] = as_points(kw["speed_profile"], f"{where} [driver].speed_profile")
        if "split" in kw:
            kw["split"] = tuple(float(x) for x in kw["split"])
        if "speed_profile" in kw:
            driver = VehicleDriverSpec(**kw)
    except (DriverError, TypeError, ValueError) as exc:
        problems.append(f"{where} [driver]: {exc}")
    st = _typed_keys(
        _table(data, "steering", where, problems),
        _dataclass_types(SteeringProfile),
        f"{where} [steering]",
        problems,
    )
    steering = None
    try:
        steering = SteeringProfile(**st)
    except DriverError as exc:
        problems.append(f"{where} [steering]: {exc}")
    segments: tuple[DynoSegment, ...] = ()
    duration = head.get("duration")
    if duration is None and any("[scenario].duration:" in p for p in problems):
        pass
    elif duration is None or not (duration > 0 and math.isfinite(duration)):
        problems.append(f"{where} [scenario].duration: expected a finite number > 0 s, got {duration!r}")
    else:
        segments = (DynoSegment(throttle=0.0, duration=duration),)
    return _Drive(driver, steering, segments, {"duration": float})


def _read_dyno(data: Mapping[str, Any], head: Mapping[str, Any], where: str, problems: list[str]) -> _Drive:
    """Dynamometer scenario: ``[driver]`` (DynoDriverSpec) and the runs ``[[segments]]``."""
    if "steering" in data:
        problems.append(f"{where}: [steering] is for vehicle scenarios only")
    if "duration" in head:
        problems.append(
            f"{where} [scenario].duration: a dynamometer scenario's duration is the sum of "
            "its [[segments]]; remove the key"
        )
    driver = None
    kw = _typed_keys(
        _table(data, "driver", where, problems), _dataclass_types(DynoDriverSpec), f"{where} [driver]", problems
    )
    try:
        driver = DynoDriverSpec(**kw)
    except DriverError as exc:
        problems.append(f"{where} [driver]: {exc}")
    raw_segs = data.get("segments", [])
    if not isinstance(raw_segs, list) or not raw_segs:
        problems.append(f"{where}: needs at least one [[segments]] entry (throttle, duration)")
        raw_segs = []
    segs = []
    for n, seg in enumerate(raw_segs):
        sw = f"{where} [[segments]] #{n + 1}"
        if not isinstance(seg, dict):
            problems.append(f"{sw}: expected a table (throttle, duration), got {seg!r}")
            continue
        kw = _typed_keys(seg, {"throttle": float, "duration": float, "load_excitation": float}, sw, problems)
        missing = [k for k in ("throttle", "duration") if k not in kw and k not in seg]
        if missing:
            problems.append(f"{sw}: missing key(s) {missing}")
            continue
        try:
            segs.append(DynoSegment(**kw))
        except (DriverError, TypeError) as exc:
            problems.append(f"{sw}: {exc}")
    if head["kind"] == "identification" and len(segs) < 2:
        problems.append(
            f"{where}: an identification scenario needs >= 2 [[segments]] (the last is held out "
            "for tuning the hyperparameters)"
        )
    return _Drive(driver, None, tuple(segs), {"segment_duration": float, "segments": int, "keep_segments": list})


def _read_quick(data: Mapping[str, Any], drive: _Drive, kind: str, where: str, problems: list[str]) -> dict[str, Any]:
    """``[quick]``: durations > 0; runs kept (``segments`` or ``keep_segments``, at least two for
    an identification scenario, the last being the held-out run)."""
    quick = _typed_keys(_table(data, "quick", where, problems), drive.quick_types, f"{where} [quick]", problems)
    for key in ("duration", "segment_duration"):
        if key in quick and not quick[key] > 0:
            problems.append(f"{where} [quick].{key}: expected > 0 s, got {quick[key]!r}")
    least = 2 if kind == "identification" else 1
    kept = "(runs kept by --quick" + (", the last held out for tuning" if least == 2 else "") + ")"
    if "segments" in quick and quick["segments"] < least:
        problems.append(f"{where} [quick].segments: expected >= {least} {kept[:-1]}), got {quick['segments']!r}")
    if "keep_segments" in quick:
        keep = quick["keep_segments"]
        kw_ = f"{where} [quick].keep_segments"
        segments = drive.segments
        if "segments" in quick:
            problems.append(f"{kw_}: give either 'segments' (the first runs) or 'keep_segments', not both")
        if not all(isinstance(n, int) and not isinstance(n, bool) for n in keep):
            problems.append(f"{kw_}: expected run numbers (integers from 1), got {keep!r}")
        elif len(keep) < least:
            problems.append(f"{kw_}: expected >= {least} run number(s) {kept[:-1]}), got {keep!r}")
        elif any(b <= a for a, b in zip(keep, keep[1:])) or (
            segments and not all(1 <= n <= len(segments) for n in keep)
        ):
            problems.append(
                f"{kw_}: expected increasing run numbers in 1..{len(segments)} "
                f"(the [[segments]] entries, numbered from 1), got {keep!r}"
            )
    return quick


def parse_scenario(path: Path | str) -> Scenario:
    """Read and validate one scenario file (all problems reported together)."""
    path = Path(path)
    data = read_toml(path, ScenarioError, "scenario file")
    head_table = data.get("scenario")
    if isinstance(head_table, dict) and head_table.get("kind") == "recorded":
        from .recorded import parse_recorded

        return parse_recorded(path, data)
    where = str(path)
    problems: list[str] = []
    head = _read_head(data, path, problems)
    kind, plant = head["kind"], head["plant"]
    params = _read_plant_parameters(data, where, problems)
    sensors = _read_sensors(data, where, problems)
    refs = _read_references(data, kind, where, problems)
    read_drive = _read_vehicle if plant == "Vehicle4WIDEV" else _read_dyno
    drive = read_drive(data, head, where, problems)
    quick = _read_quick(data, drive, kind, where, problems)
    tracking = read_tracking(data, kind, where, problems)
    if kind == "tracking" and plant != "ChassisDynamometer":
        problems.append(
            f"{where} [scenario].plant: a tracking scenario runs on the "
            f"ChassisDynamometer (its force is measured), got {plant!r}"
        )
    if problems:
        raise ScenarioError("invalid scenario:\n  " + "\n  ".join(problems))
    scenario = Scenario(
        name=head["name"],
        title=head.get("title", head["name"]),
        description=head.get("description", ""),
        kind=kind,
        plant=plant,
        dt=head.get("dt", 1e-3),
        seed=head["seed"],
        score_from=head.get("score_from", 0.5),
        eig_every=head.get("eig_every", 10),
        plant_parameters=params,
        driver=drive.driver,
        steering=drive.steering,
        segments=drive.segments,
        sensors=sensors,
        references=refs,
        source=path,
        quick=quick,
        tracking=tracking,
    )
    problems = _timing_problems(scenario, where)
    if quick and not problems:
        problems = _timing_problems(scenario.quick_version(), where, " with --quick ([quick])")
    if problems:
        raise ScenarioError("invalid scenario:\n  " + "\n  ".join(problems))
    return scenario


def _timing_problems(scenario: Scenario, where: str, what: str = "") -> list[str]:
    """Every run must have samples, and samples past ``score_from`` (the metrics and the
    tuning score them): checked here, before any cell runs."""
    out = []
    runs = scenario.segments
    for n, seg in enumerate(runs, 1):
        run = (f"run {n} ({seg.duration:g} s)" if len(runs) > 1 else f"the run ({seg.duration:g} s)") + what
        samples = scenario.samples(seg)
        if samples < 2:
            out.append(
                f"{where} [scenario].dt: {scenario.dt:g} s leaves {samples} sample(s) in "
                f"{run}; expected a sample time well below the run's duration"
            )
            continue
        last = (samples - 1) * scenario.dt
        if scenario.score_from > last:
            out.append(
                f"{where} [scenario].score_from: {scenario.score_from:g} s is after the last "
                f"sample of {run}, at {last:g} s: no sample would be scored; expected "
                f"score_from <= {last:g} s"
            )
        steer = scenario.steering
        if steer is not None and steer.kind != "none" and steer.t0 >= last:
            out.append(
                f"{where} [steering].t0: {steer.t0:g} s is not before the last sample of "
                f"{run}, at {last:g} s: the {steer.kind} steering would never start; expected "
                f't0 < {last:g} s (or kind = "none")'
            )
    return out
