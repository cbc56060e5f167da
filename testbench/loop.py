"""The lockstep loop of one cell: plant -> sensors + disturbance -> estimators -> record ->
controller -> plant.

At every sample :math:`t_k = k\\,T_s` of every run (segment) of a scenario:

1. read the plant's outputs :math:`y_k` (clean truth);
2. the driver computes the plant inputs :math:`u_k` from :math:`y_k` (it sees the truth only,
   :mod:`testbench.driver`), to be held over :math:`[t_k, t_{k+1})`;
3. the sensor models measure the applied voltage :math:`U_k`, the current :math:`i_k` and the
   wheel speed :math:`\\omega_k` (and, on identification runs, the dynamometer's force), and the
   cell's disturbance arrays (computed in advance, :mod:`testbench.disturbances`) are added;
4. every estimator of every wheel is updated with the same measured :math:`(U_k, i_k, \\omega_k)`
   (``est.update(U, i, w) -> Fx_hat``), so all methods of a cell are compared on identical data;
   the measured voltage is the one held over the coming sample, which is the convention of the
   discrete EDWM :math:`x_{k+1} = A_d x_k + B_d U_k + D_d F_{x,k}`, :math:`y_k = x_k`;
5. everything is recorded; the inputs are set and the plant advances by :math:`T_s`.

No estimator is ever given an Fx signal here: the measured force of identification runs is
recorded (column ``fx_meas_FL``) for the identifier, which works on the recorded data
(:mod:`testbench.campaign.identification`). A plant without an input the driver sets or an
output the loop records is refused before the run with a :class:`CellError` naming the signal;
a plant error stops the cell with a :class:`CellError`. A method that cannot be built, raises, or returns a non-finite estimate is
stopped for that wheel (its column is NaN from then on) and the failure, naming the method,
wheel and time, is reported in ``failures``; the other methods go on, so one diverging
estimator does not hide the comparison of the others.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import pandas as pd

from .disturbances import DisturbanceCase, make_disturbance
from .driver import DynoDriver, VehicleDriver
from .scenarios import Scenario

__all__ = ["CellError", "Estimator", "LoopProfile", "simulate"]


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


def _channels(scenario: Scenario) -> dict[str, float]:
    refs = scenario.references
    out = {}
    for w in scenario.wheels:
        out[f"U_{w}"] = refs["U"]
        out[f"i_{w}"] = refs["i"]
        out[f"w_{w}"] = refs["w"]
    if scenario.kind == "identification":
        out["Fx_FL"] = refs["Fx"]
    return out


def _segment_seed(seed: int, segment: int) -> int:
    # distinct, reproducible seeds per run of a scenario
    return int(np.random.SeedSequence([int(seed), int(segment)]).generate_state(1)[0])


def _check_plant_signals(
    scenario: Scenario, s_idx: int, driver: Any, plant: Any, outputs: list[str]
) -> None:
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

    Returns
    -------
    pandas.DataFrame
        One row per sample; columns in ``docs/architecture.md`` plus ``segment``, ``scored``,
        ``U_true_<w>``, ``i_true_<w>``, ``w_true_<w>``, ``R_<w>`` (true winding resistance) and,
        for identification runs, ``fx_meas_FL`` (measured force).
    """
    frames = []
    t_offset = 0.0
    plant = plant_factory()
    try:
        for s_idx, seg in enumerate(scenario.segments):
            frames.append(
                _run_segment(
                    scenario, case, _segment_seed(seed, s_idx), s_idx, seg, t_offset, plant,
                    estimator_builder, methods, progress, profile,
                    failures if failures is not None else {},
                )
            )
            t_offset += scenario.samples(seg) * scenario.dt
    finally:
        plant.close()
    return pd.concat(frames, ignore_index=True)


def _run_segment(
    scenario: Scenario,
    case: DisturbanceCase,
    seed: int,
    s_idx: int,
    seg: Any,
    t_offset: float,
    plant: Any,
    estimator_builder: EstimatorBuilder | None,
    methods: tuple[str, ...],
    progress: Callable[[int], None] | None,
    profile: LoopProfile | None,
    failures: dict[str, str],
) -> pd.DataFrame:
    dt = scenario.dt
    n = scenario.samples(seg)
    wheels = scenario.wheels
    vehicle = scenario.plant == "Vehicle4WIDEV"
    dist = make_disturbance(case, _channels(scenario), n, dt, seed)
    sensors = scenario.sensors.build(dt, list(wheels))
    if vehicle:
        driver: Any = VehicleDriver(scenario.driver, scenario.steering, dt)
    else:
        driver = DynoDriver(
            scenario.driver, seg, dt, np.random.Generator(np.random.PCG64(np.random.SeedSequence([seed, 7])))
        )
    driver.reset()
    ests: dict[str, dict[str, Estimator]] = {}
    if estimator_builder is not None:
        for w in wheels:
            built = dict(estimator_builder(w))
            if tuple(built) != tuple(methods):
                raise CellError(
                    f"estimator builder returned methods {list(built)}, expected {list(methods)}"
                )
            ests[w] = built

    # signal names on the plant side
    if vehicle:
        names_i = {w: f"i_{w}" for w in wheels}
        names_w = {w: f"w_{w}" for w in wheels}
        names_fx = {w: f"Fx_{w}" for w in wheels}
        names_r = {w: f"R_{w}" for w in wheels}
        names_u = {w: f"U_{w}" for w in wheels}
    else:
        names_i, names_w, names_fx, names_r, names_u = (
            {"FL": "i"}, {"FL": "w"}, {"FL": "Fx"}, {"FL": "R"}, {"FL": "U"}
        )
    ident = scenario.kind == "identification"
    needed_out = [*names_i.values(), *names_w.values(), *names_fx.values(), *names_r.values()]
    if vehicle:
        needed_out += ["vx", "vy", "yaw_rate"]
    elif ident:
        needed_out.append("Fx_sensor")
    _check_plant_signals(scenario, s_idx, driver, plant, needed_out)

    plant.reset(0.0, inputs={names_u[w]: 0.0 for w in wheels} | ({"delta": 0.0} if vehicle else {}))
    out_names = list(plant.output_names)
    idx = {name: out_names.index(name) for name in out_names}
    in_names = list(plant.input_names)

    rec: dict[str, np.ndarray] = {}

    def col(name: str) -> np.ndarray:
        arr = np.empty(n)
        rec[name] = arr
        return arr

    t_col = col("t")
    c_u = {w: col(f"U_{w}") for w in wheels}
    c_i = {w: col(f"i_{w}") for w in wheels}
    c_w = {w: col(f"w_{w}") for w in wheels}
    c_ut = {w: col(f"U_true_{w}") for w in wheels}
    c_it = {w: col(f"i_true_{w}") for w in wheels}
    c_wt = {w: col(f"w_true_{w}") for w in wheels}
    c_fx = {w: col(f"fx_true_{w}") for w in wheels}
    c_r = {w: col(f"R_{w}") for w in wheels}
    c_est = {(m, w): col(f"fx_{m}_{w}") for w in wheels for m in methods}
    if vehicle:
        c_veh = {k: col(k) for k in ("vx", "vy", "yaw_rate")}
        c_delta = col("delta")
    else:
        c_roller = col("w_roller")
        c_fxm = col("fx_meas_FL") if ident else None
    # Python floats: indexing a list is several times cheaper than a numpy scalar per sample
    d_u = {w: dist[f"U_{w}"].tolist() for w in wheels}
    d_i = {w: dist[f"i_{w}"].tolist() for w in wheels}
    d_w = {w: dist[f"w_{w}"].tolist() for w in wheels}
    d_fx = dist["Fx_FL"].tolist() if "Fx_FL" in dist else None
    ix_i = {w: idx[names_i[w]] for w in wheels}
    ix_w = {w: idx[names_w[w]] for w in wheels}
    ix_fx = {w: idx[names_fx[w]] for w in wheels}
    ix_r = {w: idx[names_r[w]] for w in wheels}
    ix_fxs = idx.get("Fx_sensor")
    ix_roller = idx.get("w_roller")
    ix_veh = {k: idx[k] for k in ("vx", "vy", "yaw_rate")} if vehicle else {}
    vmeas, imeas, fmeas = sensors.voltage.measure, sensors.current.measure, sensors.force.measure
    smeas = {w: sensors.speed[w].measure for w in wheels}
    prof = profile
    clock = time.perf_counter
    est_items: dict[str, list] = {}
    for w in wheels:
        est_items[w] = []
        for m, est in ests.get(w, {}).items():
            if isinstance(est, BaseException):
                failures.setdefault(f"{m}/{w}", f"could not be built: {type(est).__name__}: {est}")
                c_est[(m, w)][:] = math.nan
            else:
                est_items[w].append((m, est))
    in_buf = np.zeros(len(in_names))
    in_pos = {name: in_names.index(name) for name in in_names}
    report_every = 100

    for k in range(n):
        t = k * dt
        if prof is not None:
            t0 = clock()
        y = plant.output_array()
        yl = y.tolist()
        ydict = dict(zip(out_names, yl))
        if prof is not None:
            t1 = clock()
            prof.plant += t1 - t0
        u = driver.command(t, ydict)
        if prof is not None:
            t2 = clock()
            prof.driver += t2 - t1
        meas = {}
        for w in wheels:
            U_true = u[names_u[w]]
            meas[w] = (
                vmeas(U_true) + d_u[w][k],
                imeas(yl[ix_i[w]]) + d_i[w][k],
                smeas[w](yl[ix_w[w]]) + d_w[w][k],
            )
        if prof is not None:
            t3 = clock()
            prof.sensors += t3 - t2
        for w in wheels:
            Um, im, wm = meas[w]
            dead = None
            for m, est in est_items[w]:
                if prof is not None:
                    te = clock()
                try:
                    fx_hat = float(est.update(Um, im, wm))
                    why = None if math.isfinite(fx_hat) else f"non-finite Fx estimate ({fx_hat!r})"
                except Exception as exc:  # one method failing must not stop the others
                    why = f"{type(exc).__name__}: {exc}"
                if prof is not None:
                    prof.estimators[m] = prof.estimators.get(m, 0.0) + clock() - te
                if why is not None:
                    failures.setdefault(f"{m}/{w}", f"{why} at t = {t_offset + t:.3f} s (run {s_idx + 1})")
                    c_est[(m, w)][k:] = math.nan
                    dead = (dead or []) + [m]
                    continue
                c_est[(m, w)][k] = fx_hat
            if dead:
                est_items[w] = [(m, e) for m, e in est_items[w] if m not in dead]
        if prof is not None:
            t4 = clock()
        t_col[k] = t_offset + t
        for w in wheels:
            Um, im, wm = meas[w]
            c_u[w][k] = Um
            c_i[w][k] = im
            c_w[w][k] = wm
            c_ut[w][k] = u[names_u[w]]
            c_it[w][k] = yl[ix_i[w]]
            c_wt[w][k] = yl[ix_w[w]]
            c_fx[w][k] = yl[ix_fx[w]]
            c_r[w][k] = yl[ix_r[w]]
        if vehicle:
            for key, arr in c_veh.items():
                arr[k] = yl[ix_veh[key]]
            c_delta[k] = u["delta"]
        else:
            c_roller[k] = yl[ix_roller] if ix_roller is not None else math.nan
            if c_fxm is not None:
                c_fxm[k] = fmeas(yl[ix_fxs]) + d_fx[k]
        if prof is not None:
            t5 = clock()
            prof.recording += t5 - t4
        for name, value in u.items():
            in_buf[in_pos[name]] = value
        plant.set_input_array(in_buf)
        try:
            plant.advance(dt)
        except Exception as exc:
            raise CellError(
                f"plant failed at t = {t_offset + t:.3f} s (run {s_idx + 1}): {exc}"
            ) from exc
        if prof is not None:
            prof.plant += clock() - t5
            prof.samples += 1
        if progress is not None and (k + 1) % report_every == 0:
            progress(report_every)
    if progress is not None and n % report_every:
        progress(n % report_every)
    rec["segment"] = np.full(n, s_idx, dtype=np.int32)
    rec["scored"] = np.arange(n) * dt >= scenario.score_from
    return pd.DataFrame(rec)
