"""The loop's estimators run after each run over its recorded measurements
(``simulate(estimators="after")``, the default) against the lockstep reference path
(``estimators="lockstep"``, every ``update`` inside the loop): the same traces bit for bit for
every built-in method, the same failures with the same messages, the profile and the progress
filled."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pandas as pd
import pytest
from est_helpers import edwm_io

from estimators.pipeline import identify
from testbench.campaign.methods import build_estimator, nominal_params
from testbench.exporter import ensure_fmu
from testbench.plant import Plant
from testbench.scenarios import load_scenario
from testbench.sim.disturbances import DisturbanceCase
from testbench.sim.loop import LoopProfile, simulate

#: every built-in method of the default campaign, and the online identifier of mode 3
METHODS = ("cffsir", "csir", "aff", "rls", "riv", "pio_model", "pio_adapt", "pi_classic", "kalman", "rls_online")
IDENTIFIED = ("cffsir", "csir", "aff", "rls", "riv")


def _scenario(name: str, seconds: float):
    """``name`` with every run cut to ``seconds`` [s] (the dynamometer's three runs kept)."""
    s = load_scenario(name)
    return dataclasses.replace(s, segments=tuple(dataclasses.replace(g, duration=seconds) for g in s.segments))


@pytest.fixture(scope="module")
def fits():
    """An identification of every identified method from a simulated EDWM record (the loop
    does not care how good it is)."""
    u, y, _ = edwm_io(6000, seed=11)
    out = {m: identify(m, u[:, 0], u[:, 1], y[:, 0], y[:, 1], 1e-3) for m in IDENTIFIED}
    return out | {"rls_online": out["rls"]}


def _run(scenario, builder, methods, estimators, case="noise", **kw):
    fmu = ensure_fmu(scenario.plant)
    failures: dict[str, str] = {}
    traces = simulate(
        scenario,
        DisturbanceCase(case),
        3,
        lambda: Plant.from_fmu(fmu, parameters=scenario.plant_parameters),
        builder,
        methods,
        failures=failures,
        estimators=estimators,
        **kw,
    )
    return traces, failures


def _builtin(scenario, fits):
    params = nominal_params(ensure_fmu(scenario.plant), scenario.plant_parameters)

    def builder(wheel):
        out = {}
        for m in METHODS:
            base = m.removesuffix("_online")
            kw = {"online": True} if m.endswith("_online") else {}
            out[m] = build_estimator(base, scenario.dt, params, fits.get(m), kw)
        return out

    return builder


@pytest.mark.parametrize(("name", "seconds"), [("jturn", 1.2), ("dyno_valid", 0.6)])
def test_every_builtin_method_gives_the_lockstep_traces_bit_for_bit(fits, name, seconds):
    scenario = _scenario(name, seconds)
    after, f_after = _run(scenario, _builtin(scenario, fits), METHODS, "after")
    lock, f_lock = _run(scenario, _builtin(scenario, fits), METHODS, "lockstep")
    pd.testing.assert_frame_equal(after, lock, check_exact=True)
    assert f_after == f_lock == {}
    for m in METHODS:  # every method ran on every wheel
        for w in scenario.wheels:
            assert np.isfinite(after[f"fx_{m}_{w}"]).all(), (m, w)


class _Planted:
    """An estimator that fails at sample ``at`` of run ``run`` (1-based), as ``how`` says."""

    def __init__(self, at: int, how: str, run: int) -> None:
        self.at, self.how, self.run, self.calls = at, how, run, 0

    def update(self, U: float, i: float, w: float) -> float:
        k, self.calls = self.calls, self.calls + 1
        if self.run == 0 and k == self.at:
            if self.how == "raise":
                raise ZeroDivisionError(f"planted at sample {k}")
            return {"nan": math.nan, "inf": math.inf}[self.how]
        return 0.1 * U - i + 0.01 * w


def _planted_builder(scenario, params):
    """pio_model, three planted failures and one estimator that could not be built; the
    failures on the last wheel, in the last run, two of them at the same sample."""
    runs = {w: -1 for w in scenario.wheels}
    last, n_runs = scenario.wheels[-1], len(scenario.segments)

    def builder(wheel):
        runs[wheel] += 1
        late = runs[wheel] == n_runs - 1 and wheel == last
        return {
            "pio_model": build_estimator("pio_model", scenario.dt, params, None, {}),
            "raises": _Planted(120, "raise", 0 if late else -1),
            "nan": _Planted(120, "nan", 0 if late else -1),
            "inf": _Planted(40, "inf", 0 if wheel == scenario.wheels[0] else -1),  # in every run
            "unbuilt": ValueError("no identification"),
        }

    return builder


PLANTED = ("pio_model", "raises", "nan", "inf", "unbuilt")


@pytest.mark.parametrize(("name", "seconds"), [("jturn", 0.4), ("dyno_valid", 0.3)])
def test_planted_failures_stop_the_method_where_the_lockstep_path_stops_it(name, seconds):
    scenario = _scenario(name, seconds)
    params = nominal_params(ensure_fmu(scenario.plant), scenario.plant_parameters)
    after, f_after = _run(scenario, _planted_builder(scenario, params), PLANTED, "after")
    lock, f_lock = _run(scenario, _planted_builder(scenario, params), PLANTED, "lockstep")
    pd.testing.assert_frame_equal(after, lock, check_exact=True)
    assert list(f_after.items()) == list(f_lock.items())  # the same messages, in the same order
    first, last = scenario.wheels[0], scenario.wheels[-1]
    n = int(round(seconds / scenario.dt))
    t_last = (len(scenario.segments) - 1) * n * scenario.dt
    run = len(scenario.segments)
    assert f_after == {f"unbuilt/{w}": "could not be built: ValueError: no identification" for w in scenario.wheels} | {
        f"inf/{first}": "non-finite Fx estimate (inf) at t = 0.040 s (run 1)",
        f"raises/{last}": f"ZeroDivisionError: planted at sample 120 at t = {t_last + 0.12:.3f} s (run {run})",
        f"nan/{last}": f"non-finite Fx estimate (nan) at t = {t_last + 0.12:.3f} s (run {run})",
    }
    seg = after["segment"].to_numpy()
    k = np.flatnonzero(seg == run - 1)[120]  # the failing sample's row
    for m in ("raises", "nan"):
        col = after[f"fx_{m}_{last}"].to_numpy()
        assert np.isfinite(col[:k]).all() and np.isnan(col[k:]).all()
    col = after[f"fx_inf_{first}"].to_numpy()
    for r in range(run):  # it fails in every run (a new run builds a new estimator)
        in_run = col[seg == r]
        assert np.isfinite(in_run[:40]).all() and np.isnan(in_run[40:]).all()
    assert after[[f"fx_unbuilt_{w}" for w in scenario.wheels]].isna().all().all()
    assert np.isfinite(after[[f"fx_pio_model_{w}" for w in scenario.wheels]]).all().all()


def test_the_profile_and_the_progress_are_filled():
    scenario = _scenario("dyno_valid", 0.3)
    params = nominal_params(ensure_fmu(scenario.plant), scenario.plant_parameters)
    total = sum(scenario.samples(g) for g in scenario.segments)
    for path in ("after", "lockstep"):
        prof, done = LoopProfile(), []
        _run(scenario, _planted_builder(scenario, params), PLANTED, path, profile=prof, progress=done.append)
        assert sum(done) == total and prof.samples == total
        assert set(prof.estimators) == {"pio_model", "raises", "nan", "inf"}, path
        assert all(v > 0 for v in prof.estimators.values())
        assert prof.plant > 0 and prof.recording > 0


class _Counting:
    """A plant that counts its steps (the sample the loop is at)."""

    def __init__(self, plant):
        self._plant, self.steps = plant, 0

    def advance(self, dt):
        self.steps += 1
        return self._plant.advance(dt)

    def __getattr__(self, name):
        return getattr(self._plant, name)


class _Witness:
    """Records, at each update, how many steps the plant has made."""

    def __init__(self, plant: _Counting) -> None:
        self.plant, self.seen = plant, []

    def update(self, U: float, i: float, w: float) -> float:
        self.seen.append(self.plant.steps)
        return 0.0


class _LockstepWitness(_Witness):
    lockstep = True


@pytest.mark.parametrize("path", ["after", "lockstep"])
def test_an_estimator_that_declares_lockstep_is_updated_inside_the_loop(path):
    scenario = _scenario("dyno_valid", 0.05)
    scenario = dataclasses.replace(scenario, segments=scenario.segments[:1])
    fmu = ensure_fmu(scenario.plant)
    plant = _Counting(Plant.from_fmu(fmu, parameters=scenario.plant_parameters))
    witnesses = {"ordinary": _Witness(plant), "lockstep": _LockstepWitness(plant)}
    simulate(
        scenario, DisturbanceCase("clean"), 1, lambda: plant, lambda w: witnesses, tuple(witnesses), estimators=path
    )
    n = scenario.samples(scenario.segments[0])
    assert witnesses["lockstep"].seen == list(range(n))
    assert witnesses["ordinary"].seen == (list(range(n)) if path == "lockstep" else [n] * n)


def test_an_unknown_estimator_path_is_refused():
    with pytest.raises(ValueError, match=r"estimators must be one of \('after', 'lockstep'\), got 'later'"):
        simulate(load_scenario("dyno_valid"), DisturbanceCase("clean"), 1, lambda: None, estimators="later")
