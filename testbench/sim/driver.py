"""Driver and controller of a manoeuvre: speed PI -> per-wheel voltages, steering profile,
dynamometer throttle with voltage excitation.

The driver sees the plant's clean outputs (vehicle speed, wheel speeds), never the disturbed
measurements, so every disturbance case of a manoeuvre drives the same trajectory and the
comparison between cases is paired too. The plant is open-loop with respect to the estimators.

Vehicle (:class:`VehicleDriver`)
    Speed PI on :math:`e = v_{ref}(t) - v_x` gives the total wheel torque demand

    .. math:: T = m_{ff}\\, r\\, \\dot v_{ref} + K_p e + K_i \\int e\\,dt \\quad [\\mathrm{N\\,m}],

    split over the wheels by the fractions ``split`` (sum 1): :math:`T_j = s_j T`. Each hub
    motor's voltage is the quasi-static inverse of the armature equation,
    :math:`U_j = R_n T_j / K_t + K_a \\omega_j`, clipped to ``[-u_max, u_max]``; the integrator
    stops while a voltage is clipped (anti-windup by conditional integration).
    The steering profile gives the road-wheel angle :math:`\\delta = \\delta_{sw} / i_s`.

Dynamometer (:class:`DynoDriver`)
    Throttle opening :math:`\\theta \\in [0, 1]` of the current segment, reached by a ramp of
    ``throttle_rate`` [1/s], gives :math:`U = \\theta u_{max}`; an optional pseudo-random binary
    excitation of amplitude ``excitation`` :math:`u_{max}` (switching every ``excitation_period``
    seconds with probability 1/2, seeded) is added for persistent excitation, as with the
    voltage excitation signals of the paper's bench (Wang et al. 2025, section 2.2).
    An optional second, independent PRBS of amplitude ``load_excitation`` [N m] (clock
    ``load_excitation_period``) drives the absorber torque ``T_load`` on the roller shaft. It makes
    the tire force vary independently of the motor current: with the voltage excitation alone the
    force follows the wheel state (closed loop through the tire) and the identification data
    cannot separate the force column from the current (``docs/method.md``, identification).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..schema import check_ranges, ranged
from ..signals import WHEELS

__all__ = [
    "DriverError",
    "PiecewiseLinear",
    "SteeringProfile",
    "VehicleDriverSpec",
    "VehicleDriver",
    "DynoSegment",
    "DynoDriverSpec",
    "DynoDriver",
    "as_points",
]


_U_KEYS = tuple(f"U_{w}" for w in WHEELS)
_W_KEYS = tuple(f"w_{w}" for w in WHEELS)


class DriverError(ValueError):
    """A driver, speed-profile or steering definition is invalid."""


@dataclass(frozen=True)
class PiecewiseLinear:
    """Piecewise-linear function of time from breakpoints ``(t, value)``, held at both ends.

    Parameters
    ----------
    points : sequence of (float, float)
        Breakpoints with strictly increasing time [s] and values [unit of the profile].
    """

    points: tuple[tuple[float, float], ...]
    #: breakpoint times [s] (set in __post_init__; the bisection's keys)
    _tl: list[float] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        pts = tuple((float(t), float(v)) for t, v in self.points)
        if not pts:
            raise DriverError("a profile needs at least one (t, value) breakpoint")
        ts = [p[0] for p in pts]
        if any(b <= a for a, b in zip(ts, ts[1:])):
            raise DriverError(f"profile breakpoint times must increase strictly, got {ts}")
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "_tl", ts)

    def value(self, t: float) -> float:
        """Value at time ``t`` [s] (linear between breakpoints, held outside)."""
        pts = self.points
        if t <= pts[0][0]:
            return pts[0][1]
        if t >= pts[-1][0]:
            return pts[-1][1]
        k = bisect.bisect_right(self._tl, t) - 1
        (t0, v0), (t1, v1) = pts[k], pts[k + 1]
        return v0 + (v1 - v0) * (t - t0) / (t1 - t0)

    def slope(self, t: float) -> float:
        """Derivative at ``t`` [unit/s] (right derivative at breakpoints, 0 outside)."""
        pts = self.points
        if t < pts[0][0] or t >= pts[-1][0]:
            return 0.0
        k = bisect.bisect_right(self._tl, t) - 1
        (t0, v0), (t1, v1) = pts[k], pts[k + 1]
        return (v1 - v0) / (t1 - t0)


@dataclass(frozen=True)
class SteeringProfile:
    """Steering-wheel angle profile; :meth:`delta` returns the road-wheel angle.

    Attributes
    ----------
    kind : {"none", "step", "sine"}
    t0 : float
        Start of the manoeuvre [s].
    amplitude_deg : float
        Steering-wheel amplitude [deg].
    rate_deg_s : float
        Steering-wheel rate of the step's ramp [deg/s] (ISO 7401 step steer uses a fast ramp,
        a few hundred deg/s).
    frequency_hz : float
        Sine frequency [Hz].
    ratio : float
        Steering ratio, steering-wheel angle / road-wheel angle [-].
    """

    kind: str = "none"
    t0: float = ranged(0.0, unit="s")
    amplitude_deg: float = ranged(0.0, unit="deg")
    rate_deg_s: float = ranged(300.0, gt=0, unit="deg/s")
    frequency_hz: float = ranged(0.5, gt=0, unit="Hz")
    ratio: float = ranged(16.0, gt=0)

    def __post_init__(self) -> None:
        if self.kind not in ("none", "step", "sine"):
            raise DriverError(f"steering kind must be 'none', 'step' or 'sine', got {self.kind!r}")
        check_ranges(self, "steering parameter", DriverError)

    def steering_wheel_deg(self, t: float) -> float:
        """Steering-wheel angle at ``t`` [deg]."""
        if self.kind == "none" or t < self.t0:
            return 0.0
        tau = t - self.t0
        if self.kind == "step":
            ramp = abs(self.amplitude_deg) / self.rate_deg_s
            return self.amplitude_deg * min(1.0, tau / ramp) if ramp > 0 else self.amplitude_deg
        return self.amplitude_deg * math.sin(2.0 * math.pi * self.frequency_hz * tau)

    def delta(self, t: float) -> float:
        """Road-wheel angle at ``t`` [rad]."""
        return math.radians(self.steering_wheel_deg(t)) / self.ratio


@dataclass(frozen=True)
class VehicleDriverSpec:
    """Parameters of the vehicle driver (``[driver]`` table of a vehicle scenario).

    Attributes
    ----------
    speed_profile : PiecewiseLinear
        Target speed [m/s] over time [s].
    kp : float
        Proportional gain [N m / (m/s)].
    ki : float
        Integral gain [N m / m].
    mass_ff : float
        Mass used by the acceleration feed-forward [kg] (0 disables it).
    radius : float
        Wheel radius used by the feed-forward [m].
    split : tuple of 4 floats
        Torque fractions FL, FR, RL, RR (sum 1) [-].
    R_nominal : float
        Winding resistance of the voltage inverse [Ohm].
    Kt, Ka : float
        Torque constant [N m/A] and back-EMF constant [V s/rad] of the voltage inverse.
    u_max : float
        Voltage limit [V].
    """

    speed_profile: PiecewiseLinear
    kp: float = 400.0
    ki: float = 200.0
    mass_ff: float = 1200.0
    radius: float = ranged(0.3, gt=0, unit="m")
    split: tuple[float, float, float, float] = (0.25, 0.25, 0.25, 0.25)
    R_nominal: float = ranged(0.25, gt=0, unit="Ohm")
    Kt: float = ranged(0.8, gt=0, unit="N m/A")
    Ka: float = ranged(0.8, gt=0, unit="V s/rad")
    u_max: float = ranged(300.0, gt=0, unit="V")

    def __post_init__(self) -> None:
        if len(self.split) != 4 or not math.isclose(sum(self.split), 1.0, rel_tol=1e-9):
            raise DriverError(f"driver 'split' needs 4 fractions summing to 1, got {list(self.split)}")
        check_ranges(self, "driver parameter", DriverError)


@dataclass
class VehicleDriver:
    """Closed-loop speed driver of the 4WID vehicle (see the module docstring)."""

    spec: VehicleDriverSpec
    steering: SteeringProfile
    dt: float
    _integral: float = field(default=0.0, init=False)

    @property
    def input_names(self) -> tuple[str, ...]:
        """Plant inputs :meth:`command` sets: ``U_FL..U_RR`` and ``delta``."""
        return _U_KEYS + ("delta",)

    def reset(self) -> None:
        """Clear the PI integrator."""
        self._integral = 0.0

    def command(self, t: float, y: Mapping[str, float]) -> dict[str, float]:
        """Plant inputs for the sample at ``t`` [s] from the clean plant outputs ``y``.

        Returns
        -------
        dict
            ``U_FL..U_RR`` [V] and ``delta`` [rad].
        """
        s = self.spec
        e = s.speed_profile.value(t) - y["vx"]
        torque = s.mass_ff * s.radius * s.speed_profile.slope(t) + s.kp * e + s.ki * self._integral
        out: dict[str, float] = {}
        clipped = False
        for frac, u_key, w_key in zip(s.split, _U_KEYS, _W_KEYS):
            u = s.R_nominal * frac * torque / s.Kt + s.Ka * y[w_key]
            if u > s.u_max:
                u, clipped = s.u_max, True
            elif u < -s.u_max:
                u, clipped = -s.u_max, True
            out[u_key] = u
        if not clipped:
            self._integral += e * self.dt
        out["delta"] = self.steering.delta(t)
        return out


@dataclass(frozen=True)
class DynoSegment:
    """One dynamometer run from standstill: a throttle opening held for ``duration``.

    Attributes
    ----------
    throttle : float
        Throttle opening in [0, 1] [-].
    duration : float
        Length of the run [s].
    load_excitation : float or None
        Absorber-torque PRBS amplitude of this run [N m]; None: the driver's
        ``load_excitation`` (e.g. 0 on the held-out identification run, so it is driven like
        the validation runs).
    """

    throttle: float = ranged(ge=0, le=1)
    duration: float = ranged(gt=0, unit="s")
    load_excitation: float | None = ranged(None, ge=0, unit="N m")

    def __post_init__(self) -> None:
        check_ranges(self, "segment parameter", DriverError)


@dataclass(frozen=True)
class DynoDriverSpec:
    """Parameters of the dynamometer driver (``[driver]`` table of a dynamometer scenario).

    Attributes
    ----------
    u_max : float
        Voltage at full throttle [V].
    throttle_rate : float
        Throttle ramp rate [1/s].
    excitation : float
        PRBS amplitude as a fraction of ``u_max`` [-] (0 disables it).
    excitation_period : float
        PRBS clock period [s].
    load_excitation : float
        Amplitude of the absorber-torque PRBS ``T_load`` on the roller shaft [N m] (0: no
        ``T_load`` command, so dynamometer FMUs without that input still run).
    load_excitation_period : float
        Clock period of the absorber-torque PRBS [s].
    """

    u_max: float = ranged(300.0, gt=0, unit="V")
    throttle_rate: float = ranged(2.0, gt=0, unit="1/s")
    excitation: float = ranged(0.0, ge=0, le=1)
    excitation_period: float = ranged(0.05, gt=0, unit="s")
    load_excitation: float = ranged(0.0, ge=0, unit="N m")
    load_excitation_period: float = ranged(0.01, gt=0, unit="s")

    def __post_init__(self) -> None:
        check_ranges(self, "driver parameter", DriverError)


@dataclass
class DynoDriver:
    """Open-loop throttle driver of the dynamometer (see the module docstring).

    Parameters
    ----------
    spec : DynoDriverSpec
    segment : DynoSegment
        The run being driven.
    dt : float
        Sample time [s].
    rng : numpy.random.Generator
        Source of the PRBS (seeded by the cell).
    """

    spec: DynoDriverSpec
    segment: DynoSegment
    dt: float
    rng: np.random.Generator
    _prbs: np.ndarray = field(init=False, repr=False)
    _load_prbs: np.ndarray | None = field(init=False, repr=False, default=None)
    _load_amp: float = field(init=False, repr=False, default=0.0)

    def __post_init__(self) -> None:
        self._prbs = self._make_prbs(self.spec.excitation_period)
        le = self.segment.load_excitation
        self._load_amp = self.spec.load_excitation if le is None else le
        if self._load_amp > 0:
            # drawn after the voltage PRBS: the voltage sequence of a seed is unchanged
            self._load_prbs = self._make_prbs(self.spec.load_excitation_period)

    def _make_prbs(self, period: float) -> np.ndarray:
        n = int(math.ceil(self.segment.duration / period)) + 2
        flips = self.rng.random(n) < 0.5
        return np.where(np.cumsum(flips) % 2 == 0, 1.0, -1.0)

    @property
    def load_amplitude(self) -> float:
        """Amplitude of the absorber-torque PRBS of this run [N m] (0: no ``T_load`` command)."""
        return self._load_amp

    @property
    def input_names(self) -> tuple[str, ...]:
        """Plant inputs :meth:`command` sets: ``("U",)``, plus ``"T_load"`` when
        :attr:`load_amplitude` > 0."""
        return ("U", "T_load") if self._load_prbs is not None else ("U",)

    def reset(self) -> None:
        """Nothing to clear: the driver is open-loop."""

    def throttle(self, t: float) -> float:
        """Throttle opening at ``t`` [s] within the segment [-]."""
        return min(self.segment.throttle, self.spec.throttle_rate * t)

    def command(self, t: float, y: Mapping[str, float] | None = None) -> dict[str, float]:
        """Plant inputs at time ``t`` [s] of the segment: ``U`` [V], and ``T_load`` [N m] when
        the absorber-torque excitation is on (while the throttle is open, like the voltage
        excitation)."""
        s = self.spec
        opened = self.throttle(t) > 0
        u = self.throttle(t) * s.u_max
        if s.excitation > 0 and opened:
            k = min(int(t / s.excitation_period), self._prbs.size - 1)
            u += s.excitation * s.u_max * self._prbs[k]
        cmd = {"U": min(max(u, 0.0), s.u_max)}
        if self._load_prbs is not None:
            # the tolerance puts a sample exactly on a clock edge into the new period
            k = min(int(t / s.load_excitation_period + 1e-9), self._load_prbs.size - 1)
            cmd["T_load"] = self._load_amp * self._load_prbs[k] if opened else 0.0
        return cmd


def as_points(value: Any) -> PiecewiseLinear:
    """A TOML list of ``[t, value]`` pairs as a :class:`PiecewiseLinear` (:class:`DriverError`)."""
    try:
        pts = tuple((float(a), float(b)) for a, b in value)
    except (TypeError, ValueError) as exc:
        raise DriverError(f"expected a list of [t, value] pairs, got {value!r}") from exc
    return PiecewiseLinear(pts)
