"""The lockstep loop of one cell: plant -> sensors + disturbance -> estimators -> record ->
controller -> plant.

At every sample :math:`t_k = k\\,T_s` of every run (segment) of a scenario:

1. read the plant's outputs :math:`y_k` (clean truth);
2. the driver computes the plant inputs :math:`u_k` from :math:`y_k` (it sees the truth only,
   :mod:`testbench.sim.driver`), to be held over :math:`[t_k, t_{k+1})`;
3. the sensor models measure the applied voltage :math:`U_k`, the current :math:`i_k` and the
   wheel speed :math:`\\omega_k` (and, on identification runs, the dynamometer's force), and the
   cell's disturbance arrays (computed in advance, :mod:`testbench.sim.disturbances`) are added;
4. every estimator of every wheel is updated with the same measured :math:`(U_k, i_k, \\omega_k)`
   (``est.update(U, i, w) -> Fx_hat``), so all methods of a cell are compared on identical data;
   the measured voltage is the one held over the coming sample, which is the convention of the
   discrete EDWM :math:`x_{k+1} = A_d x_k + B_d U_k + D_d F_{x,k}`, :math:`y_k = x_k`;
5. everything is recorded; the inputs are set and the plant advances by :math:`T_s`.

No estimate feeds back into the plant or the driver, so step 4 need not run inside the loop:
by default (``estimators="after"``) every estimator runs after the run's last sample over the
recorded measured columns ``U_<w>``, ``i_<w>``, ``w_<w>`` (the very values step 4 would pass),
one method and wheel at a time, with :func:`estimators.batch.run_until_failure` (a fixed
model's observer in a compiled loop, one ``update`` per sample for the others). The estimates,
the failures and their messages are those of the lockstep path (``estimators="lockstep"``,
which calls every ``update`` inside the loop, sample by sample); an estimator whose attribute
``lockstep`` is true is always updated inside the loop.

No estimator is ever given an Fx signal here: the measured force of identification runs is
recorded (column ``fx_meas_FL``) for the identifier, which works on the recorded data
(:mod:`testbench.campaign.identification`). A plant without an input the driver sets or an
output the loop records is refused before the run with a :class:`CellError` naming the signal;
a plant error stops the cell with a :class:`CellError`. A method that cannot be built, raises,
or returns a non-finite estimate is stopped for that wheel (its column is NaN from then on) and
the failure, naming the method, wheel and time, is reported in ``failures``; the other methods go on, so one diverging
estimator does not hide the comparison of the others.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any, Literal, Protocol

import numpy as np
import pandas as pd

from estimators.batch import run_until_failure

from ..scenarios import Scenario
from .disturbances import DisturbanceCase, make_disturbance
from .driver import DynoDriver, DynoDriverSpec, VehicleDriver, VehicleDriverSpec

__all__ = ["CellError", "Estimator", "LoopProfile", "SignalLayout", "check_scenario_signals", "simulate"]


class CellError(RuntimeError):
    """A cell could not be completed (plant failure, non-finite estimate, ...)."""


class Estimator(Protocol):
    """What the loop needs of a per-wheel estimator (``estimators.pipeline``)."""

    def update(self, U: float, i: float, w: float) -> float:  # pragma: no cover - protocol
        ...

    def eigenvalues(self) -> Any:  # pragma: no cover - protocol
        ...


#: builds fresh estimators of one wheel for one run: wheel -> {method: estimator}
EstimatorBuilder = Callable[[str], Mapping[str, Estimator]]


@dataclass
class LoopProfile:
    """Wall time spent per part of the loop [s] (filled when passed to :func:`simulate`)."""

    plant: float = 0.0
    driver: float = 0.0
    sensors: float = 0.0
    estimators: dict[str, float] = field(default_factory=dict)
    recording: float = 0.0
    samples: int = 0

    def total(self) -> float:
        """Sum of all parts [s]."""
        return self.plant + self.driver + self.sensors + sum(self.estimators.values()) + self.recording


def _timed(
    update: Callable[[float, float, float], float], method: str, prof: LoopProfile
) -> Callable[[float, float, float], float]:
    """``update`` that adds its wall time to ``prof.estimators[method]``."""
    clock = time.perf_counter

    def call(U: float, i: float, w: float) -> float:
        t0 = clock()
        try:
            return update(U, i, w)
        finally:
            prof.estimators[method] = prof.estimators.get(method, 0.0) + clock() - t0

    return call


def failure_reason(fx: np.ndarray, stop: int, error: Exception | None) -> str:
    """Why an estimator failed at sample ``stop`` of a run, as the loop reports it: the
    exception its ``update`` raised, or the non-finite estimate ``fx[stop]`` it returned (the
    result of :func:`estimators.batch.run_until_failure`)."""
    if error is not None:
        return f"{type(error).__name__}: {error}"
    return f"non-finite Fx estimate ({float(fx[stop])!r})"


def _channels(scenario: Scenario) -> dict[str, float]:
    refs = scenario.references
    out = {}
    for w in scenario.wheels:
        out[f"U_{w}"] = refs["U"]
        out[f"i_{w}"] = refs["i"]
        out[f"w_{w}"] = refs["w"]
    if scenario.kind in ("identification", "tracking"):  # the measured force is recorded
        out["Fx_FL"] = refs["Fx"]
    return out


def _segment_seed(seed: int, segment: int) -> int:
    # distinct, reproducible seeds per run of a scenario
    return int(np.random.SeedSequence([int(seed), int(segment)]).generate_state(1)[0])


def _check_plant_signals(scenario: Scenario, s_idx: int, driver: Any, plant: Any, outputs: list[str]) -> None:
    """Raise :class:`CellError` when the plant lacks an input the driver of this run sets, or
    an output the loop records (``outputs``)."""
    where = f"scenario {scenario.name!r}" + (f" ({scenario.source})" if scenario.source else "")
    have_in = tuple(plant.input_names)
    missing = [name for name in driver.input_names if name not in have_in]
    listed = ", ".join(have_in) or "none"
    if missing == ["T_load"]:
        raise CellError(
            f"{where}, run {s_idx + 1}: the plant has no input signal 'T_load' (absorber torque "
            f"on the roller [N m], inputs: {listed}), but the scenario's 'load_excitation' is "
            f"{driver.load_amplitude:g} N m > 0; set load_excitation = 0 (in [driver], or in "
            "this run's [[segments]] entry) or map 'T_load' to an FMU input in the mapping file"
        )
    if missing:
        raise CellError(
            f"{where}, run {s_idx + 1}: the plant has no input signal(s) "
            f"{', '.join(map(repr, missing))} that the driver sets (inputs: {listed})"
        )
    have_out = tuple(plant.output_names)
    missing = [name for name in outputs if name not in have_out]
    if missing:
        raise CellError(
            f"{where}, run {s_idx + 1}: the plant has no output signal(s) "
            f"{', '.join(map(repr, missing))} that the loop records on {scenario.kind} runs of "
            f"{scenario.plant} (outputs: {', '.join(have_out) or 'none'}); map them in the mapping file"
        )


def check_scenario_signals(scenario: Scenario, input_names: Sequence[str], output_names: Sequence[str]) -> None:
    """Raise :class:`CellError` when a plant with these signals cannot run ``scenario``: an
    input the driver of one of its runs sets, or an output the loop records, is missing (the
    check every run makes on its plant, made for all runs at once before any runs)."""
    if scenario.recorded is not None:  # a replayed log runs no plant (testbench.sim.replay)
        return
    plant = SimpleNamespace(input_names=tuple(input_names), output_names=tuple(output_names))
    layout = SignalLayout.of(scenario)
    outputs = layout.required_outputs()
    for s_idx, seg in enumerate(scenario.segments):
        driver = _make_driver(scenario, layout.vehicle, seg, scenario.dt, lambda: np.random.default_rng(0))
        _check_plant_signals(scenario, s_idx, driver, plant, outputs)


def _make_driver(
    scenario: Scenario, vehicle: bool, seg: Any, dt: float, rng: Callable[[], np.random.Generator]
) -> VehicleDriver | DynoDriver:
    """The driver of one run of ``scenario``: the vehicle's (speed profile and steering) or the
    dynamometer's (segment ``seg``, its noise from the generator ``rng()`` makes); ``dt`` [s]."""
    spec = scenario.driver
    if vehicle:
        if not isinstance(spec, VehicleDriverSpec) or scenario.steering is None:
            raise CellError(f"scenario {scenario.name!r}: a vehicle run needs a vehicle [driver] and [steering]")
        return VehicleDriver(spec, scenario.steering, dt)
    if not isinstance(spec, DynoDriverSpec):
        raise CellError(f"scenario {scenario.name!r}: a dynamometer run needs a dynamometer [driver]")
    return DynoDriver(spec, seg, dt, rng())


@dataclass(frozen=True)
class SignalLayout:
    """Where the loop reads and writes each signal of a scenario's plant, and what it records.

    Per-wheel plant signals are ``<q>_<wheel>`` on the vehicle and ``<q>`` on the dynamometer
    (one wheel, named ``FL`` in the traces); the names of ``docs/architecture.md``.

    Attributes
    ----------
    wheels : tuple of str
    vehicle : bool
        Vehicle4WIDEV (else ChassisDynamometer).
    identification : bool
        An identification run (the dynamometer's measured force is recorded).
    """

    wheels: tuple[str, ...]
    vehicle: bool
    identification: bool

    #: per-wheel plant outputs the loop reads
    WHEEL_OUTPUTS = ("i", "w", "Fx", "R")
    #: vehicle-level outputs recorded as they are
    VEHICLE_OUTPUTS = ("vx", "vy", "yaw_rate")

    @classmethod
    def of(cls, scenario: Scenario) -> SignalLayout:
        """The layout of ``scenario``'s plant."""
        return cls(
            tuple(scenario.wheels), scenario.plant == "Vehicle4WIDEV", scenario.kind in ("identification", "tracking")
        )

    def plant_name(self, quantity: str, wheel: str) -> str:
        """Plant-side name of a per-wheel signal (``"U"``, ``"i"``, ``"w"``, ``"Fx"``, ``"R"``)."""
        return f"{quantity}_{wheel}" if self.vehicle else quantity

    def required_outputs(self) -> list[str]:
        """Plant outputs the loop records (a plant without one is refused before the run)."""
        out = [self.plant_name(q, w) for q in self.WHEEL_OUTPUTS for w in self.wheels]
        if self.vehicle:
            return out + list(self.VEHICLE_OUTPUTS)
        return out + (["Fx_sensor"] if self.identification else [])

    def initial_inputs(self) -> dict[str, float]:
        """Plant inputs at the reset of a run (no voltage, no steering)."""
        out = {self.plant_name("U", w): 0.0 for w in self.wheels}
        return out | ({"delta": 0.0} if self.vehicle else {})

    def columns(self, methods: tuple[str, ...]) -> list[str]:
        """Trace columns of a run, in table order (``segment`` and ``scored`` come last)."""
        per_wheel = ("U_{}", "i_{}", "w_{}", "U_true_{}", "i_true_{}", "w_true_{}", "fx_true_{}", "R_{}")
        cols = ["t"] + [f.format(w) for f in per_wheel for w in self.wheels]
        cols += [f"fx_{m}_{w}" for w in self.wheels for m in methods]
        if self.vehicle:
            return cols + list(self.VEHICLE_OUTPUTS) + ["delta"]
        return cols + ["w_roller"] + (["fx_meas_FL"] if self.identification else [])


@dataclass
class _Cell:
    """What every run of a cell shares (the arguments of :func:`simulate`)."""

    scenario: Scenario
    case: DisturbanceCase
    plant: Any
    layout: SignalLayout
    estimator_builder: EstimatorBuilder | None
    methods: tuple[str, ...]
    progress: Callable[[int], None] | None
    profile: LoopProfile | None
    failures: dict[str, str]
    estimators: Literal["after", "lockstep"] = "after"


#: where :func:`simulate` updates the estimators: after each run over its recorded
#: measurements, or inside the loop at every sample (the reference path)
ESTIMATOR_PATHS = ("after", "lockstep")


def simulate(
    scenario: Scenario,
    case: DisturbanceCase,
    seed: int,
    plant_factory: Callable[[], Any],
    estimator_builder: EstimatorBuilder | None = None,
    methods: tuple[str, ...] = (),
    progress: Callable[[int], None] | None = None,
    profile: LoopProfile | None = None,
    failures: dict[str, str] | None = None,
    estimators: Literal["after", "lockstep"] = "after",
) -> pd.DataFrame:
    """Run every segment of ``scenario`` in lockstep and return the traces.

    Parameters
    ----------
    scenario : Scenario
    case : DisturbanceCase
        Disturbance applied to the measured channels.
    seed : int
        Seed of the cell (disturbance streams and PRBS).
    plant_factory : callable
        Returns an open :class:`testbench.plant.Plant` (not yet reset); it is reset at the
        start of every segment and closed at the end.
    estimator_builder : callable, optional
        ``wheel -> {method: estimator}``, called at the start of every segment (a new run
        starts the estimators afresh). None: no estimators (identification data collection).
    methods : tuple of str
        Method ids, in column order (must match the builder's keys).
    progress : callable, optional
        Called with the number of samples done since the previous call.
    profile : LoopProfile, optional
        Filled with the wall time per part of the loop (adds a little overhead).
    failures : dict, optional
        Filled with ``"<method>/<wheel>" -> message`` for every estimator that failed (a builder
        may also return an exception instance in place of an estimator that could not be built).
    estimators : {"after", "lockstep"}
        ``"after"`` (default): the estimators of a run are updated after its last sample, over
        its recorded measurements; ``"lockstep"``: inside the loop, at every sample. The same
        traces and failures either way (module docstring).

    Returns
    -------
    pandas.DataFrame
        One row per sample; columns in ``docs/architecture.md`` plus ``segment``, ``scored``,
        ``U_true_<w>``, ``i_true_<w>``, ``w_true_<w>``, ``R_<w>`` (true winding resistance) and,
        for identification runs, ``fx_meas_FL`` (measured force).
    """
    if estimators not in ESTIMATOR_PATHS:
        raise ValueError(f"estimators must be one of {ESTIMATOR_PATHS}, got {estimators!r}")
    frames = []
    t_offset = 0.0
    plant = plant_factory()
    cell = _Cell(
        scenario,
        case,
        plant,
        SignalLayout.of(scenario),
        estimator_builder,
        tuple(methods),
        progress,
        profile,
        failures if failures is not None else {},
        estimators,
    )
    try:
        for s_idx, seg in enumerate(scenario.segments):
            frames.append(_Run(cell, s_idx, seg, t_offset, _segment_seed(seed, s_idx)).run())
            t_offset += scenario.samples(seg) * scenario.dt
    finally:
        plant.close()
    return pd.concat(frames, ignore_index=True)


class _Recorder:
    """The trace arrays of one run, filled sample by sample, and the per-column views the loop
    writes through (one dict lookup per wheel and sample, no column name built in the loop)."""

    def __init__(self, layout: SignalLayout, methods: tuple[str, ...], n: int) -> None:
        self.arrays = {name: np.empty(n) for name in layout.columns(methods)}
        a, wheels = self.arrays, layout.wheels
        self.t = a["t"]
        # per wheel: measured U, i, w; true U, i, w, Fx, R (the order of _Run._record)
        self.wheel = {
            w: tuple(a[f"{c}_{w}"] for c in ("U", "i", "w", "U_true", "i_true", "w_true", "fx_true", "R"))
            for w in wheels
        }
        self.estimate = {(m, w): a[f"fx_{m}_{w}"] for w in wheels for m in methods}
        self.vehicle = {k: a[k] for k in layout.VEHICLE_OUTPUTS} if layout.vehicle else {}
        self.delta = a.get("delta")
        self.roller = a.get("w_roller")
        self.fx_meas = a.get("fx_meas_FL")

    def frame(self, s_idx: int, scored: np.ndarray) -> pd.DataFrame:
        """The run's traces with its ``segment`` index and ``scored`` mask."""
        n = self.t.size
        return pd.DataFrame(self.arrays | {"segment": np.full(n, s_idx, dtype=np.int32), "scored": scored})


class _Run:
    """One run (segment) of a cell: its driver, sensors, disturbance and estimators, stepped."""

    REPORT_EVERY = 100  # samples between progress reports

    def __init__(self, cell: _Cell, s_idx: int, seg: Any, t_offset: float, seed: int) -> None:
        sc, lay = cell.scenario, cell.layout
        self.cell, self.s_idx, self.t_offset = cell, s_idx, t_offset
        self.dt, self.n, self.wheels = sc.dt, sc.samples(seg), lay.wheels
        dist = make_disturbance(cell.case, _channels(sc), self.n, self.dt, seed)
        self.sensors = sc.sensors.build(self.dt, list(self.wheels))
        self.driver: Any = _make_driver(
            sc,
            lay.vehicle,
            seg,
            self.dt,
            lambda: np.random.Generator(np.random.PCG64(np.random.SeedSequence([seed, 7]))),
        )
        self.driver.reset()
        ests = self._build_estimators()
        _check_plant_signals(sc, s_idx, self.driver, cell.plant, lay.required_outputs())
        plant = cell.plant
        plant.reset(0.0, inputs=lay.initial_inputs())
        self.out_names = list(plant.output_names)
        idx = {name: k for k, name in enumerate(self.out_names)}
        in_names = list(plant.input_names)
        self.in_pos = {name: k for k, name in enumerate(in_names)}
        self.in_buf = np.zeros(len(in_names))
        self.rec = _Recorder(lay, cell.methods, self.n)
        # Python floats: indexing a list is several times cheaper than a numpy scalar per sample
        self.dist = {w: tuple(dist[f"{c}_{w}"].tolist() for c in ("U", "i", "w")) for w in self.wheels}
        self.dist_fx = dist["Fx_FL"].tolist() if "Fx_FL" in dist else None
        # per wheel: plant input name of U; output indices of i, w, Fx, R
        self.u_name = {w: lay.plant_name("U", w) for w in self.wheels}
        self.ix = {w: tuple(idx[lay.plant_name(q, w)] for q in lay.WHEEL_OUTPUTS) for w in self.wheels}
        self.ix_fxs, self.ix_roller = idx.get("Fx_sensor"), idx.get("w_roller")
        # an identification run's measured force: its column, the sensor's output index, the disturbance
        self.fx_meas: tuple[np.ndarray, int, list[float]] | None = None
        if self.rec.fx_meas is not None:
            if self.ix_fxs is None or self.dist_fx is None:
                raise CellError(
                    f"{sc.name}: an identification run records the measured force, but the plant has no "
                    "output Fx_sensor or the case no force disturbance Fx_FL"
                )
            self.fx_meas = (self.rec.fx_meas, self.ix_fxs, self.dist_fx)
        self.ix_veh = {k: idx[k] for k in lay.VEHICLE_OUTPUTS} if lay.vehicle else {}
        self.smeas = {w: self.sensors.speed[w].measure for w in self.wheels}
        self.est_items, self.after = self._live_estimators(ests)
        self.rec_items = [(w, self.rec.wheel[w], self.ix[w], self.u_name[w]) for w in self.wheels]

    def _build_estimators(self) -> dict[str, dict[str, Estimator]]:
        cell = self.cell
        ests: dict[str, dict[str, Estimator]] = {}
        if cell.estimator_builder is None:
            return ests
        for w in self.wheels:
            built = dict(cell.estimator_builder(w))
            if tuple(built) != tuple(cell.methods):
                raise CellError(f"estimator builder returned methods {list(built)}, expected {list(cell.methods)}")
            ests[w] = built
        return ests

    def _live_estimators(
        self, ests: dict[str, dict[str, Estimator]]
    ) -> tuple[dict[str, list], dict[str, list[tuple[str, Estimator, np.ndarray]]]]:
        """Per wheel, the estimators updated inside the loop as (method, its ``update``, its
        trace column; ``update`` timed into the profile when there is one), and those that run
        after the run's last sample as (method, estimator, its trace column). An estimator that
        could not be built is a failure from t = 0."""
        out: dict[str, list] = {}
        after: dict[str, list[tuple[str, Estimator, np.ndarray]]] = {}
        prof, lockstep = self.cell.profile, self.cell.estimators == "lockstep"
        for w in self.wheels:
            out[w], after[w] = [], []
            for m, est in ests.get(w, {}).items():
                if isinstance(est, BaseException):
                    self.cell.failures.setdefault(f"{m}/{w}", f"could not be built: {type(est).__name__}: {est}")
                    self.rec.estimate[(m, w)][:] = math.nan
                elif lockstep or getattr(est, "lockstep", False) is True:
                    update = est.update if prof is None else _timed(est.update, m, prof)
                    out[w].append((m, update, self.rec.estimate[(m, w)]))
                else:
                    after[w].append((m, est, self.rec.estimate[(m, w)]))
        return out, after

    def run(self) -> pd.DataFrame:
        """Step the run's ``n`` samples; the traces of the run."""
        cell, prof, n = self.cell, self.cell.profile, self.n
        progress, every = cell.progress, self.REPORT_EVERY
        clock = time.perf_counter
        plant, vmeas, imeas = cell.plant, self.sensors.voltage.measure, self.sensors.current.measure
        out_names, smeas, dist, ix, u_name = self.out_names, self.smeas, self.dist, self.ix, self.u_name
        lockstep = any(self.est_items.values())
        for k in range(n):
            t = k * self.dt
            if prof is not None:
                t0 = clock()
            yl = plant.output_array().tolist()
            if prof is not None:
                t1 = clock()
                prof.plant += t1 - t0
            u = self.driver.command(t, dict(zip(out_names, yl)))
            if prof is not None:
                t2 = clock()
                prof.driver += t2 - t1
            meas = {}
            for w in self.wheels:
                d_u, d_i, d_w = dist[w]
                ixw = ix[w]
                meas[w] = (vmeas(u[u_name[w]]) + d_u[k], imeas(yl[ixw[0]]) + d_i[k], smeas[w](yl[ixw[1]]) + d_w[k])
            if prof is not None:
                t3 = clock()
                prof.sensors += t3 - t2
            if lockstep:
                self._estimate(k, t, meas)
            if prof is not None:
                t4 = clock()
            self._record(k, t, u, yl, meas)
            if prof is not None:
                t5 = clock()
                prof.recording += t5 - t4
            self._advance(t, u)
            if prof is not None:
                prof.plant += clock() - t5
                prof.samples += 1
            if progress is not None and (k + 1) % every == 0:
                progress(every)
        if progress is not None and n % every:
            progress(n % every)
        self._estimate_after()
        return self.rec.frame(self.s_idx, np.arange(n) * self.dt >= cell.scenario.score_from)

    def _estimate_after(self) -> None:
        """The estimators of ``self.after`` over the run's recorded measurements, one method and
        wheel at a time (:func:`estimators.batch.run_until_failure`); a failing one is stopped
        at its failing sample (NaN from there on) and reported as :meth:`_estimate` reports it,
        the failures of the run in the order the lockstep path meets them (by sample, then
        wheel, then method)."""
        prof, clock = self.cell.profile, time.perf_counter
        stops: list[tuple[int, int, int, str, str, str]] = []
        for w_idx, (w, items) in enumerate(self.after.items()):
            U, i, wm = self.rec.wheel[w][:3]
            for m_idx, (m, est, col) in enumerate(items):
                t0 = clock()
                fx, stop, error = run_until_failure(est, U, i, wm)
                if prof is not None:
                    prof.estimators[m] = prof.estimators.get(m, 0.0) + clock() - t0
                col[:stop] = fx[:stop]
                if stop < self.n:
                    stops.append((stop, w_idx, m_idx, m, w, failure_reason(fx, stop, error)))
        for k, _, _, m, w, why in sorted(stops):
            self._stop(m, w, k, k * self.dt, why, None)

    def _estimate(self, k: int, t: float, meas: Mapping[str, tuple[float, float, float]]) -> None:
        """Every live estimator of every wheel on the same measured sample; a failing one is
        stopped for its wheel (NaN from here on) and reported."""
        isfinite = math.isfinite
        for w, items in self.est_items.items():
            Um, im, wm = meas[w]
            dead = None
            for m, update, col in items:
                try:
                    fx_hat = float(update(Um, im, wm))
                except Exception as exc:  # one method failing must not stop the others
                    dead = self._stop(m, w, k, t, failure_reason(col, k, exc), dead)
                    continue
                col[k] = fx_hat
                if not isfinite(fx_hat):
                    dead = self._stop(m, w, k, t, failure_reason(col, k, None), dead)
            if dead:
                self.est_items[w] = [item for item in items if item[0] not in dead]

    def _stop(self, m: str, w: str, k: int, t: float, why: str, dead: list[str] | None) -> list[str]:
        """Record method ``m`` of wheel ``w`` as failed at sample ``k`` (NaN from there on);
        ``dead`` with ``m`` added."""
        self.cell.failures.setdefault(f"{m}/{w}", f"{why} at t = {self.t_offset + t:.3f} s (run {self.s_idx + 1})")
        self.rec.estimate[(m, w)][k:] = math.nan
        return (dead or []) + [m]

    def _record(
        self, k: int, t: float, u: Mapping[str, float], yl: list[float], meas: Mapping[str, tuple[float, float, float]]
    ) -> None:
        rec = self.rec
        rec.t[k] = self.t_offset + t
        for w, (c_u, c_i, c_w, c_ut, c_it, c_wt, c_fx, c_r), (i_ix, w_ix, fx_ix, r_ix), uw in self.rec_items:
            c_u[k], c_i[k], c_w[k] = meas[w]
            c_ut[k] = u[uw]
            c_it[k] = yl[i_ix]
            c_wt[k] = yl[w_ix]
            c_fx[k] = yl[fx_ix]
            c_r[k] = yl[r_ix]
        if rec.delta is not None:  # the vehicle
            for key, arr in rec.vehicle.items():
                arr[k] = yl[self.ix_veh[key]]
            rec.delta[k] = u["delta"]
        elif rec.roller is not None:  # the dynamometer
            rec.roller[k] = yl[self.ix_roller] if self.ix_roller is not None else math.nan
            if self.fx_meas is not None:
                col, ix_fxs, dist_fx = self.fx_meas
                col[k] = self.sensors.force.measure(yl[ix_fxs]) + dist_fx[k]

    def _advance(self, t: float, u: Mapping[str, float]) -> None:
        in_buf, in_pos = self.in_buf, self.in_pos
        for name, value in u.items():
            in_buf[in_pos[name]] = value
        plant = self.cell.plant
        plant.set_input_array(in_buf)
        try:
            plant.advance(self.dt)
        except Exception as exc:
            raise CellError(f"plant failed at t = {self.t_offset + t:.3f} s (run {self.s_idx + 1}): {exc}") from exc
