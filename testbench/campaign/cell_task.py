"""A cell as a task: :class:`CellTask` in (everything the cell needs, picklable), and
:class:`CellOutcome` out (its results, or its error): what the campaign hands an executor and
gets back (:func:`testbench.campaign.cells.execute_cell` runs it), and the cell ids.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import pandas as pd

from estimators.edwm import EDWMParams

from ..rundir.records import CellStatus, EstimatorsRecord, MethodTuning
from ..scenarios import Scenario
from ..sim.disturbances import DisturbanceCase

__all__ = ["CellTask", "CellOutcome", "cell_id_of"]


def cell_id_of(manoeuvre: str, case: str, variant: str | None = None, repeat: int | None = None) -> str:
    """``<manoeuvre>__<case>[__<variant>][__r<repeat>]`` (docs/architecture.md): the variant and
    the repeat are given only when the campaign has more than one of them."""
    return (
        f"{manoeuvre}__{case}"
        + (f"__{variant}" if variant is not None else "")
        + (f"__r{int(repeat)}" if repeat is not None else "")
    )


@dataclass
class CellTask:
    """Everything one cell needs (picklable).

    Attributes
    ----------
    cell_id : str
    scenario : Scenario
    case : DisturbanceCase
    methods : tuple of str
    seed : int
        Seed of the cell's random streams.
    fmu_path : str
        Plant FMU.
    signals : str or None
        Signal-mapping TOML of a third-party FMU (None: built-in map).
    solver : str
        Plant integrator.
    params : EDWMParams
        Nominal EDWM parameters: what the model-based methods are given.
    spaces : dict method -> {"space": knob -> range, "fixed": keyword -> value}
        Identification cells: what the tuner searches per method
        (:meth:`testbench.campaign.config.CampaignConfig.tuning_spec`).
    tuning_metric : str
    tuning_budget : int
        Identification cells: the tuner's evaluations per method.
    ident_spec : dict or None
        Validation cells: what the identification cell of the same case chose:
        ``{"data": {"U", "Fx", "i", "w"} training arrays, "chosen": {method: point},
        "errors": {method: message}}`` and, when it comes from the identification cell just
        run, ``"fits": {method: IdentificationResult or None}``, the identifications that won the
        tuning (picklable, without their eigenvalue tracks), which the validation cells use as
        they are. Without ``"fits"`` (an identification cell finished in an earlier run,
        ``--resume``) the worker refits the winning identification from the training arrays and
        the chosen point (deterministic: the same fit, bit for bit).
    progress : object with ``put((cell_id, n))`` or None
    variant : str
        Plant variant (``docs/architecture.md``, "The variant and repeat axes").
    repeat : int
        Repeat number, from 0.
    estimator_fmus : dict id -> EstimatorFmuSpec
        Validation cells: estimator FMUs run as further methods on the cell's measurements
        (:mod:`testbench.estimator_fmu.external`).
    plant_parameters : dict FMU parameter -> value, or None
        What the plant FMU runs with (the scenario's ``[plant_parameters]`` and the variant's
        changes); None: the scenario's.
    true_params : EDWMParams or None
        The plant's own EDWM parameters with ``plant_parameters`` (its true eigenvalues); None:
        ``params`` (the nominal plant).
    plugins : dict id -> PluginSpec
        The Python plug-ins among ``methods`` (:mod:`testbench.campaign.plugins`).
    keep_traces : bool
        Whether the cell's folder keeps its ``traces.parquet`` (``[campaign] traces``,
        :func:`testbench.rundir.keeps_traces`); its rows of the metrics table are kept always.
    trace_precision : str
        ``"float64"`` (lossless) or ``"float32"``: the estimate columns stored rounded
        (``[campaign] trace_precision``, :data:`testbench.rundir.TRACE_PRECISIONS`).
    """

    cell_id: str
    scenario: Scenario
    case: DisturbanceCase
    methods: tuple[str, ...]
    seed: int
    fmu_path: str
    signals: str | None
    solver: str
    params: EDWMParams
    spaces: dict[str, dict[str, Any]] = field(default_factory=dict)
    tuning_metric: str = "rmse"
    tuning_budget: int = 1
    ident_spec: dict[str, Any] | None = None
    progress: Any = None
    variant: str = "nominal"
    repeat: int = 0
    estimator_fmus: dict[str, Any] = field(default_factory=dict)
    plant_parameters: dict[str, float] | None = None
    true_params: EDWMParams | None = None
    plugins: dict[str, Any] = field(default_factory=dict)
    keep_traces: bool = True
    trace_precision: str = "float64"

    @property
    def all_methods(self) -> tuple[str, ...]:
        """The methods scored: the built-in ones, then the estimator FMUs."""
        return self.methods + tuple(self.estimator_fmus)

    @property
    def kind(self) -> str:
        """``"identification"`` or ``"validation"``."""
        return self.scenario.kind

    @property
    def plant_values(self) -> dict[str, float]:
        """FMU parameters the plant runs with."""
        return dict(self.scenario.plant_parameters if self.plant_parameters is None else self.plant_parameters)

    @property
    def truth(self) -> EDWMParams:
        """The plant's own EDWM parameters (the nominal ones unless the variant changes them)."""
        return self.params if self.true_params is None else self.true_params

    def total_samples(self) -> int:
        """Samples simulated by the cell (for progress bars)."""
        return sum(self.scenario.samples(s) for s in self.scenario.segments)


@dataclass
class CellOutcome:
    """What a cell returns.

    Attributes
    ----------
    cell_id, manoeuvre, case, kind : str
    state : {"done", "failed"}
    error : str or None
    traceback : str or None
    wall_time_s : float
    traces : pandas.DataFrame or None
        The cell's traces while it runs; :func:`~testbench.campaign.cells.execute_cell` returns
        them encoded, in ``files`` (as ``tuning`` and ``estimators``).
    files : dict file name -> bytes
        Files of the cell's folder encoded where the cell ran
        (:func:`~testbench.campaign.cells.encode_files`), which the campaign's process only
        writes: ``traces.parquet``, ``eigenvalues.parquet``, ``tuning.json``,
        ``estimators.json`` as the cell has them.
    tracks : pandas.DataFrame or None
        Eigenvalue tracks (identification cells).
    tuning : dict method -> MethodTuning, or None
        Tuning record (identification cells).
    ident_spec : dict or None
        Identification cells: the ``ident_spec`` of the validation cells of the same case.
    estimators : EstimatorsRecord or None
        Validation cells: what each method's estimators started from, per wheel
        (``estimators.json``, :mod:`testbench.estimator_fmu.record`).
    info : dict
        Extra keys for ``status.json`` (seed, measurement error ratios, ...).
    variant, repeat : str, int
        As the task's.
    metrics : pandas.DataFrame or None
        Done cells: the cell's rows of the metrics table (:func:`~testbench.campaign.cells.metrics_of`), computed where
        the cell ran so that the table is assembled without reading the traces back; None when
        they could not be computed there (the assembly then computes them from the files and
        reports the problem).
    """

    cell_id: str
    manoeuvre: str
    case: str
    kind: str
    state: str
    error: str | None
    traceback: str | None
    wall_time_s: float
    traces: pd.DataFrame | None = None
    tracks: pd.DataFrame | None = None
    tuning: dict[str, MethodTuning] | None = None
    ident_spec: dict[str, Any] | None = None
    estimators: EstimatorsRecord | None = None
    info: dict[str, Any] = field(default_factory=dict)
    variant: str = "nominal"
    repeat: int = 0
    metrics: pd.DataFrame | None = None
    files: dict[str, bytes] = field(default_factory=dict)

    def status(self) -> CellStatus:
        """The ``status.json`` record (``info`` holds its further fields: a key the record does
        not declare is a TypeError here, at the writer)."""
        return CellStatus(
            cell_id=self.cell_id,
            manoeuvre=self.manoeuvre,
            case=self.case,
            variant=self.variant,
            repeat=self.repeat,
            kind=self.kind,
            state=self.state,
            error=self.error,
            wall_time_s=self.wall_time_s,
            **self.info,
        )
