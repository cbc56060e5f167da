"""Sensor models between the plant's true signals and what the estimators measure.

The paper's bench (Wang et al. 2025, section 2.2) measures the bus voltage and the motor current
with current/voltage sensors, the wheel speed by gear-pulse counting, and the tire force with the
dynamometer's torque analysis. Models here:

* :class:`QuantisedSensor`: ideal transducer followed by an ADC of resolution ``lsb``
  (round to nearest) and saturation at ``+-full_scale``. Used for voltage [V], current [A] and the
  dynamometer force [N].
* :class:`GearPulseSpeedSensor`: a toothed wheel with ``teeth`` teeth read by a pulse pickup.
  The angle is the trapezoidal integral of the true speed; every crossing of a multiple of
  :math:`\\Delta\\theta = 2\\pi / \\text{teeth}` is an edge, time-stamped by a timer of
  resolution ``timer_tick`` [s] (linear interpolation inside the sample, then floor to the tick).
  With ``method = "period"`` the speed is :math:`m\\,\\Delta\\theta / (t_e - t_{e-m})` over the
  last ``edges`` = m edges, held until the next edge and bounded above by
  :math:`\\Delta\\theta / (t - t_e)` so that it decays to zero when the wheel stops; with
  ``method = "count"`` it is the number of edges in the last ``window`` seconds times
  :math:`\\Delta\\theta / \\text{window}` (quantisation step :math:`\\Delta\\theta/\\text{window}`).
  Direction is known (quadrature pickup), so edges are counted with sign.

Sensors are deterministic; random disturbances are added afterwards (:mod:`testbench.sim.disturbances`).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from ..schema import dataclass_table, read_as

__all__ = [
    "SensorError",
    "QuantisedSensor",
    "GearPulseSpeedSensor",
    "SensorSpec",
    "SensorSet",
    "SENSOR_TABLE",
    "quantisation_rms",
]


class SensorError(ValueError):
    """A sensor definition is invalid."""


def _positive(name: str, value: float, allow_zero: bool = False) -> float:
    value = float(value)
    ok = value >= 0 if allow_zero else value > 0
    if not (math.isfinite(value) and ok):
        bound = ">= 0" if allow_zero else "> 0"
        raise SensorError(f"sensor parameter {name!r} must be finite and {bound}, got {value!r}")
    return value


@dataclass
class QuantisedSensor:
    """ADC model: round to ``lsb`` and clip to ``+-full_scale``.

    Parameters
    ----------
    lsb : float
        Resolution [signal unit]; 0 means no quantisation.
    full_scale : float
        Saturation limit [signal unit]; ``inf`` means none.
    """

    lsb: float = 0.0
    full_scale: float = math.inf

    def __post_init__(self) -> None:
        _positive("lsb", self.lsb, allow_zero=True)
        if not (self.full_scale > 0):  # inf allowed: no saturation
            raise SensorError(f"sensor parameter 'full_scale' must be > 0, got {self.full_scale!r}")

    def measure(self, value: float) -> float:
        """Measured value of the true ``value`` [signal unit]."""
        if self.lsb > 0:
            value = round(value / self.lsb) * self.lsb
        if value > self.full_scale:
            return self.full_scale
        if value < -self.full_scale:
            return -self.full_scale
        return value


@dataclass
class GearPulseSpeedSensor:
    """Wheel speed from gear-pulse edges (see the module docstring).

    Parameters
    ----------
    dt : float
        Sample time [s].
    teeth : int
        Teeth (pulses) per revolution [-].
    method : {"period", "count"}
    edges : int
        Edges averaged by the period method [-].
    window : float
        Counting window of the count method [s]; a whole number of sample times.
    timer_tick : float
        Edge time-stamp resolution of the period method [s]; 0 = exact.
    """

    dt: float
    teeth: int = 96
    method: str = "period"
    edges: int = 2
    window: float = 0.02
    timer_tick: float = 1e-6
    _theta: float = field(default=0.0, init=False, repr=False)
    _w_prev: float = field(default=0.0, init=False, repr=False)
    _t: float = field(default=0.0, init=False, repr=False)
    _edge_times: deque = field(default_factory=deque, init=False, repr=False)
    _edge_sign: float = field(default=1.0, init=False, repr=False)
    _held: float = field(default=0.0, init=False, repr=False)
    _counts: deque = field(default_factory=deque, init=False, repr=False)
    _count_sum: int = field(default=0, init=False, repr=False)
    _started: bool = field(default=False, init=False, repr=False)

    def __post_init__(self) -> None:
        _positive("dt", self.dt)
        if int(self.teeth) != self.teeth or self.teeth < 1:
            raise SensorError(f"sensor parameter 'teeth' must be a positive integer, got {self.teeth!r}")
        if self.method not in ("period", "count"):
            raise SensorError(f"wheel speed sensor 'method' must be 'period' or 'count', got {self.method!r}")
        if int(self.edges) != self.edges or self.edges < 1:
            raise SensorError(f"sensor parameter 'edges' must be a positive integer, got {self.edges!r}")
        _positive("window", self.window)
        _positive("timer_tick", self.timer_tick, allow_zero=True)
        if self.method == "count" and self.window < self.dt:
            raise SensorError(f"count window {self.window} s is shorter than the sample time {self.dt} s")
        self._dtheta = 2.0 * math.pi / self.teeth
        self._nwin = max(1, int(round(self.window / self.dt)))
        if self.method == "count" and not math.isclose(self._nwin * self.dt, self.window, rel_tol=1e-9):
            raise SensorError(
                f"sensor parameter 'window' ({self.window} s) of the count method must be a whole "
                f"number of sample times ({self.dt} s)"
            )
        self.reset()

    def reset(self, w0: float = 0.0) -> None:
        """Restart at angle 0 with the speed ``w0`` [rad/s] (the held reading starts at ``w0``)."""
        self._theta = 0.0
        self._w_prev = float(w0)
        self._t = 0.0
        self._edge_times = deque(maxlen=self.edges + 1)
        self._edge_sign = 1.0
        self._held = float(w0)
        self._counts = deque([0] * self._nwin, maxlen=self._nwin)
        self._count_sum = 0
        self._started = False

    def measure(self, w: float) -> float:
        """Advance by one sample with true speed ``w`` [rad/s]; return the measured speed [rad/s].

        The first call only sets the initial speed (no time has elapsed yet) and returns it.
        """
        if not self._started:
            self._started = True
            self._w_prev = w
            # the pickup has been running before the record starts: it reads the initial speed
            self._held = w
            return self._held
        th0 = self._theta
        th1 = th0 + 0.5 * (self._w_prev + w) * self.dt
        t0 = self._t
        self._theta, self._w_prev, self._t = th1, w, t0 + self.dt
        k0 = math.floor(th0 / self._dtheta)
        k1 = math.floor(th1 / self._dtheta)
        n_edges = k1 - k0
        if self.method == "count":
            self._count_sum += n_edges - self._counts[0]
            self._counts.append(n_edges)
            self._held = self._count_sum * self._dtheta / self.window
            return self._held
        # period method: time-stamp each edge crossed in (t0, t1]
        if n_edges != 0:
            step = 1 if n_edges > 0 else -1
            sign = float(step)
            if sign != self._edge_sign:
                self._edge_times.clear()
                self._edge_sign = sign
            for k in range(k0 + (1 if step > 0 else 0), k1 + (1 if step > 0 else 0), step):
                theta_e = k * self._dtheta
                frac = (theta_e - th0) / (th1 - th0)
                te = t0 + frac * self.dt
                if self.timer_tick > 0:
                    te = math.floor(te / self.timer_tick) * self.timer_tick
                self._edge_times.append(te)
            if len(self._edge_times) >= 2:
                span = self._edge_times[-1] - self._edge_times[0]
                if span > 0:
                    self._held = sign * (len(self._edge_times) - 1) * self._dtheta / span
        # no new edge: the speed cannot exceed one tooth over the time since the last edge
        if self._edge_times:
            since = self._t - self._edge_times[-1]
            if since > 0:
                bound = self._dtheta / since
                if abs(self._held) > bound:
                    self._held = math.copysign(bound, self._held)
        return self._held


@dataclass(frozen=True)
class SensorSpec:
    """Sensor parameters of a scenario (``[sensors]`` table).

    Attributes
    ----------
    voltage_lsb, voltage_full_scale : float
        Voltage sensor resolution and range [V].
    current_lsb, current_full_scale : float
        Current sensor resolution and range [A].
    force_lsb, force_full_scale : float
        Dynamometer force channel resolution and range [N].
    speed_teeth : int
        Teeth per revolution of the wheel-speed pickup [-].
    speed_method : {"period", "count"}
    speed_edges : int
    speed_window : float [s]
    speed_timer_tick : float [s]
    """

    voltage_lsb: float = 0.1
    voltage_full_scale: float = 600.0
    current_lsb: float = 0.05
    current_full_scale: float = 400.0
    force_lsb: float = 1.0
    force_full_scale: float = 10000.0
    speed_teeth: int = 96
    speed_method: str = "period"
    speed_edges: int = 2
    speed_window: float = 0.02
    speed_timer_tick: float = 1e-6

    @classmethod
    def from_mapping(cls, data: Mapping[str, object], where: str = "[sensors]") -> SensorSpec:
        """Build from a TOML table (:data:`SENSOR_TABLE`: no unknown key, nothing converted with
        loss or from another kind); every problem is in the :class:`SensorError`."""
        return read_as(SENSOR_TABLE, cls.checked, dict(data), where, SensorError)

    @classmethod
    def checked(cls, **given: Any) -> SensorSpec:
        """The spec of the parameters ``given``, every one validated now, at the boundary
        (:class:`SensorError`)."""
        spec = cls(**given)
        spec.build(1e-3, ["FL"])
        return spec

    def build(self, dt: float, wheels: list[str]) -> SensorSet:
        """Fresh sensor instances for one run at sample time ``dt`` [s]."""
        return SensorSet(
            voltage=QuantisedSensor(self.voltage_lsb, self.voltage_full_scale),
            current=QuantisedSensor(self.current_lsb, self.current_full_scale),
            force=QuantisedSensor(self.force_lsb, self.force_full_scale),
            speed={
                w: GearPulseSpeedSensor(
                    dt,
                    teeth=self.speed_teeth,
                    method=self.speed_method,
                    edges=self.speed_edges,
                    window=self.speed_window,
                    timer_tick=self.speed_timer_tick,
                )
                for w in wheels
            },
        )


#: the ``[sensors]`` table: the keys and types of :class:`SensorSpec`
SENSOR_TABLE = dataclass_table(SensorSpec)


@dataclass
class SensorSet:
    """The sensors of one run: stateless ADCs plus one stateful speed pickup per wheel (a new
    run gets a new set from :meth:`SensorSpec.build`)."""

    voltage: QuantisedSensor
    current: QuantisedSensor
    force: QuantisedSensor
    speed: dict[str, GearPulseSpeedSensor]


def quantisation_rms(lsb: float) -> float:
    """RMS of uniform rounding error of step ``lsb``: :math:`\\text{lsb}/\\sqrt{12}`."""
    return float(lsb) / math.sqrt(12.0)
