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

A file is checked against the schema of its plant and kind (:mod:`testbench.scenarios.tables`),
which builds its driver, steering, runs and sensors. Every problem found in a file is reported
at once, naming the file, the key, what was expected and what arrived (:class:`ScenarioError`).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from ..schema import check
from ..signals import WHEELS
from ..sim.driver import DynoDriverSpec, DynoSegment, SteeringProfile, VehicleDriverSpec
from ..sim.sensors import SensorSpec
from ..tomlfile import read_toml
from .tables import FILES, DynoFile, ScenarioFile, VehicleFile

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


def parse_scenario(path: Path | str) -> Scenario:
    """Read and validate one scenario file (all problems reported together) against the schema
    of its plant and kind (:data:`testbench.scenarios.tables.FILES`)."""
    path = Path(path)
    data = read_toml(path, ScenarioError, "scenario file")
    head = data["scenario"] if isinstance(data.get("scenario"), dict) else {}
    if head.get("kind") == "recorded":
        from .recorded import parse_recorded

        return parse_recorded(path, data)
    problems: list[str] = []
    schema = FILES.get((str(head.get("plant")), str(head.get("kind"))), ScenarioFile)  # (a list is no key)
    file = check(schema, data, str(path), problems)
    if "name" in head and head["name"] != path.stem:
        problems.append(f"{path} [scenario].name: must equal the file name stem {path.stem!r}, got {head['name']!r}")
    raise_problems(problems)
    assert isinstance(file, (VehicleFile, DynoFile))  # (a ScenarioFile has problems)
    vehicle = isinstance(file, VehicleFile)
    return build_scenario(
        file.scenario,
        path,
        plant_parameters=dict(file.plant_parameters),
        driver=file.driver,
        steering=file.steering if vehicle else None,
        segments=(DynoSegment(throttle=0.0, duration=file.scenario.duration),) if vehicle else tuple(file.segments),
        sensors=file.sensors,
        references=file.disturbance_reference.model_dump(exclude_none=True),
        quick=file.quick.model_dump(exclude_none=True),
        tracking={} if file.tracking is None else file.tracking.model_dump(),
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
