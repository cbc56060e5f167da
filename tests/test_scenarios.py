"""Scenario files, their validation errors, and the driver/steering profiles."""

from __future__ import annotations

import dataclasses
import math
import textwrap

import numpy as np
import pytest
from tiny_scenarios import scenario_table

from testbench.scenarios import ScenarioError, available_scenarios, load_scenario, parse_scenario
from testbench.sim.driver import (
    DriverError,
    DynoDriver,
    DynoDriverSpec,
    DynoSegment,
    PiecewiseLinear,
    SteeringProfile,
    VehicleDriver,
    VehicleDriverSpec,
)

BUILTIN = ("dyno_ident", "dyno_valid", "jturn", "sine_steer")


@pytest.mark.parametrize("name", BUILTIN)
def test_builtin_scenarios_load(name):
    s = load_scenario(name)
    assert s.name == name and s.dt == 1e-3
    q = s.quick_version()
    assert 0 < q.duration < s.duration
    assert s.kind == ("identification" if name == "dyno_ident" else "validation")
    if s.kind == "identification":
        assert "Fx" in s.references and len(q.segments) >= 2


def test_quick_identification_holds_out_a_run_without_absorber_excitation():
    """The quick held-out (last) run is driven like the full campaign's: no ``load_excitation``."""
    full = load_scenario("dyno_ident")
    quick = full.quick_version()

    def load_exc(seg):
        return full.driver.load_excitation if seg.load_excitation is None else seg.load_excitation

    assert load_exc(full.segments[-1]) == 0.0 and load_exc(quick.segments[-1]) == 0.0
    assert quick.segments[-1].throttle == full.segments[-1].throttle
    assert all(load_exc(s) > 0 for s in quick.segments[:-1])  # the training runs keep the absorber PRBS
    assert all(s.duration == 1.5 for s in quick.segments) and len(quick.segments) == 2


def test_keep_segments_selects_the_runs_by_number(tmp_path):
    quick = "[quick]\nkeep_segments = [1, 3]\nsegment_duration = 0.8\n"
    p = _write(tmp_path, "k", _dyno_scenario("k", "validation", [(0.1, 2.0), (0.2, 2.0), (0.3, 2.0)], quick))
    q = parse_scenario(p).quick_version()
    assert [(s.throttle, s.duration) for s in q.segments] == [(0.1, 0.8), (0.3, 0.8)]


def test_unknown_scenario_lists_valid_ones():
    with pytest.raises(ScenarioError, match=r"unknown scenario 'jturn2'.*'jturn'.*'sine_steer'"):
        load_scenario("jturn2")


def _write(tmp_path, name, text):
    p = tmp_path / f"{name}.toml"
    p.write_text(textwrap.dedent(text))
    return p


def _dyno_scenario(
    name: str, kind: str, segments: list[tuple[float, float]], tables: str = "", *, fx_reference: bool = False
) -> str:
    """A minimal dynamometer scenario (dt 1 ms, seed 3): the (throttle, duration [s]) segments,
    then ``tables`` (TOML), then a unit disturbance reference of U, i, w (and Fx)."""
    runs = "".join(f"[[segments]]\nthrottle = {throttle}\nduration = {duration}\n" for throttle, duration in segments)
    reference = "U = 1.0\ni = 1.0\nw = 1.0\n" + ("Fx = 1.0\n" if fx_reference else "")
    header = textwrap.dedent(scenario_table(name, kind, "ChassisDynamometer", seed=3)).lstrip()
    return f"{header}\n{runs}{tables}[disturbance_reference]\n{reference}"


def vehicle(name: str) -> str:
    """A vehicle validation scenario: 2 s at 10 to 12 m/s with sine steering."""
    header = scenario_table(name, "validation", "Vehicle4WIDEV", duration=2.0, seed=1)
    return textwrap.dedent(header) + textwrap.dedent(VEHICLE_TABLES)


VEHICLE_TABLES = """
    [driver]
    speed_profile = [[0.0, 10.0], [2.0, 12.0]]
    [steering]
    kind = "sine"
    amplitude_deg = 10.0
    [disturbance_reference]
    U = 40.0
    i = 20.0
    w = 30.0
"""


def test_user_scenario_in_extra_folder(tmp_path):
    _write(tmp_path, "my_turn", vehicle("my_turn"))
    assert "my_turn" in available_scenarios([tmp_path])
    s = load_scenario("my_turn", [tmp_path])
    assert s.duration == 2.0 and s.steering.kind == "sine"


def test_malformed_scenario_reports_every_problem(tmp_path):
    text = (
        vehicle("bad")
        .replace("dt = 0.001", "dt = 0.001\nsamplerate = 1000")
        .replace("kp_gain", "")
        .replace("[steering]", "[steering]\nshape = 'step'")
        .replace("w = 30.0", "w = 'fast'")
    )
    p = _write(tmp_path, "bad", text)
    with pytest.raises(ScenarioError) as err:
        parse_scenario(p)
    msg = str(err.value)
    assert str(p) in msg
    assert "unknown key 'samplerate'; valid keys: [" in msg and "'duration'" in msg
    assert "[steering]: unknown key 'shape'" in msg and "'amplitude_deg'" in msg
    assert "[disturbance_reference].w: expected float, got 'fast'" in msg


@pytest.mark.parametrize(
    "edit, match",
    [
        (
            lambda t: t.replace('kind = "validation"', 'kind = "training"'),
            r"kind: expected one of \['identification', 'validation', 'tracking', 'recorded'\]",
        ),
        (lambda t: t.replace('plant = "Vehicle4WIDEV"', 'plant = "Bus"'), r"plant: expected one of"),
        (
            lambda t: t.replace('plant = "Vehicle4WIDEV"', 'plant = ["Vehicle4WIDEV"]'),
            r"x\.toml \[scenario\]\.plant: expected one of \['Vehicle4WIDEV', 'ChassisDynamometer'\], "
            r"got \['Vehicle4WIDEV'\]",
        ),
        (lambda t: t.replace("seed = 1\n", ""), r"missing required key 'seed'"),
        (lambda t: t.replace('name = "x"', 'name = "y"'), r"must equal the file name stem 'x'"),
        (lambda t: t + "\n[extras]\na = 1\n", r"unknown table \[extras\]"),
        (lambda t: t.replace("[[0.0, 10.0], [2.0, 12.0]]", "[[1.0, 10.0], [0.5, 12.0]]"), r"times must increase"),
        (
            lambda t: t + "\n[[segments]]\nthrottle = 0.1\nduration = 1.0\n",
            r"x\.toml segments: \[\[segments\]\] are for dynamometer scenarios only \(a vehicle scenario runs once",
        ),
        (
            lambda t: t.replace("i = 20.0\n", ""),
            r"\[disturbance_reference\]: missing required key 'i' \(reference level r_c of the currents \[A\]\)",
        ),
        (lambda t: "this is = = not toml", r"not valid TOML"),
    ],
    ids=["kind", "plant", "plant-list", "seed", "name", "table", "profile", "segments", "reference", "toml"],
)
def test_scenario_errors(tmp_path, edit, match):
    p = _write(tmp_path, "x", edit(vehicle("x")))
    with pytest.raises(ScenarioError, match=match):
        parse_scenario(p)


def test_identification_needs_two_segments(tmp_path):
    p = _write(tmp_path, "idn", _dyno_scenario("idn", "identification", [(0.2, 1.0)], fx_reference=True))
    with pytest.raises(ScenarioError, match=r"needs >= 2 \[\[segments\]\]"):
        parse_scenario(p)


def test_piecewise_linear_and_steering_step_ramp():
    p = PiecewiseLinear(((0.0, 10.0), (2.0, 14.0)))
    assert p.value(1.0) == 12.0 and p.slope(1.0) == 2.0 and p.value(5.0) == 14.0 and p.slope(5.0) == 0.0
    s = SteeringProfile("step", t0=1.0, amplitude_deg=45.0, rate_deg_s=300.0, ratio=15.0)
    assert s.delta(0.99) == 0.0
    assert s.steering_wheel_deg(1.0 + 0.075) == pytest.approx(22.5)  # half way up the ramp
    assert s.delta(2.0) == pytest.approx(math.radians(45.0) / 15.0)
    sine = SteeringProfile("sine", t0=0.0, amplitude_deg=30.0, frequency_hz=0.5, ratio=16.0)
    assert sine.steering_wheel_deg(0.5) == pytest.approx(30.0)
    with pytest.raises(DriverError, match="steering kind"):
        SteeringProfile("ramp")


def test_vehicle_driver_holds_speed_on_a_point_mass():
    """Closed loop with a point-mass car and ideal motors: the PI removes a constant road load."""
    spec = VehicleDriverSpec(PiecewiseLinear(((0.0, 15.0), (10.0, 15.0))), kp=400.0, ki=200.0)
    drv = VehicleDriver(spec, SteeringProfile(), 1e-3)
    m, r, R, Kt, Ka, F_load = 1200.0, spec.radius, spec.R_nominal, spec.Kt, spec.Ka, 300.0
    v = 14.0
    for _ in range(20_000):
        w = v / r
        u = drv.command(0.0, {"vx": v, **{f"w_{x}": w for x in ("FL", "FR", "RL", "RR")}})
        torque = sum(Kt * (u[f"U_{x}"] - Ka * w) / R for x in ("FL", "FR", "RL", "RR"))  # quasi-static current
        v += 1e-3 * (torque / r - F_load) / m
    assert v == pytest.approx(15.0, abs=1e-3)
    # the integrator holds exactly the road-load torque
    assert spec.ki * drv._integral == pytest.approx(F_load * r, rel=1e-3)


def test_dyno_driver_throttle_ramp_and_prbs_reproducible():
    spec = DynoDriverSpec(u_max=300.0, throttle_rate=1.0, excitation=0.02, excitation_period=0.02)
    seg = DynoSegment(throttle=0.2, duration=2.0)
    a = DynoDriver(spec, seg, 1e-3, np.random.default_rng(5))
    b = DynoDriver(spec, seg, 1e-3, np.random.default_rng(5))
    ua = np.array([a.command(k * 1e-3)["U"] for k in range(2000)])
    ub = np.array([b.command(k * 1e-3)["U"] for k in range(2000)])
    assert ua.tobytes() == ub.tobytes()
    assert ua[0] == 0.0
    late = ua[500:]  # throttle reached 0.2 at 0.2 s
    np.testing.assert_allclose(np.abs(late - 60.0), 6.0, rtol=1e-12)
    with pytest.raises(DriverError, match=r"segment parameter 'throttle' must be in \[0, 1\], got 1\.5"):
        DynoSegment(throttle=1.5, duration=1.0)


def test_dyno_driver_load_torque_prbs():
    """Absorber-torque PRBS: +-amplitude on its own clock, 0 while the throttle is closed, absent
    when disabled, and the voltage sequence of a seed unchanged by it."""
    plain = DynoDriverSpec(u_max=300.0, throttle_rate=1.0, excitation=0.02, excitation_period=0.02)
    spec = dataclasses.replace(plain, load_excitation=80.0, load_excitation_period=0.01)
    seg = DynoSegment(throttle=0.2, duration=2.0)
    a = DynoDriver(spec, seg, 1e-3, np.random.default_rng(5))
    b = DynoDriver(plain, seg, 1e-3, np.random.default_rng(5))
    ca = [a.command(k * 1e-3) for k in range(2000)]
    cb = [b.command(k * 1e-3) for k in range(2000)]
    assert all("T_load" not in c for c in cb)
    np.testing.assert_array_equal([c["U"] for c in ca], [c["U"] for c in cb])
    tl = np.array([c["T_load"] for c in ca])
    assert tl[0] == 0.0  # throttle closed at t = 0
    np.testing.assert_allclose(np.abs(tl[1:]), 80.0, rtol=0, atol=0)
    # constant within each 10 ms clock period, and both signs occur
    per = tl[10:].reshape(-1, 10)
    assert np.all(per == per[:, :1])
    assert (tl > 0).any() and (tl < 0).any()
    with pytest.raises(DriverError, match=r"driver parameter 'load_excitation' must be >= 0 N m, got -1\.0"):
        DynoDriverSpec(load_excitation=-1.0)
    with pytest.raises(DriverError, match=r"driver parameter 'load_excitation_period' must be > 0 s, got 0\.0"):
        DynoDriverSpec(load_excitation=10.0, load_excitation_period=0.0)


def test_dyno_segment_overrides_the_load_excitation(tmp_path):
    spec = DynoDriverSpec(throttle_rate=1.0, load_excitation=80.0, load_excitation_period=0.01)
    quiet = DynoDriver(
        spec, DynoSegment(throttle=0.2, duration=1.0, load_excitation=0.0), 1e-3, np.random.default_rng(1)
    )
    assert all("T_load" not in quiet.command(k * 1e-3) for k in range(1000))
    strong = DynoDriver(
        spec, DynoSegment(throttle=0.2, duration=1.0, load_excitation=20.0), 1e-3, np.random.default_rng(1)
    )
    np.testing.assert_allclose([abs(strong.command(k * 1e-3)["T_load"]) for k in range(1, 1000)], 20.0)
    with pytest.raises(DriverError, match=r"segment parameter 'load_excitation' must be >= 0 N m, got -5\.0"):
        DynoSegment(throttle=0.2, duration=1.0, load_excitation=-5.0)
    # the built-in identification scenario holds its last (held-out) run without absorber PRBS
    sc = load_scenario("dyno_ident")
    assert sc.driver.load_excitation > 0
    assert sc.segments[-1].load_excitation == 0.0
    assert all(s.load_excitation is None for s in sc.segments[:-1])


def test_segments_that_are_not_tables_are_named(tmp_path):
    p = _write(
        tmp_path,
        "segs",
        """
        segments = [0.2, 1.0]
        [scenario]
        name = "segs"
        kind = "validation"
        plant = "ChassisDynamometer"
        dt = 0.001
        seed = 3
        [disturbance_reference]
        U = 1.0
        i = 1.0
        w = 1.0
    """,
    )
    with pytest.raises(
        ScenarioError,
        match=r"segs\.toml \[\[segments\]\] #1: must be a table, got 0\.2",
    ):
        parse_scenario(p)


@pytest.mark.parametrize(
    "kind, quick, match",
    [
        (
            "validation",
            "segments = 0",
            r"\[quick\]\.segments: expected an integer >= 1, got 0 \(the first runs kept by --quick\)",
        ),
        (
            "identification",
            "segments = 1",
            r"\[quick\]\.segments: expected an integer >= 2, got 1 "
            r"\(the first runs kept by --quick, the last held out for tuning\)",
        ),
        ("validation", "segment_duration = -1.0", r"\[quick\]\.segment_duration: expected a number > 0 s, got -1\.0"),
        (
            "identification",
            "keep_segments = [2]",
            r"\[quick\]\.keep_segments: needs at least 2 entries "
            r"\(the runs kept by --quick, the last held out for tuning\)",
        ),
        (
            "validation",
            "keep_segments = [1, 3]",
            r"\[quick\]\.keep_segments: expected increasing run numbers in 1\.\.2 .*got \[1, 3\]",
        ),
        ("validation", "keep_segments = [2, 1]", r"\[quick\]\.keep_segments: expected increasing run numbers"),
        ("validation", "keep_segments = [0]", r"\[quick\]\.keep_segments: expected increasing run numbers"),
        ("validation", 'keep_segments = ["1"]', r"\[quick\]\.keep_segments\[0\]: expected int, got '1'"),
        ("validation", "keep_segments = 1", r"\[quick\]\.keep_segments: expected list, got 1"),
        (
            "validation",
            "segments = 1\n        keep_segments = [1]",
            r"either 'segments' \(the first runs\) or 'keep_segments'",
        ),
    ],
    ids=[
        "no-run",
        "ident-one-run",
        "negative-duration",
        "keep-ident-one",
        "keep-out-of-range",
        "keep-not-increasing",
        "keep-zero",
        "keep-not-int",
        "keep-not-list",
        "keep-and-segments",
    ],
)
def test_quick_table_is_checked(tmp_path, kind, quick, match):
    text = _dyno_scenario("q", kind, [(0.2, 1.0), (0.3, 1.0)], f"[quick]\n{quick}\n", fx_reference=True)
    p = _write(tmp_path, "q", text)
    with pytest.raises(ScenarioError, match=match):
        parse_scenario(p)


@pytest.mark.parametrize(
    "build, message",
    [
        (lambda: SteeringProfile(kind="step", ratio=0.0), "steering parameter 'ratio' must be > 0, got 0.0"),
        (lambda: SteeringProfile(frequency_hz=math.inf), "steering parameter 'frequency_hz' must be > 0 Hz, got inf"),
        (lambda: DynoDriverSpec(u_max=math.nan), "driver parameter 'u_max' must be > 0 V, got nan"),
        (lambda: DynoDriverSpec(throttle_rate=-2.0), "driver parameter 'throttle_rate' must be > 0 1/s, got -2.0"),
        (lambda: DynoSegment(throttle=0.5, duration=0.0), "segment parameter 'duration' must be > 0 s, got 0.0"),
        (lambda: DynoDriverSpec(excitation=1.5), "driver parameter 'excitation' must be in [0, 1], got 1.5"),
        (lambda: SteeringProfile(t0=math.nan), "steering parameter 't0' must be a finite number, got nan"),
    ],
)
def test_driver_parameters_must_be_finite_and_positive(build, message):
    with pytest.raises(DriverError) as exc:
        build()
    assert str(exc.value) == message


@pytest.mark.parametrize(
    "text, expected",
    [
        (
            _dyno_scenario("k", "validation", [(0.2, 1.0)], "[steering]\nkind = 'sine'\n"),
            "k.toml [steering]: [steering] is for vehicle scenarios only",
        ),
        (
            _dyno_scenario("k", "validation", [(0.2, 1.0)]).replace("seed = 3\n", "seed = 3\nduration = 2.0\n"),
            "k.toml [scenario].duration: a dynamometer scenario's duration is the sum of its [[segments]]; "
            "remove the key",
        ),
        (
            _dyno_scenario("k", "validation", []),
            "k.toml segments: needs at least one [[segments]] entry (throttle, duration)",
        ),
        (
            _dyno_scenario("k", "tracking", [(0.2, 1.0)], fx_reference=True),
            "k.toml [tracking]: missing required key 'eigenvalue' (the eigenvalue the change moves)",
        ),
        (
            _dyno_scenario("k", "identification", [(0.2, 1.0), (0.3, 1.0)]),
            "k.toml [disturbance_reference]: missing required key 'Fx' (reference level r_c of the measured "
            "force [N], needed here)",
        ),
        (
            _dyno_scenario("k", "validation", [(0.2, 1.0), (1.5, 1.0)]),
            "k.toml [[segments]] #2: segment parameter 'throttle' must be in [0, 1], got 1.5",
        ),
        (
            vehicle("k").replace('kind = "validation"', 'kind = "tracking"'),
            "k.toml [scenario].kind: expected one of ['identification', 'validation'], got 'tracking' "
            "(a tracking scenario runs on the ChassisDynamometer (its force is measured))",
        ),
        (
            vehicle("k").replace("speed_profile", "split = [0.5, 0.5, 0.5, 0.5]\n    speed_profile"),
            "k.toml [driver]: driver 'split' needs 4 fractions summing to 1, got [0.5, 0.5, 0.5, 0.5]",
        ),
        (
            vehicle("k").replace("duration = 2.0\n", ""),
            "k.toml [scenario]: missing required key 'duration' (the run of a vehicle scenario)",
        ),
        (
            vehicle("k") + "[sensors]\nspeed_method = 'hall'\n",
            "k.toml [sensors]: wheel speed sensor 'method' must be 'period' or 'count', got 'hall'",
        ),
    ],
    ids=[
        "dyno-steering",
        "dyno-duration",
        "dyno-no-run",
        "tracking-table",
        "ident-force-level",
        "segment-check",
        "vehicle-tracking",
        "driver-check",
        "vehicle-duration",
        "sensor-check",
    ],
)
def test_a_file_is_checked_against_the_schema_of_its_plant_and_kind(tmp_path, text, expected):
    """What a plant or a kind refuses or needs, and the dataclasses' own checks, each named by its
    table: one line per problem."""
    p = _write(tmp_path, "k", text)
    with pytest.raises(ScenarioError) as err:
        parse_scenario(p)
    assert str(err.value).splitlines()[1:] == [f"  {p.parent}/{expected}"]
