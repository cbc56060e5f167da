"""The tables of a scenario file, declared (:mod:`testbench.schema`): keys, types, units, ranges.

What depends on the plant or the kind (which driver, the runs kept by ``--quick``, the reference
levels a kind needs) and the driver's own checks (:mod:`testbench.sim.driver`) stay with the
loader, :mod:`testbench.scenarios`.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import AfterValidator, Field, model_validator

from ..schema import Table, dataclass_table, quantity
from ..sim.driver import DynoDriverSpec, DynoSegment, SteeringProfile, VehicleDriverSpec
from .tracking import TrackingTable

__all__ = ["DynoDriverTable", "DynoQuick", "Head", "References", "ScenarioFile", "SegmentTable", "SteeringTable"]
__all__ += ["RecordedFile", "RecordedHead", "VehicleDriverTable", "VehicleQuick"]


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


class References(Table):
    """``[disturbance_reference]``: the reference levels r_c of the disturbance cases."""

    U: float | None = quantity(None, unit="V", ge=0)
    i: float | None = quantity(None, unit="A", ge=0)
    w: float | None = quantity(None, unit="rad/s", ge=0)
    Fx: float | None = quantity(None, unit="N", ge=0)


class VehicleQuick(Table):
    """``[quick]`` of a vehicle scenario."""

    duration: float | None = quantity(None, unit="s", gt=0)


def _run_numbers(runs: list[int]) -> list[int]:
    if not runs or runs[0] < 1 or any(b <= a for a, b in zip(runs, runs[1:])):
        raise ValueError(f"expected increasing run numbers (the [[segments]] entries, numbered from 1), got {runs!r}")
    return runs


class DynoQuick(Table):
    """``[quick]`` of a dynamometer scenario (how many runs an identification scenario keeps,
    and that the run numbers exist, is checked by the loader)."""

    segment_duration: float | None = quantity(None, unit="s", gt=0)
    segments: int | None = Field(None, description="the first runs kept")
    keep_segments: Annotated[list[int], AfterValidator(_run_numbers)] | None = None

    @model_validator(mode="after")
    def _one_of(self) -> DynoQuick:
        if self.segments is not None and self.keep_segments is not None:
            raise ValueError("give either 'segments' (the first runs) or 'keep_segments', not both")
        return self


#: the tables of the driver, the steering and a run: from their dataclasses
VehicleDriverTable = dataclass_table(VehicleDriverSpec, speed_profile=list[Any])
DynoDriverTable = dataclass_table(DynoDriverSpec)
SteeringTable = dataclass_table(SteeringProfile)
SegmentTable = dataclass_table(DynoSegment)


class ScenarioFile(Table):
    """A scenario file: its tables; those that depend on the kind or the plant are read further
    by the loader."""

    scenario: Any = None
    quick: Any = None
    plant_parameters: dict[str, float] = Field({}, description="FMU parameter start values")
    driver: Any = None
    steering: Any = None
    segments: Any = None
    sensors: Any = None
    disturbance_reference: References = References()
    tracking: TrackingTable | None = None


class RecordedHead(Table):
    """``[scenario]`` of a recorded scenario (``kind = "recorded"``): no driver, sensors or plant
    run, the log is what was measured."""

    name: str = Field(..., description="the file name stem")
    title: str | None = None
    description: str = ""
    kind: Literal["recorded"]
    plant: Literal["Vehicle4WIDEV", "ChassisDynamometer"] | None = None
    dt: float | None = quantity(None, unit="s", gt=0, help="the campaign's sample time (default: the log's)")
    score_from: float = quantity(0.5, unit="s", ge=0, help="earlier samples of each run are not scored")
    seed: int = quantity(0, ge=0, help="the base seed")
    eig_every: int = quantity(10, ge=1, help="eigenvalues recorded every this many samples")


class RecordedFile(Table):
    """A recorded scenario file (:mod:`testbench.scenarios.recorded` reads ``[recorded]``)."""

    scenario: RecordedHead
    recorded: Any = None
    plant_parameters: dict[str, float] = Field({}, description="FMU parameter start values")
    disturbance_reference: References = References()
