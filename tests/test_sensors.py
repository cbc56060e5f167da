"""Sensor models against their stated resolution bounds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from testbench.sim.sensors import GearPulseSpeedSensor, QuantisedSensor, SensorError, SensorSpec, quantisation_rms

DT = 1e-3


def test_quantiser_error_bound_and_saturation():
    q = QuantisedSensor(lsb=0.05, full_scale=10.0)
    x = np.random.default_rng(0).uniform(-9.9, 9.9, 20_000)
    e = np.array([q.measure(v) for v in x]) - x
    assert np.max(np.abs(e)) <= 0.025 + 1e-12
    # uniform rounding error: RMS lsb/sqrt(12)
    assert np.sqrt(np.mean(e**2)) == pytest.approx(quantisation_rms(0.05), rel=0.03)
    assert q.measure(25.0) == 10.0 and q.measure(-25.0) == -10.0
    assert QuantisedSensor().measure(1.234567) == 1.234567


def _run(sensor, w_fun, n):
    out = np.empty(n)
    for k in range(n):
        out[k] = sensor.measure(w_fun(k * DT))
    return out


@pytest.mark.parametrize("w", [5.0, 50.0, -30.0], ids=["slow", "fast", "reverse"])
def test_period_method_constant_speed(w):
    teeth, tick = 96, 1e-6
    s = GearPulseSpeedSensor(DT, teeth=teeth, method="period", edges=2, timer_tick=tick)
    out = _run(s, lambda t: w, 3000)
    span = 2 * (2 * math.pi / teeth) / abs(w)  # time of the 2 averaged edge periods
    # each time stamp is off by at most one tick: |error| <= |w| * tick / span (to first order)
    assert np.max(np.abs(out[-1000:] - w)) <= abs(w) * 1.01 * tick / span + 1e-9


def test_period_method_ramp_lag_bound_and_stop():
    a, teeth = 20.0, 96  # rad/s^2
    s = GearPulseSpeedSensor(DT, teeth=teeth, method="period", edges=2, timer_tick=0.0)
    n = 2000
    out = _run(s, lambda t: a * t, n)
    t = np.arange(n) * DT
    # the reading is the mean speed over the last edge span, held at most until the next edge:
    # it lags the truth by at most a * (span + one edge period + dt)
    w = a * t
    late = t > 0.5
    dtheta = 2 * math.pi / teeth
    lag_bound = a * (3 * dtheta / w[late] + DT)
    assert np.all(np.abs(out[late] - w[late]) <= lag_bound)
    assert np.all(out[late] <= w[late] + 1e-9)  # never ahead of an accelerating wheel
    # wheel stops: the reading decays at least like dtheta / (time since last edge)
    s2 = GearPulseSpeedSensor(DT, teeth=teeth, timer_tick=0.0)
    _run(s2, lambda t: 10.0, 500)
    stopped = _run(s2, lambda t: 0.0, 1000)
    assert stopped[-1] <= dtheta / 0.9


def test_count_method_quantisation_step():
    teeth, window = 96, 0.02
    s = GearPulseSpeedSensor(DT, teeth=teeth, method="count", window=window)
    out = _run(s, lambda t: 37.0, 2000)
    step = 2 * math.pi / teeth / window
    assert np.max(np.abs(out[100:] - 37.0)) <= step + 1e-9
    # readings are integer multiples of the step
    np.testing.assert_allclose(out[100:] / step, np.round(out[100:] / step), atol=1e-9)


def test_count_window_must_be_whole_samples():
    # 20.4 samples: refused (it used to leave the reading at its initial value for ever)
    with pytest.raises(
        SensorError,
        match=r"'window' \(0.0204 s\) of the count method must be a "
        r"whole number of sample times \(0.001 s\)",
    ):
        GearPulseSpeedSensor(1e-3, method="count", window=0.0204)
    # the period method does not use the window
    GearPulseSpeedSensor(1e-3, method="period", window=0.0204)


def test_sensor_spec_validation():
    with pytest.raises(
        SensorError,
        match=r"\[sensors\]: unknown key 'teeth'; valid keys: \[.*'speed_teeth'.*\(did you mean 'speed_teeth'\?\)",
    ):
        SensorSpec.from_mapping({"teeth": 3})
    with pytest.raises(SensorError, match="'method' must be 'period' or 'count'"):
        SensorSpec.from_mapping({"speed_method": "hall"})
    for key, value, typ in (
        ("speed_teeth", 96.5, "int"),
        ("speed_teeth", "48", "int"),
        ("voltage_lsb", True, "float"),
        ("speed_method", 2, "str"),
    ):
        with pytest.raises(SensorError, match=rf"\[sensors\]\.{key}: expected {typ}, got {value!r}"):
            SensorSpec.from_mapping({key: value})
    assert SensorSpec.from_mapping({"voltage_lsb": 1, "speed_teeth": 48}) == SensorSpec(voltage_lsb=1.0, speed_teeth=48)
    with pytest.raises(SensorError, match="'teeth' must be a positive integer"):
        GearPulseSpeedSensor(DT, teeth=0)
    with pytest.raises(SensorError, match="'lsb' must be finite and >= 0"):
        QuantisedSensor(lsb=-1.0)
