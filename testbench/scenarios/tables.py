"""The tables of a scenario file, declared (:mod:`testbench.schema`) per plant and kind: keys,
types, units, ranges, the tables a plant or a kind refuses or needs, and the checks across
tables.

:data:`FILES` gives the schema of a file by the plant and kind of its ``[scenario]`` table.
The driver, the steering, the runs and the sensors are built while the file is checked
(:func:`testbench.schema.built`), so the checks of their dataclasses (:mod:`testbench.sim.driver`,
:mod:`testbench.sim.sensors`) are the file's problems too, named by their table. A recorded
file's schema (``kind = "recorded"``) is in :mod:`testbench.scenarios.recorded`.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import AfterValidator, Field, model_validator

from ..schema import Table, built, dataclass_table, quantity, refused
from ..sim.driver import DynoDriverSpec, DynoSegment, SteeringProfile, VehicleDriverSpec, as_points
from ..sim.sensors import SENSOR_TABLE, SensorSpec
from .tracking import TrackingTable

__all__ = ["FILES", "DynoFile", "DynoQuick", "Head", "References", "ScenarioFile", "VehicleFile", "VehicleQuick"]
__all__ += ["ForceReferences"]


class Head(Table):
    """``[scenario]``."""

    name: str = Field(..., description="the file name stem")
    title: str | None = None
    description: str = ""
    kind: Literal["identification", "validation", "tracking", "recorded"] = Field(...)
    plant: Literal["Vehicle4WIDEV", "ChassisDynamometer"] = Field(...)
    dt: float = quantity(1e-3, unit="s", gt=0, help="the sample time")
    duration: float | None = quantity(None, unit="s", gt=0, help="the run of a vehicle scenario")
    score_from: float = quantity(0.5, unit="s", ge=0, help="earlier samples of each run are not scored")
    seed: int = quantity(..., ge=0, help="the base seed")
    eig_every: int = quantity(10, ge=1, help="eigenvalues recorded every this many samples")


class VehicleHead(Head):
    """``[scenario]`` of a vehicle scenario: one run of ``duration``."""

    kind: Literal["identification", "validation"] = Field(
        ..., description="a tracking scenario runs on the ChassisDynamometer (its force is measured)"
    )
    duration: float = quantity(..., unit="s", gt=0, help="the run of a vehicle scenario")


class DynoHead(Head):
    """``[scenario]`` of a dynamometer scenario: its runs are the ``[[segments]]``."""

    duration: refused(  # type: ignore[valid-type]
        "a dynamometer scenario's duration is the sum of its [[segments]]; remove the key"
    ) = None


class References(Table):
    """``[disturbance_reference]``: the reference levels r_c of the disturbance cases."""

    U: float = quantity(..., unit="V", ge=0, help="reference level r_c of the voltages [V]")
    i: float = quantity(..., unit="A", ge=0, help="reference level r_c of the currents [A]")
    w: float = quantity(..., unit="rad/s", ge=0, help="reference level r_c of the wheel speeds [rad/s]")
    Fx: float | None = quantity(None, unit="N", ge=0, help="reference level r_c of the force [N]")


class ForceReferences(References):
    """``[disturbance_reference]`` of a run whose force is measured (identification, tracking)."""

    Fx: float = quantity(..., unit="N", ge=0, help="reference level r_c of the measured force [N], needed here")


#: a table left out is checked as empty: its required keys are named
_REFERENCES: Any = Field({}, validate_default=True)


class VehicleQuick(Table):
    """``[quick]`` of a vehicle scenario."""

    duration: float | None = quantity(None, unit="s", gt=0)


def _run_numbers(runs: list[int]) -> list[int]:
    if not runs or runs[0] < 1 or any(b <= a for a, b in zip(runs, runs[1:])):
        raise ValueError(f"expected increasing run numbers (the [[segments]] entries, numbered from 1), got {runs!r}")
    return runs


_RunNumbers = Annotated[list[int], AfterValidator(_run_numbers)]


class DynoQuick(Table):
    """``[quick]`` of a dynamometer scenario (the run numbers are checked against the runs by
    :class:`DynoFile`)."""

    segment_duration: float | None = quantity(None, unit="s", gt=0)
    segments: int | None = quantity(None, ge=1, help="the first runs kept by --quick")
    keep_segments: _RunNumbers | None = Field(default=None, description="the runs kept by --quick")

    @model_validator(mode="after")
    def _one_of(self) -> DynoQuick:
        if self.segments is not None and self.keep_segments is not None:
            raise ValueError("give either 'segments' (the first runs) or 'keep_segments', not both")
        return self


class IdentQuick(DynoQuick):
    """``[quick]`` of a dynamometer identification scenario: the last run kept is held out."""

    segments: int | None = quantity(None, ge=2, help="the first runs kept by --quick, the last held out for tuning")
    keep_segments: _RunNumbers | None = Field(
        default=None, min_length=2, description="the runs kept by --quick, the last held out for tuning"
    )


#: the tables of the driver, the steering and a run: from their dataclasses
VehicleDriverTable = dataclass_table(VehicleDriverSpec, speed_profile=Annotated[list[Any], AfterValidator(as_points)])
DynoDriverTable = dataclass_table(DynoDriverSpec)
SteeringTable = dataclass_table(SteeringProfile)
SegmentTable = dataclass_table(DynoSegment)


class ScenarioFile(Table):
    """A scenario file of an unknown plant or kind: the tables it may have, its head checked."""

    scenario: Head = Field({}, validate_default=True)
    quick: Any = None
    plant_parameters: Any = None
    driver: Any = None
    steering: Any = None
    segments: Any = None
    sensors: Any = None
    disturbance_reference: Any = None
    tracking: Any = None


class _File(Table):
    """What every built scenario file has."""

    plant_parameters: dict[str, float] = Field({}, description="FMU parameter start values")
    sensors: built(SENSOR_TABLE, SensorSpec.checked) = SensorSpec()  # type: ignore[valid-type]
    disturbance_reference: References = _REFERENCES
    tracking: refused('a table of tracking scenarios only (kind = "tracking")') = None  # type: ignore[valid-type]


class VehicleFile(_File):
    """A vehicle scenario: ``[driver]`` (VehicleDriverSpec), ``[steering]``, one run."""

    scenario: VehicleHead
    quick: VehicleQuick = VehicleQuick()
    driver: built(VehicleDriverTable, VehicleDriverSpec) = Field({}, validate_default=True)  # type: ignore[valid-type]
    steering: built(SteeringTable, SteeringProfile) = SteeringProfile()  # type: ignore[valid-type]
    segments: refused(  # type: ignore[valid-type]
        "[[segments]] are for dynamometer scenarios only (a vehicle scenario runs once, [scenario].duration)"
    ) = None


class VehicleIdentFile(VehicleFile):
    """A vehicle identification scenario: its force reference level too."""

    disturbance_reference: ForceReferences = _REFERENCES


class DynoFile(_File):
    """A dynamometer scenario: ``[driver]`` (DynoDriverSpec) and the runs ``[[segments]]``."""

    scenario: DynoHead
    quick: DynoQuick = DynoQuick()
    driver: built(DynoDriverTable, DynoDriverSpec) = DynoDriverSpec()  # type: ignore[valid-type]
    steering: refused("[steering] is for vehicle scenarios only") = None  # type: ignore[valid-type]
    segments: list[built(SegmentTable, DynoSegment)] = Field(  # type: ignore[valid-type]
        [], min_length=1, validate_default=True, json_schema_extra={"item": "[[segments]] entry (throttle, duration)"}
    )

    @model_validator(mode="after")
    def _runs_kept(self) -> DynoFile:
        keep, runs = self.quick.keep_segments, len(self.segments)
        if keep is not None and keep[-1] > runs:
            raise ValueError(
                f"[quick].keep_segments: expected increasing run numbers in 1..{runs} "
                f"(the [[segments]] entries, numbered from 1), got {keep!r}"
            )
        return self


class DynoIdentFile(DynoFile):
    """A dynamometer identification scenario: >= 2 runs, the last held out for tuning."""

    quick: IdentQuick = IdentQuick()
    disturbance_reference: ForceReferences = _REFERENCES

    @model_validator(mode="after")
    def _held_out(self) -> DynoIdentFile:
        if len(self.segments) < 2:
            raise ValueError(
                "an identification scenario needs >= 2 [[segments]] (the last is held out for tuning "
                "the hyperparameters)"
            )
        return self


class TrackingFile(DynoFile):
    """A tracking scenario: a dynamometer run with its ``[tracking]`` table and force level."""

    disturbance_reference: ForceReferences = _REFERENCES
    tracking: TrackingTable = Field({}, validate_default=True)


#: the schema of a scenario file by its [scenario] plant and kind (a vehicle's kind "tracking"
#: is refused by its head)
FILES: dict[tuple[Any, Any], type[Table]] = {
    ("Vehicle4WIDEV", "validation"): VehicleFile,
    ("Vehicle4WIDEV", "identification"): VehicleIdentFile,
    ("Vehicle4WIDEV", "tracking"): VehicleFile,
    ("ChassisDynamometer", "validation"): DynoFile,
    ("ChassisDynamometer", "identification"): DynoIdentFile,
    ("ChassisDynamometer", "tracking"): TrackingFile,
}
