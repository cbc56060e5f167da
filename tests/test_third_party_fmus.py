"""Third-party FMUs (hand-written C, other variable names) loaded through a TOML mapping file
and stepped in lockstep; every trajectory is checked against the closed-form solution."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import numpy as np
import pytest
from plant_runs import outputs_of_steps
from scipy.linalg import expm

from testbench.plant import MappingError, ParameterError, Plant


def _mapping(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "mapping.toml"
    path.write_text(textwrap.dedent(text))
    return path


def test_fmi2_cs_lag_through_mapping_matches_exact_discretisation(fmus, tmp_path):
    # signal U [V] drives the FMU input at half scale: FMU value = U / 0.5; output in mV
    mapping = _mapping(
        tmp_path,
        """
        [inputs]
        U = { variable = "ctrl.u_in", scale = 0.5 }
        [outputs]
        y_mV = { variable = "lag.y", scale = 1000.0 }
    """,
    )
    tau, K, dt = 0.02, 3.0, 1e-3
    rng = np.random.default_rng(7)
    with Plant.from_fmu(fmus["lag_cs"], signals=mapping, parameters={"lag.tau": tau, "lag.K": K}) as plant:
        assert plant.fmi_version == "2.0" and plant.interface == "CoSimulation"
        plant.reset(0.0)
        y = 0.5
        e = math.exp(-dt / tau)
        for _ in range(300):
            U = float(rng.uniform(-5, 5))
            plant.set_inputs({"U": U})
            plant.advance(dt)
            y = y * e + K * (U / 0.5) * (1 - e)
            np.testing.assert_allclose(plant.outputs()["y_mV"], 1000.0 * y, rtol=1e-12, atol=1e-9)
        assert plant.time == pytest.approx(0.3, abs=1e-12)


def test_fmi2_cs_fixed_step_fmu_refuses_a_changed_step(fmus, tmp_path):
    mapping = _mapping(tmp_path, '[inputs]\nu = "ctrl.u_in"\n[outputs]\ny = "lag.y"\n')
    with Plant.from_fmu(fmus["lag_cs"], signals=mapping) as plant:
        plant.reset()
        plant.advance(1e-3)
        with pytest.raises(ValueError, match="cannot handle a variable step size"):
            plant.advance(2e-3)


def test_fmi3_cs_point_mass_matches_closed_form_with_varying_steps(fmus, tmp_path):
    mapping = _mapping(
        tmp_path,
        """
        [inputs]
        force = "push.F"
        [outputs]
        position = "body.s"
        speed = "body.v"
    """,
    )
    m = 3.0
    rng = np.random.default_rng(3)
    with Plant.from_fmu(fmus["mass_cs3"], signals=mapping, parameters={"body.m": m}) as plant:
        assert plant.fmi_version == "3.0" and plant.interface == "CoSimulation"
        plant.reset(0.0)
        s, v = 0.0, 1.0  # start values of the FMU
        for _ in range(200):
            F, h = float(rng.uniform(-10, 10)), float(rng.uniform(1e-4, 2e-3))
            plant.set_inputs({"force": F})
            plant.advance(h)
            s, v = s + v * h + F * h * h / (2 * m), v + F * h / m
            out = plant.outputs()
            np.testing.assert_allclose([out["position"], out["speed"]], [s, v], rtol=1e-12, atol=1e-12)


def _stiff_reference(u: np.ndarray, dt: float, t_switch: float) -> np.ndarray:
    """Exact samples of x' = A x + B g(t) u (ZOH u, g = 1 then 2 from t_switch)."""
    A = np.array([[-1.0e4, 50.0], [20.0, -5.0]])
    B = np.array([1.0e4, 3.0])

    def flow(x, uu, h):
        M = expm(np.block([[A, B[:, None]], [np.zeros((1, 3))]]) * h)
        return M[:2, :2] @ x + M[:2, 2] * uu

    x = np.array([1.0, -0.5])
    out = []
    for k, uk in enumerate(u):
        t0, t1 = k * dt, (k + 1) * dt
        if t0 < t_switch < t1:
            x = flow(x, uk, t_switch - t0)
            x = flow(x, 2 * uk, t1 - t_switch)
        else:
            x = flow(x, uk * (2.0 if t0 >= t_switch else 1.0), dt)
        out.append(x.copy())
    return np.array(out)


@pytest.mark.parametrize(
    "solver, kwargs, tol",
    [("cvode", {"rtol": 1e-9}, 2e-6), ("rk4", {"substeps": 50}, 1e-6)],
    ids=["cvode", "rk4-50"],
)
def test_fmi2_me_stiff_linear_matches_matrix_exponential(fmus, tmp_path, solver, kwargs, tol):
    mapping = _mapping(
        tmp_path,
        """
        [inputs]
        u = "drive.u"
        [outputs]
        x1 = "plant.x1"
        x2 = "sensor.y2"
    """,
    )
    dt, n, t_switch = 1e-3, 60, 0.0205  # time event between two samples
    u = np.random.default_rng(11).uniform(-1, 1, n)
    ref = _stiff_reference(u, dt, t_switch)
    with Plant.from_fmu(fmus["stiff_me"], signals=mapping, solver=solver, **kwargs) as plant:
        got = outputs_of_steps(plant, "u", u, dt)
    np.testing.assert_allclose(got, ref, rtol=0, atol=tol)


def _ball_height(t: float, h0: float = 1.0, g: float = 9.81, e: float = 0.8) -> float:
    t_hit = math.sqrt(2 * h0 / g)
    if t < t_hit:
        return h0 - 0.5 * g * t * t
    v, t0 = e * g * t_hit, t_hit
    while True:
        flight = 2 * v / g
        if t < t0 + flight:
            tau = t - t0
            return v * tau - 0.5 * g * tau * tau
        t0, v = t0 + flight, e * v


@pytest.mark.parametrize(
    "solver, kwargs, tol",
    # RK4 detects the event at the end of a substep (h = 5e-5 s): error < |v| h = 2.2e-4 m
    [("cvode", {"rtol": 1e-9}, 1e-6), ("rk4", {"substeps": 20}, 5e-4)],
    ids=["cvode", "rk4-20"],
)
def test_fmi2_me_state_event_bouncing_ball_matches_closed_form(fmus, tmp_path, solver, kwargs, tol):
    mapping = _mapping(tmp_path, '[outputs]\nheight = "h_out"\n')
    dt = 1e-3
    with Plant.from_fmu(fmus["ball_me"], signals=mapping, solver=solver, **kwargs) as plant:
        plant.reset(0.0)
        assert plant.input_names == ()
        got, want = [], []
        for k in range(1, 1251):  # two bounces: t = 0.452 s and 1.174 s
            plant.advance(dt)
            got.append(plant.outputs()["height"])
            want.append(_ball_height(k * dt))
    np.testing.assert_allclose(got, want, rtol=0, atol=tol)


def test_parameters_are_validated_by_name_type_and_bounds(fmus, tmp_path):
    mapping = _mapping(tmp_path, '[outputs]\nheight = "h_out"\n')
    with pytest.raises(ParameterError, match=r"unknown parameter 'ee'.*Close matches: e"):
        Plant.from_fmu(fmus["ball_me"], signals=mapping, parameters={"ee": 0.5})
    with pytest.raises(ParameterError, match=r"'e' = 1.5 is outside \[0, 1\]"):
        Plant.from_fmu(fmus["ball_me"], signals=mapping, parameters={"e": 1.5})
    with pytest.raises(ParameterError, match=r"'g' expects a real number, got 'fast'"):
        Plant.from_fmu(fmus["ball_me"], signals=mapping, parameters={"g": "fast"})
    with pytest.raises(ParameterError, match=r"'h_out' .* cannot be given a start value"):
        Plant.from_fmu(fmus["ball_me"], signals=mapping, parameters={"h_out": 1.0})


def test_state_start_value_is_a_parameter(fmus, tmp_path):
    mapping = _mapping(tmp_path, '[outputs]\nheight = "h_out"\n')
    with Plant.from_fmu(fmus["ball_me"], signals=mapping, parameters={"ball.h": 2.0}) as plant:
        plant.reset(0.0)
        plant.advance(0.1)
        assert plant.outputs()["height"] == pytest.approx(_ball_height(0.1, h0=2.0), abs=1e-5)


def _with_extra_variable(src: Path, dst: Path, xml_variable: bytes) -> Path:
    """Copy of an FMU whose model description declares one more variable (unknown to its C)."""
    import zipfile

    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = data.replace(b"  </ModelVariables>", xml_variable + b"\n  </ModelVariables>")
            zout.writestr(item, data)
    return dst


def test_failing_fmi_calls_name_the_function_and_carry_the_fmu_log(fmus, tmp_path):
    from testbench.plant import FMIStatusError

    fmu2 = _with_extra_variable(
        fmus["stiff_me"],
        tmp_path / "stiff_extra.fmu",
        b'    <ScalarVariable name="ghost.u" valueReference="99" causality="input" '
        b'variability="continuous"><Real start="0"/></ScalarVariable>',
    )
    mapping = _mapping(tmp_path, '[inputs]\nu = "ghost.u"\n[outputs]\ny = "sensor.y"\n')
    with Plant.from_fmu(fmu2, signals=mapping) as plant:
        with pytest.raises(
            FMIStatusError,
            match=r"fmi2SetReal returned 3 \(Error\); FMU log: "
            r".*unknown value reference 99",
        ):
            plant.reset(0.0)

    fmu3 = _with_extra_variable(
        fmus["mass_cs3"],
        tmp_path / "mass_extra.fmu",
        b'    <Float64 name="ghost.y" valueReference="77" causality="output" variability="continuous"/>',
    )
    mapping = _mapping(tmp_path, '[outputs]\ny = "ghost.y"\n')
    with Plant.from_fmu(fmu3, signals=mapping) as plant:
        plant.reset(0.0)
        plant.advance(1e-3)
        with pytest.raises(
            FMIStatusError,
            match=r"fmi3GetFloat64 returned 3 \(Error\); FMU log: "
            r".*unknown value reference 77",
        ) as info:
            plant.outputs()
        assert info.value.function == "fmi3GetFloat64" and info.value.status == 3


def test_two_instances_of_one_fmu_step_independently(fmus, tmp_path):
    mapping = _mapping(tmp_path, '[inputs]\nu = "ctrl.u_in"\n[outputs]\ny = "lag.y"\n')
    a = Plant.from_fmu(fmus["lag_cs"], signals=mapping)
    b = Plant.from_fmu(fmus["lag_cs"], signals=mapping, parameters={"lag.K": 5.0})
    with a, b:
        a.reset()
        b.reset()
        e = math.exp(-1e-3 / 0.05)
        ya = yb = 0.5
        for _ in range(50):
            a.set_inputs({"u": 1.0})
            b.set_inputs({"u": -1.0})
            a.advance(1e-3)
            b.advance(1e-3)
            ya, yb = ya * e + 2.0 * (1 - e), yb * e - 5.0 * (1 - e)
        assert a.outputs()["y"] == pytest.approx(ya, rel=1e-12)
        assert b.outputs()["y"] == pytest.approx(yb, rel=1e-12)


# ---------------------------------------------------------------- FMI 3.0 array variables
ARRAY_A = np.array([[-1.0, 2.0, 0.0], [-2.0, -1.0, 0.0], [0.0, 0.0, -3.0]])  # declared start
ARRAY_B = np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 1.0]])
ARRAY_C = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 1.0]])
ARRAY_X0 = np.array([1.0, 0.0, -1.0])


def _zoh(A, B, x0, u, dt):
    """States after each sample of dx/dt = A x + B u with u held over each sample (expm)."""
    n, m = B.shape
    M = expm(np.block([[A, B], [np.zeros((m, n + m))]]) * dt)
    x, out = np.array(x0, float), []
    for uk in u:
        x = M[:n, :n] @ x + M[:n, n:] @ uk
        out.append(x.copy())
    return np.array(out)


@pytest.mark.parametrize(
    "options, tol",
    [
        ({"interface": "me", "rtol": 1e-10}, 1e-7),
        ({"interface": "me", "solver": "rk4", "substeps": 4}, 1e-9),
        ({"interface": "cs"}, 1e-10),
    ],
    ids=["me-cvode", "me-rk4", "cs"],
)
def test_fmi3_array_states_inputs_outputs_match_the_closed_form(fmus, tmp_path, options, tol):
    """3 states, 2 inputs and 2 outputs in array variables, mapped element by element, with
    an array parameter and a single element of another changed: the ZOH solution."""
    mapping = _mapping(
        tmp_path,
        """
        [inputs]
        drive = "u[1]"
        load = { variable = "u[2]", scale = -1.0 }
        [outputs]
        first = "y[1]"
        second = "y[2]"
        x3 = "x[3]"
        dx1 = "der(x)[1]"
    """,
    )
    A = ARRAY_A + np.diag([-0.5, 0.0, 1.0])
    B = ARRAY_B.copy()
    B[2, 1] = 2.0
    dt, n = 1e-3, 400
    u = np.random.default_rng(11).uniform(-3.0, 3.0, (n, 2))
    x = _zoh(A, B, ARRAY_X0, u * [1.0, -1.0], dt)
    with Plant.from_fmu(
        fmus["array_ss3"], signals=mapping, parameters={"A": A.tolist(), "B[3,2]": 2.0}, **options
    ) as plant:
        assert plant.fmi_version == "3.0"
        assert plant.input_names == ("drive", "load")
        plant.reset(0.0)
        assert plant.outputs()["x3"] == -1.0  # declared start of x[3]
        got = []
        for uk in u:
            plant.set_input_array(uk)
            plant.advance(dt)
            got.append(plant.output_array())
    got = np.array(got)
    want_y = x @ ARRAY_C.T
    scale = np.abs(want_y).max()
    np.testing.assert_allclose(got[:, :2], want_y, rtol=0, atol=tol * scale)
    np.testing.assert_allclose(got[:, 2], x[:, 2], rtol=0, atol=tol * scale)
    if options["interface"] == "me":  # der(x)[1] after the last sample, from the last states
        want_dx1 = A[0] @ x[-1] + B[0] @ (u[-1] * [1.0, -1.0])
        np.testing.assert_allclose(got[-1, 3], want_dx1, rtol=0, atol=tol * 10 * scale)


@pytest.mark.parametrize(
    "mapping, parameters, error, words",
    [
        (
            '[inputs]\nu = "u"\n[outputs]\ny = "y[1]"\n',
            None,
            MappingError,
            r"'u' is an array of dimensions \[2\]; map one element, e.g. 'u\[1\]'",
        ),
        (
            '[outputs]\ny = "y[3]"\nz = "x[1,1]"\n',
            None,
            MappingError,
            r"(?s)'y\[3\]' is outside the array 'y' of dimensions \[2\].*'x\[1,1\]' is outside",
        ),
        (
            '[outputs]\ny = "y[1]"\n',
            {"A": [1.0, 2.0, 3.0, 4.0], "C[3,1]": 1.0, "B": 2.0},
            ParameterError,
            r"(?s)'A' has 9 elements \(\[3x3\]\), got 4 values.*'C\[3,1\]' is outside.*'B' is an array",
        ),
    ],
    ids=["whole_array_mapped", "outside_the_array", "parameter_shapes"],
)
def test_fmi3_array_mapping_and_parameter_errors(fmus, tmp_path, mapping, parameters, error, words):
    with pytest.raises(error, match=words):
        Plant.from_fmu(fmus["array_ss3"], signals=_mapping(tmp_path, mapping), parameters=parameters)
