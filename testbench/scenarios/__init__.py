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

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from ..schema import check
from ..signals import WHEELS
from ..sim.driver import DriverError, DynoDriverSpec, DynoSegment, SteeringProfile, VehicleDriverSpec, as_points
from ..sim.sensors import SENSOR_TABLE, SensorError, SensorSpec
from ..tomlfile import read_toml
from .tables import (
    DynoDriverTable,
    DynoQuick,
    Head,
    References,
    ScenarioFile,
    SegmentTable,
    SteeringTable,
    VehicleDriverTable,
    VehicleQuick,
)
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


def _read_head(data: Mapping[str, Any], path: Path, problems: list[str]) -> tuple[Head, bool]:
    """``[scenario]`` and whether it passed. Raises when ``kind`` or ``plant`` is missing or
    invalid: the other tables are read according to them."""
    where = str(path)
    raw = data.get("scenario", {})
    head = check(Head, raw, where, problems, root="scenario")
    ok = head is not None
    if head is None:
        raw = raw if isinstance(raw, dict) else {}
        if raw.get("kind") not in KINDS or raw.get("plant") not in PLANTS:
            raise_problems(problems)
        head = Head.model_construct(**{k: v for k, v in raw.items() if k in Head.model_fields})
    if head.name != path.stem and "name" in raw:
        problems.append(f"{where} [scenario].name: must equal the file name stem {path.stem!r}, got {head.name!r}")
    return head, ok


def _read_sensors(data: Mapping[str, Any], where: str, problems: list[str]) -> SensorSpec:
    """``[sensors]``."""
    table = check(SENSOR_TABLE, data.get("sensors", {}), where, problems, root="sensors")
    try:
        return SensorSpec.from_table(table) if table is not None else SensorSpec()
    except SensorError as exc:
        problems.append(f"{where} [sensors]: {exc}")
        return SensorSpec()


def _references(
    data: Mapping[str, Any], refs: References | None, kind: str, where: str, problems: list[str]
) -> dict[str, float]:
    """``[disturbance_reference]`` (checked as ``refs``): U, i, w (and Fx on identification and
    tracking runs) must be given."""
    given = data.get("disturbance_reference", {})
    needed = ("U", "i", "w") + (("Fx",) if kind in ("identification", "tracking") else ())
    for ch in needed:
        if not isinstance(given, dict) or ch not in given:
            problems.append(f"{where} [disturbance_reference]: missing key {ch!r} ({REFERENCE_CHANNELS[ch]})")
    return {} if refs is None else refs.model_dump(exclude_none=True)


@dataclass(frozen=True)
class _Drive:
    """What the plant-specific tables give: driver, steering, runs and ``[quick]``'s table."""

    driver: VehicleDriverSpec | DynoDriverSpec | None
    steering: SteeringProfile | None
    segments: tuple[DynoSegment, ...]
    quick: type[VehicleQuick] | type[DynoQuick]


def _build(cls: type, table: Any, where: str, problems: list[str], **given: Any) -> Any:
    """``cls(**table's keys, **given)``, or None after the problem its checks found."""
    if table is None:
        return None
    try:
        return cls(**dict(table.model_dump(exclude_unset=True), **given))
    except (DriverError, TypeError, ValueError) as exc:
        problems.append(f"{where}: {exc}")
        return None


def _read_vehicle(data: Mapping[str, Any], head: Head, ok: bool, where: str, problems: list[str]) -> _Drive:
    """Vehicle scenario: ``[driver]`` (VehicleDriverSpec), ``[steering]``, one run of ``duration``."""
    if "segments" in data:
        problems.append(f"{where}: [[segments]] is for dynamometer scenarios only")
    kw = check(VehicleDriverTable, data.get("driver", {}), where, problems, root="driver")
    given: dict[str, Any] = {}
    if kw is not None:
        try:
            given["speed_profile"] = as_points(kw.speed_profile, f"{where} [driver].speed_profile")
        except DriverError as exc:
            problems.append(f"{where} [driver]: {exc}")
            kw = None
        if kw is not None and kw.split is not None:
            given["split"] = tuple(kw.split)
    driver = _build(VehicleDriverSpec, kw, f"{where} [driver]", problems, **given)
    st = check(SteeringTable, data.get("steering", {}), where, problems, root="steering")
    steering = _build(SteeringProfile, st, f"{where} [steering]", problems)
    segments: tuple[DynoSegment, ...] = ()
    if head.duration is None:  # absent (a wrong value is the head's problem)
        problems.append(f"{where} [scenario].duration: expected a finite number > 0 s, got None")
    elif ok:
        segments = (DynoSegment(throttle=0.0, duration=head.duration),)
    return _Drive(driver, steering, segments, VehicleQuick)


def _read_dyno(data: Mapping[str, Any], head: Head, where: str, problems: list[str]) -> _Drive:
    """Dynamometer scenario: ``[driver]`` (DynoDriverSpec) and the runs ``[[segments]]``."""
    if "steering" in data:
        problems.append(f"{where}: [steering] is for vehicle scenarios only")
    if isinstance(data.get("scenario"), dict) and "duration" in data["scenario"]:
        problems.append(
            f"{where} [scenario].duration: a dynamometer scenario's duration is the sum of "
            "its [[segments]]; remove the key"
        )
    kw = check(DynoDriverTable, data.get("driver", {}), where, problems, root="driver")
    driver = _build(DynoDriverSpec, kw, f"{where} [driver]", problems)
    raw_segs = data.get("segments", [])
    if not isinstance(raw_segs, list) or not raw_segs:
        problems.append(f"{where}: needs at least one [[segments]] entry (throttle, duration)")
        raw_segs = []
    segs = []
    for n, seg in enumerate(raw_segs):
        table = check(SegmentTable, seg, where, problems, root=f"[[segments]] #{n + 1}", tables=False)
        built = _build(DynoSegment, table, f"{where} [[segments]] #{n + 1}", problems)
        if built is not None:
            segs.append(built)
    if head.kind == "identification" and len(segs) < 2:
        problems.append(
            f"{where}: an identification scenario needs >= 2 [[segments]] (the last is held out "
            "for tuning the hyperparameters)"
        )
    return _Drive(driver, None, tuple(segs), DynoQuick)


def _read_quick(data: Mapping[str, Any], drive: _Drive, kind: str, where: str, problems: list[str]) -> dict[str, Any]:
    """``[quick]``: durations > 0 s; runs kept (``segments`` or ``keep_segments``, at least two
    for an identification scenario, the last being the held-out run)."""
    table = check(drive.quick, data.get("quick", {}), where, problems, root="quick")
    quick = {} if table is None else table.model_dump(exclude_none=True)
    least = 2 if kind == "identification" else 1
    kept = "(runs kept by --quick" + (", the last held out for tuning" if least == 2 else "") + ")"
    if "segments" in quick and quick["segments"] < least:
        problems.append(f"{where} [quick].segments: expected >= {least} {kept[:-1]}), got {quick['segments']!r}")
    keep, runs = quick.get("keep_segments"), len(drive.segments)
    if keep is not None and len(keep) < least:
        problems.append(f"{where} [quick].keep_segments: expected >= {least} run number(s) {kept[:-1]}), got {keep!r}")
    elif keep is not None and runs and keep[-1] > runs:
        problems.append(
            f"{where} [quick].keep_segments: expected increasing run numbers in 1..{runs} "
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
    tables = check(ScenarioFile, data, where, problems)
    head, ok = _read_head(data, path, problems)
    kind, plant = head.kind, head.plant
    sensors = _read_sensors(data, where, problems)
    refs = _references(data, tables.disturbance_reference if tables else None, kind, where, problems)
    drive = (
        _read_vehicle(data, head, ok, where, problems)
        if plant == "Vehicle4WIDEV"
        else _read_dyno(data, head, where, problems)
    )
    quick = _read_quick(data, drive, kind, where, problems)
    tracking = read_tracking(data, tables.tracking if tables else None, kind, where, problems)
    if kind == "tracking" and plant != "ChassisDynamometer":
        problems.append(
            f"{where} [scenario].plant: a tracking scenario runs on the "
            f"ChassisDynamometer (its force is measured), got {plant!r}"
        )
    raise_problems(problems)
    assert tables is not None  # (check() reported why it is None)
    return build_scenario(
        head,
        path,
        plant_parameters=dict(tables.plant_parameters),
        driver=drive.driver,
        steering=drive.steering,
        segments=drive.segments,
        sensors=sensors,
        references=refs,
        quick=quick,
        tracking=tracking,
    )


def raise_problems(problems: list[str]) -> None:
    """Raise the :class:`ScenarioError` of a file's problems, if any (one per line)."""
    if problems:
        raise ScenarioError("invalid scenario:\n  " + "\n  ".join(problems))


def build_scenario(head: Any, path: Path, **tables: Any) -> Scenario:
    """The :class:`Scenario` of a checked ``[scenario]`` table (``head``: name, title, kind,
    plant, dt, seed, ...) and the objects of the other tables (``tables`` override the head's
    values); its runs' timing checked, with and without ``--quick``."""
    given = {k: getattr(head, k) for k in ("name", "description", "kind", "plant", "dt", "seed", "score_from")}
    given.update(title=head.name if head.title is None else head.title, eig_every=head.eig_every, source=path)
    scenario = Scenario(**dict(given, **tables))
    raise_problems(_timing_problems(scenario, str(path)))
    if scenario.quick:
        raise_problems(_timing_problems(scenario.quick_version(), str(path), " with --quick ([quick])"))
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
