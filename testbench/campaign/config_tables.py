"""The tables of a campaign file, declared (:mod:`testbench.schema`): keys, types, ranges, units.

The checks across tables (a plug-in id that is an estimator FMU's, the optional methods, the
variants' factors) are :meth:`ConfigFile._across`. What other files decide (a scenario that
must exist and be of the right kind, a method's search space, what an FMU or a plug-in's class
holds) is checked by :mod:`testbench.campaign.config` once the file has passed these
declarations.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import AfterValidator, Field, model_validator

from estimators.registry import METHODS

from ..estimator_fmu.external import EstimatorFmuTable
from ..plant.inspection import SOLVERS
from ..rundir import TRACE_PRECISIONS, TRACES, TRACES_DEFAULT
from ..schema import Problems, Table, choice, distinct, entries, existing_path, matching, quantity, retired
from ..sim.disturbances import CASES, InterferenceTable
from .plugins import PluginTable

__all__ = ["MAX_REPEATS", "PLANTS", "RESERVED_IDS", "TUNING_METRICS", "VARIANTS", "ConfigFile"]

MAX_REPEATS = 1000
#: plant variants: the nominal plant (the FMU as built, with the scenario's parameters) and one
#: whose parameters differ from those the model-based methods are given
VARIANTS = ("nominal", "deviated")
#: plants a campaign may replace by an FMU of its own ([plants.<name>])
PLANTS = ("ChassisDynamometer", "Vehicle4WIDEV")
TUNING_METRICS = ("rmse", "mae", "mse", "max_abs")

_Method = Annotated[str, choice(METHODS, "method")]
#: ids no plug-in or estimator FMU may take: they would be read as something else in the trace
#: columns fx_<id>_<wheel> (the true and the measured force) and as the reference ``ref``
RESERVED_IDS = ("true", "meas", "ref")
_ID = r"[a-z][a-z0-9_]*"


def _new_method(ident: str) -> str:
    """The id of a further method, a plug-in's or an estimator FMU's: free for it."""
    if ident in METHODS or ident in RESERVED_IDS:
        what = "a built-in method" if ident in METHODS else f"reserved ({', '.join(map(repr, RESERVED_IDS))})"
        raise ValueError(f"the id {ident!r} is {what}; choose another name")
    return ident


_NewMethod = Annotated[
    str, matching(_ID, "an id of lower case letters, digits and _, starting with a letter"), AfterValidator(_new_method)
]


class CampaignTable(Table):
    """``[campaign]``."""

    name: str | None = Field(None, description="part of the run directory's name")
    description: str = ""
    identification: str = Field(..., description="the identification scenario, on the ChassisDynamometer")
    manoeuvres: Annotated[list[str], distinct("scenario")] = entries(..., item="scenario", help="validation scenarios")
    cases: Annotated[list[Annotated[str, choice(CASES, "case")]], distinct("case")] = list(CASES)
    methods: Annotated[list[_Method], distinct("method")] = entries(list(METHODS), item="method")
    seed: int = quantity(0, ge=0, help="the campaign seed")
    scenario_dirs: list[Annotated[str, existing_path("scenario folder or file", folder=None)]] = Field(
        [], description="scenario folders or files, relative to the file"
    )
    solver: Literal[tuple(SOLVERS)] = Field("cvode", description="the plant integrator")  # type: ignore[valid-type]
    quick: bool = False
    compare: list[Any] = Field([], description="[[method, reference], ...]: extra paired comparisons")
    variants: Annotated[list[Annotated[str, choice(VARIANTS, "plant variant", "variants")]], distinct("variant")] = (
        entries(["nominal"], item="plant variant")
    )
    repeats: int = quantity(1, ge=1, le=MAX_REPEATS, help="runs of every cell")
    tracking: Annotated[list[str], distinct("scenario")] = Field([], description="tracking scenarios")
    traces: Literal[tuple(TRACES)] = Field(  # type: ignore[valid-type]
        TRACES_DEFAULT, description="which cells keep their traces.parquet"
    )
    trace_precision: Literal[tuple(TRACE_PRECISIONS)] = Field(  # type: ignore[valid-type]
        TRACE_PRECISIONS[0], description="float32: the estimates stored rounded"
    )
    optional: list[str] = Field([], description="methods whose failure in a cell does not fail the run")


class QuickTable(Table):
    """``[quick]``: what ``--quick`` changes besides the scenarios' ``[quick]`` tables."""

    repeats: int | None = quantity(None, ge=1, le=MAX_REPEATS, help="at most this many repeats")


class DisturbanceTable(Table):
    """``[disturbance]`` and ``[disturbance.interference]``."""

    level: float = quantity(0.05, ge=0, lt=1, help="noise level, a fraction of the reference levels")
    interference: InterferenceTable = InterferenceTable()


_NO_GRIDS = retired(
    "grids are no longer read; give each tuned hyperparameter's range instead, [tuning.space.<method>] "
    'knob = { low = ..., high = ..., scale = "log" } (docs/runs.md, section 4), or one value in '
    "[tuning.fixed.<method>]"
)


class TuningTable(Table):
    """``[tuning]``: one budget for every method (the fairness rule); the knobs of
    ``[tuning.space.<method>]`` are checked by :mod:`testbench.campaign.search_space`."""

    budget: int = quantity(48, ge=1, help="evaluations per method")
    metric: Literal[TUNING_METRICS] = "rmse"  # type: ignore[valid-type]  # the tuple's values, read at run time
    space: dict[_Method, dict[str, Any]] = Field(
        default_factory=dict, description="of methods ([tuning.space.<method>] knob = ...)"
    )
    fixed: dict[_Method, dict[str, Any]] = Field(
        default_factory=dict, description="of methods ([tuning.fixed.<method>] key = ...)"
    )
    grid: Annotated[Any, _NO_GRIDS] = Field(default=None, exclude=True)


class PlantTable(Table):
    """``[plants.<name>]``: an FMU instead of the built-in plant (paths relative to the file)."""

    fmu: Annotated[str, existing_path("FMU file")] = Field(..., description="the FMU file")
    signals: Annotated[str, existing_path("mapping file")] | None = Field(None, description="the signal mapping file")


def _variant_name(name: str) -> str:
    if name == "nominal":
        raise ValueError("the nominal variant is the plant as given and has no factors")
    if name not in VARIANTS:
        raise ValueError(f"unknown plant variant {name!r}; valid variants: {list(VARIANTS)}")
    return name


_Factor = Annotated[float, quantity(..., gt=0, help="a factor on the nominal value")]


class ConfigFile(Table):
    """A campaign file (laid over the default one): its tables."""

    campaign: CampaignTable
    quick: QuickTable = QuickTable()
    disturbance: DisturbanceTable = DisturbanceTable()
    tuning: TuningTable = TuningTable()
    criteria: list[dict[str, Any]] = Field([], description="an array of tables [[criteria]]")
    plants: dict[Annotated[str, choice(PLANTS, "plant")], PlantTable] = Field(
        {}, description="of plants ([plants.<name>] fmu = ...)"
    )
    variants: dict[Annotated[str, AfterValidator(_variant_name)], dict[str, _Factor]] = Field(
        {}, description="of variants ([variants.deviated] motorKt = 0.94, ...)"
    )
    # what their FMUs and classes hold is checked by read_estimator_fmus and read_plugins
    estimator_fmus: dict[_NewMethod, EstimatorFmuTable] = Field(
        {}, description="of estimator FMUs ([estimator_fmus.<id>] fmu = ...)"
    )
    estimators: dict[_NewMethod, PluginTable] = Field(
        {}, description='of plug-ins ([estimators.<id>] class = "module:attr")'
    )

    @model_validator(mode="after")
    def _across(self) -> ConfigFile:
        camp = self.campaign
        methods = [*camp.methods, *self.estimators, *self.estimator_fmus]
        found = [
            (("estimators", i), f"the id {i!r} is an estimator FMU's too ([estimator_fmus.{i}])")
            for i in self.estimators
            if i in self.estimator_fmus
        ]
        found += [
            (("campaign", "optional"), f"{m!r} is not a method of this campaign; its methods: {methods}")
            for m in camp.optional
            if m not in methods
        ]
        found += [
            (("campaign", "variants"), f"{v!r} needs its factors in [variants.{v}]")
            for v in camp.variants
            if v != "nominal" and not self.variants.get(v)
        ]
        Problems.raise_any(found)
        return self
