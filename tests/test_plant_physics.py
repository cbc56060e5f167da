"""Exported plant FMUs against theory: matrix exponential, independent scipy integration of the
equations of docs/plant.md (tests/reference_models.py), and physical sanity checks."""

from __future__ import annotations

import numpy as np
import pytest
import reference_models as ref
import scipy.linalg
from fmu_stepper import Cs3Stepper, Me3Stepper
from scipy.optimize import brentq

DT = 1e-3


def run(path, start, segments, names, rtol=1e-9, cs=False):
    """Step an FMU over piecewise-constant input segments; sample 0 is the initial state.
    ``cs``: through the FMU's Co-Simulation interface (embedded RK4) instead of CVode."""
    s = Cs3Stepper(path, start) if cs else Me3Stepper(path, start, rtol=rtol)
    try:
        rows = [s.get(names)]
        k = 0
        for t_end, inputs in segments:
            s.set(inputs)
            n_end = int(round(t_end / DT))
            while k < n_end:
                k += 1
                s.advance(k * DT)
                rows.append(s.get(names))
        return np.array(rows)
    finally:
        s.close()


# ---------------------------------------------------------------- EDWM against exact solution
@pytest.mark.parametrize(
    "U,Fx,R20", [(100.0, 200.0, 0.25), (-50.0, -300.0, 0.4), (250.0, 0.0, 0.12)], ids=["drive", "brake", "lowR"]
)
def test_edwm_matches_matrix_exponential(exported_fmus, U, Fx, R20):
    """Linear EDWM (thermal off): x(t) = e^{At} x0 + A^{-1}(e^{At} - I)(B U + D Fx)."""
    y = run(
        exported_fmus["ElectricDriveWheel"],
        {"thermal": 0.0, "R20": R20},
        [(1.0, {"U": U, "Fx": Fx})],
        ["i", "w", "R"],
        rtol=1e-10,
    )
    A, B, D = ref.edwm_matrices(R=R20)
    # exact discretisation: x[k+1] = Ad x[k] + Bd (B U + D Fx), same at every sample
    Ad = scipy.linalg.expm(A * DT)
    gd = np.linalg.solve(A, (Ad - np.eye(2)) @ (B * U + D * Fx))
    x = np.zeros(2)
    exact = [x]
    for _ in range(len(y) - 1):
        x = Ad @ x + gd
        exact.append(x)
    exact = np.array(exact)
    scale = np.abs(exact).max(axis=0)
    np.testing.assert_allclose(y[:, :2], exact, rtol=1e-6, atol=1e-7 * scale.max())
    np.testing.assert_allclose(y[:, 2], R20, rtol=0, atol=1e-15)


def test_edwm_cosimulation_rk4_matches_matrix_exponential(exported_fmus):
    """The embedded RK4 (2 substeps per 1 ms) is accurate to about (h lambda)^4 / 120."""
    U, Fx = 120.0, -150.0
    y = run(exported_fmus["ElectricDriveWheel"], {"thermal": 0.0}, [(1.0, {"U": U, "Fx": Fx})], ["i", "w"], cs=True)
    A, B, D = ref.edwm_matrices()
    Ad = scipy.linalg.expm(A * DT)
    gd = np.linalg.solve(A, (Ad - np.eye(2)) @ (B * U + D * Fx))
    x, exact = np.zeros(2), [np.zeros(2)]
    for _ in range(len(y) - 1):
        x = Ad @ x + gd
        exact.append(x)
    exact = np.array(exact)
    np.testing.assert_allclose(y, exact, rtol=1e-5, atol=1e-5 * np.abs(exact).max())


def test_edwm_eigenvalues_sensible_for_1ms(exported_fmus):
    """The EDWM the model-based methods get from the vehicle FMU (its start values, read as the
    campaign reads them) has the eigenvalues of docs/plant.md, section 1 (about -2.2 and
    -247.8 1/s), both resolved at 1 ms; estimators.edwm gives them in continuous and discrete
    time as numpy's eigvals and exp(s Ts) of the test's own matrices do."""
    from estimators.edwm import continuous_eigenvalues, discrete_eigenvalues
    from testbench.campaign.methods import nominal_params

    p = nominal_params(exported_fmus["Vehicle4WIDEV"], {})
    A, _, _ = ref.edwm_matrices(R=p.R, L=p.L, Ka=p.Ka, Kt=p.Kt, J=p.J, b=p.b, r=p.r)
    expected = np.sort(np.linalg.eigvals(A).real)
    np.testing.assert_allclose(expected, [-247.8, -2.2], atol=0.05)
    lam = continuous_eigenvalues(p)
    assert np.all(lam.imag == 0) and np.all(lam.real < 0)
    np.testing.assert_allclose(np.sort(lam.real), expected, rtol=1e-12)
    assert 100 < np.max(np.abs(lam)) < 1000  # electrical pole of a few hundred 1/s
    assert np.max(np.abs(lam)) * DT < 1.0
    z = discrete_eigenvalues(p, DT)
    np.testing.assert_allclose(np.sort(z.real), np.exp(expected * DT), rtol=1e-12)
    assert np.all(np.abs(z) < 1)


def test_heating_raises_R_monotonically(exported_fmus):
    """Constant current-producing voltage with the wheel held by a large Fx: R rises every sample,
    and follows R20 (1 + alphaCu (T - 293.15)) of the independently integrated temperature."""
    y = run(exported_fmus["ElectricDriveWheel"], {}, [(2.0, {"U": 40.0, "Fx": 300.0})], ["R", "i", "w"])
    R = y[:, 0]
    assert np.all(np.diff(R[1:]) > 0), "R must increase strictly while the winding heats"
    assert R[-1] > R[0] * 1.001
    model = _EdwmThermal()
    t, out = ref.simulate(model, [(2.0, (40.0, 300.0))], DT)
    np.testing.assert_allclose(R, out["R"], rtol=1e-7)
    np.testing.assert_allclose(y[:, 1], out["i"], rtol=1e-5, atol=1e-4)


class _EdwmThermal:
    def initial_state(self):
        return np.array([0.0, 0.0, 293.15])

    def evaluate(self, x, U, Fx):
        dx, R = ref.edwm_rhs(x, U, Fx)
        return dx, {"i": x[0], "w": x[1], "R": R}


# ------------------------------------------------------ vehicle against independent integration
VEHICLE_OUT = ["vx", "vy", "yaw_rate", "ax", "ay"] + [
    f"{s}_{w}" for s in ("i", "w", "Fx", "Fz", "R") for w in ref.WHEELS
]


def _u(fl, fr, rl, rr, delta):
    return {"U_FL": fl, "U_FR": fr, "U_RL": rl, "U_RR": rr, "delta": delta}


#: steering + acceleration profile: cruise, accelerate, steer left, torque-vectored right turn
PROFILE = [
    (0.5, (40.0, 40.0, 40.0, 40.0, 0.0)),
    (1.2, (80.0, 80.0, 80.0, 80.0, 0.0)),
    (2.0, (80.0, 80.0, 80.0, 80.0, 0.06)),
    (2.5, (20.0, 20.0, 20.0, 20.0, 0.0)),
    (3.0, (60.0, 90.0, 60.0, 90.0, -0.04)),
]


@pytest.fixture(scope="module")
def vehicle_profile(exported_fmus):
    segments = [(t, _u(*a)) for t, a in PROFILE]
    y = run(exported_fmus["Vehicle4WIDEV"], {"vx0": 10.0}, segments, VEHICLE_OUT)
    model = ref.VehicleReference(vehicle={"vx0": 10.0})
    _, out = ref.simulate(model, [(t, (np.array(a[:4]), a[4])) for t, a in PROFILE], DT, rtol=1e-10, atol=1e-10)
    return y, out


def test_vehicle_matches_independent_integration(vehicle_profile):
    """Tolerance: 1e-5 relative plus 1e-5 of each signal's range (CVode rtol 1e-9 in the FMU
    against scipy Radau rtol 1e-10 on the documented equations)."""
    y, out = vehicle_profile
    for k, name in enumerate(VEHICLE_OUT):
        r = out[name]
        np.testing.assert_allclose(y[:, k], r, rtol=1e-5, atol=1e-5 * (np.ptp(r) + 1e-3), err_msg=name)


def test_launch_from_standstill_is_well_posed(exported_fmus):
    """From vx = 0 the relaxation-length slip stays regular: the FMU matches the independent
    integration, the wheels never turn backwards, and the car moves off."""
    segments = [(0.6, (70.0, 70.0, 70.0, 70.0, 0.0))]
    names = ["vx", "w_FL", "w_RR", "Fx_FL", "Fx_RR", "i_FL"]
    y = run(exported_fmus["Vehicle4WIDEV"], {"vx0": 0.0}, [(t, _u(*a)) for t, a in segments], names)
    _, out = ref.simulate(
        ref.VehicleReference(), [(t, (np.array(a[:4]), a[4])) for t, a in segments], DT, rtol=1e-10, atol=1e-10
    )
    for k, name in enumerate(names):
        r = out[name]
        np.testing.assert_allclose(y[:, k], r, rtol=1e-5, atol=1e-5 * (np.ptp(r) + 1e-3), err_msg=name)
    assert y[:, 1:3].min() >= 0.0
    assert y[-1, 0] > 0.5


def test_vehicle_cosimulation_matches_independent_integration(exported_fmus, vehicle_profile):
    """Co-Simulation interface (embedded RK4, 0.5 ms substeps) over the same profile:
    within 1e-5 of each signal's range of the scipy reference."""
    _, out = vehicle_profile
    segments = [(t, _u(*a)) for t, a in PROFILE]
    y = run(exported_fmus["Vehicle4WIDEV"], {"vx0": 10.0}, segments, VEHICLE_OUT, cs=True)
    for k, name in enumerate(VEHICLE_OUT):
        r = out[name]
        np.testing.assert_allclose(y[:, k], r, rtol=0, atol=1e-5 * (np.ptp(r) + 1e-3), err_msg=name)


def test_vehicle_profile_is_not_trivial(vehicle_profile):
    """The profile exercises what it claims: acceleration, both turn directions, load transfer."""
    _, out = vehicle_profile
    assert out["ax"].max() > 1.0
    assert out["yaw_rate"].max() > 0.1 and out["yaw_rate"].min() < -0.05
    assert np.ptp(out["Fz_FL"]) > 300.0
    assert np.abs(out["Fx_RR"]).max() > 300.0


def test_four_loads_sum_to_weight(vehicle_profile):
    y, _ = vehicle_profile
    fz = y[:, [VEHICLE_OUT.index(f"Fz_{w}") for w in ref.WHEELS]].sum(axis=1)
    np.testing.assert_allclose(fz, 1200.0 * 9.81, rtol=1e-12)


def test_symmetric_inputs_give_zero_yaw(exported_fmus):
    y = run(
        exported_fmus["Vehicle4WIDEV"],
        {"vx0": 5.0},
        [(0.5, _u(60.0, 60.0, 60.0, 60.0, 0.0)), (1.0, _u(-20.0, -20.0, -20.0, -20.0, 0.0))],
        ["yaw_rate", "vy", "ay", "vx"],
    )
    assert np.abs(y[:, :3]).max() < 1e-12
    assert np.ptp(y[:, 3]) > 0.1


def test_steady_speed_where_traction_equals_resistance(exported_fmus):
    """Voltage for a steady 20 m/s computed from theory (inverse magic formula, EDWM steady
    state); the FMU settles at that speed with sum Fx = drag + rolling resistance."""
    v = 20.0
    p, e, tire = ref.VEHICLE, ref.EDWM, ref.TIRE
    resist = 0.5 * p["rho"] * p["CdA"] * v * v + p["fr"] * p["m"] * p["g"] * np.tanh(v / p["vRoll"])
    L = p["lf"] + p["lr"]
    fz = {"F": p["m"] * p["g"] * p["lr"] / (2 * L), "R": p["m"] * p["g"] * p["lf"] / (2 * L)}
    # per-axle wheel force that gives equal voltage on all wheels: solve for the common U
    vref = np.hypot(v, tire["vLow"])

    def wheel_state(U, axle):
        # steady EDWM + tire: kappa such that Fx(kappa) balances the motor at w = (v + vref k)/r
        def g(kap):
            w = (v + vref * kap) / e["r"]
            i = (U - e["Ka"] * w) / e["R20"]
            return e["Kt"] * i - e["b"] * w - e["r"] * ref.tire_forces(kap, 0.0, fz[axle])[0]

        kap = brentq(g, -0.05, 0.05, xtol=1e-15)
        return ref.tire_forces(kap, 0.0, fz[axle])[0]

    U = brentq(lambda U: 2 * wheel_state(U, "F") + 2 * wheel_state(U, "R") - resist, 40.0, 90.0, xtol=1e-12)
    s = Me3Stepper(exported_fmus["Vehicle4WIDEV"], {"vx0": v, "thermalModel": 0.0}, rtol=1e-9)
    try:
        s.set(_u(U, U, U, U, 0.0))
        s.advance(80.0)
        y = s.get(["vx", "ax", "Fx_FL", "Fx_FR", "Fx_RL", "Fx_RR"])
    finally:
        s.close()
    assert abs(y[1]) < 1e-4
    np.testing.assert_allclose(y[0], v, rtol=1e-4)
    np.testing.assert_allclose(y[2:].sum(), resist, rtol=1e-3)


# ------------------------------------------------------------------------------- dynamometer
def test_dyno_matches_independent_integration(exported_fmus):
    profile = [(0.3, 20.0), (1.0, 60.0), (1.5, 120.0), (2.0, 10.0)]
    names = ["i", "w", "Fx", "Fx_sensor", "w_roller", "R"]
    y = run(exported_fmus["ChassisDynamometer"], {}, [(t, {"U": U}) for t, U in profile], names)
    _, out = ref.simulate(ref.DynoReference(), [(t, (U,)) for t, U in profile], DT, rtol=1e-10, atol=1e-10)
    for k, name in enumerate(names):
        r = out[name]
        np.testing.assert_allclose(y[:, k], r, rtol=1e-5, atol=1e-5 * (np.ptp(r) + 1e-3), err_msg=name)
    # the sensor-derived force follows the true force once the sensor lag has passed
    assert np.ptp(out["Fx"]) > 100.0
    late = slice(int(0.1 / DT), None)
    assert np.abs(y[late, 3] - y[late, 2]).max() < 0.1 * np.ptp(out["Fx"])


def test_dyno_load_torque_matches_independent_integration(exported_fmus):
    """The absorber torque T_load brakes the roller and is seen by the roller torque sensor."""
    profile = [(0.5, 60.0, 0.0), (1.0, 60.0, 80.0), (1.5, 60.0, -50.0), (2.0, 60.0, 0.0)]
    names = ["i", "w", "Fx", "Fx_sensor", "w_roller", "R"]
    y = run(exported_fmus["ChassisDynamometer"], {}, [(t, {"U": U, "T_load": TL}) for t, U, TL in profile], names)
    _, out = ref.simulate(ref.DynoReference(), [(t, (U, TL)) for t, U, TL in profile], DT, rtol=1e-10, atol=1e-10)
    for k, name in enumerate(names):
        r = out[name]
        np.testing.assert_allclose(y[:, k], r, rtol=1e-5, atol=1e-5 * (np.ptp(r) + 1e-3), err_msg=name)
    # braking the roller slows it relative to the run without load torque
    _, free = ref.simulate(ref.DynoReference(), [(t, (U,)) for t, U, _ in profile], DT, rtol=1e-8, atol=1e-8)
    k1 = int(round(1.0 / DT))
    assert out["w_roller"][k1] < free["w_roller"][k1] - 0.1
    # the sensor-derived force still follows the true force (the sensor sees T_load too) once
    # its lag (tauSensor = 2 ms) has passed after each torque step: 10 time constants
    t = np.arange(y.shape[0]) * DT
    settled = t > 0.1
    for t_step, _, _ in profile[:-1]:
        settled &= ~((t >= t_step) & (t < t_step + 0.02))
    assert np.abs(y[settled, 3] - y[settled, 2]).max() < 0.02 * np.ptp(out["Fx"])


# ------------------------------------------- time-varying mechanical parameters (tracking runs)
def _edwm_varying_reference(U, Fx, start, t_end, R=0.25):
    """scipy integration of L di/dt = U - R i - Ka w, J(t) dw/dt = Kt i - b(t) w - r Fx with
    b(t) = b (bStep if t >= tStep) (1 + bSineAmp sin(2 pi t / sinePeriod)) and J(t) alike
    (docs/plant.md section 1), sampled every DT."""
    from scipy.integrate import solve_ivp

    p = {**ref.EDWM, **start}  # the documented defaults: no step (tStep 1e9), no sine

    def mech(t):
        s = np.sin(2 * np.pi * t / p["sinePeriod"])
        on = t >= p["tStep"]
        return (
            p["b"] * (p["bStep"] if on else 1.0) * (1 + p["bSineAmp"] * s),
            p["J"] * (p["JStep"] if on else 1.0) * (1 + p["JSineAmp"] * s),
        )

    def rhs(t, x):
        b, J = mech(t)
        return [(U - R * x[0] - p["Ka"] * x[1]) / p["L"], (p["Kt"] * x[0] - b * x[1] - p["r"] * Fx) / J]

    n = int(round(t_end / DT))
    pieces, x0, t0 = [], [0.0, 0.0], 0.0
    for t1 in sorted({min(p["tStep"], t_end), t_end}):  # the step is a breakpoint of the integration
        k0, k1 = int(round(t0 / DT)), int(round(t1 / DT))
        sol = solve_ivp(rhs, (t0, t1), x0, method="Radau", rtol=1e-11, atol=1e-11, t_eval=DT * np.arange(k0, k1 + 1))
        pieces.append(sol.y.T if not pieces else sol.y.T[1:])
        x0, t0 = sol.y[:, -1], t1
    return np.vstack(pieces)[: n + 1]


@pytest.mark.parametrize(
    "start",
    [
        {"tStep": 0.4, "bStep": 5.0, "JStep": 2.0},
        {"bSineAmp": 0.5, "JSineAmp": 0.3, "sinePeriod": 0.3},
    ],
    ids=["step", "periodic"],
)
def test_edwm_time_varying_drag_and_inertia_match_independent_integration(exported_fmus, start):
    """The tracking runs' step and periodic variation of b and J (thermal off: R = R20)."""
    y = run(
        exported_fmus["ElectricDriveWheel"],
        {"thermal": 0.0, **start},
        [(0.8, {"U": 100.0, "Fx": 150.0})],
        ["i", "w"],
        rtol=1e-10,
    )
    r = _edwm_varying_reference(100.0, 150.0, start, 0.8)
    np.testing.assert_allclose(y, r, rtol=1e-5, atol=1e-6 * np.abs(r).max())
    # the variation matters: the constant-parameter model differs clearly
    const = _edwm_varying_reference(100.0, 150.0, {}, 0.8)
    assert np.abs(const[:, 1] - r[:, 1]).max() > 100 * np.abs(y[:, 1] - r[:, 1]).max()


def test_dyno_passes_the_mechanical_variation_to_its_wheel(exported_fmus):
    """ChassisDynamometer's stepTime / wheelBStep / wheelJStep reach the wheel: a larger inertia
    from 0.3 s on slows the wheel's spin-up against the run without the step."""
    names = ["w"]
    seg = [(0.6, {"U": 80.0})]
    base = run(exported_fmus["ChassisDynamometer"], {}, seg, names)
    step = run(exported_fmus["ChassisDynamometer"], {"stepTime": 0.3, "wheelJStep": 3.0, "wheelBStep": 5.0}, seg, names)
    k = int(round(0.3 / DT))
    np.testing.assert_allclose(step[:k], base[:k], rtol=1e-7, atol=1e-7)  # same until the step
    assert step[-1, 0] < base[-1, 0] - 0.1
