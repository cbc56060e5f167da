"""estimators.batch.run_until_failure: a record through an estimator until its first failing
sample, against one ``update`` per sample stopped the way the lockstep loop stops it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from est_helpers import TS, edwm_io, noisy_edwm_record

from estimators.batch import _runner, run_samples, run_until_failure
from estimators.edwm import EDWMParams
from estimators.pipeline import identify, make_estimator

P = EDWMParams()


def _record(n=2000, seed=5, noise=0.01):
    """``U`` [V], ``i`` [A], ``w`` [rad/s] of :func:`est_helpers.noisy_edwm_record`."""
    U, _, i, w = noisy_edwm_record(n, seed, noise)
    return U, i, w


def _lockstep(est, U, i, w):
    """The lockstep loop's rule, written out: ``float(update)`` per sample until it raises or
    is not finite -> (estimates before the failure, failing index or n, exception or None,
    the value returned at the failing sample)."""
    got = []
    for k, (a, b, c) in enumerate(zip(U.tolist(), i.tolist(), w.tolist())):
        try:
            fx = float(est.update(a, b, c))
        except Exception as exc:
            return np.array(got), k, exc, None
        if not math.isfinite(fx):
            return np.array(got), k, None, fx
        got.append(fx)
    return np.array(got), len(U), None, None


def _identified(method, online):
    u, y, _ = edwm_io(4000, seed=7)
    fit = identify(method, u[:, 0], u[:, 1], y[:, 0], y[:, 1], TS)
    return lambda **kw: make_estimator(method, TS, params=P, identification=fit, online=online, **kw)


BUILDERS = {
    "pio_model": lambda **kw: make_estimator("pio_model", TS, params=P, **kw),
    "pi_classic": lambda **kw: make_estimator("pi_classic", TS, params=P, **kw),
    "kalman": lambda **kw: make_estimator("kalman", TS, params=P, meas_std=(0.01, 0.01), **kw),
    "pio_adapt": lambda **kw: make_estimator("pio_adapt", TS, params=P, **kw),
    "rls mode 2": _identified("rls", online=False),
    "csir mode 2": _identified("csir", online=False),
    "rls mode 3": _identified("rls", online=True),
}
#: the estimators run in compiled kernels: on a fixed model, and the adapted PIO
KERNEL = {"pio_model", "pi_classic", "kalman", "rls mode 2", "csir mode 2", "pio_adapt"}


@pytest.mark.parametrize("name", sorted(BUILDERS))
def test_without_a_failure_every_estimate_is_the_per_sample_one(name):
    U, i, w = _record()
    a, b = BUILDERS[name](), BUILDERS[name]()
    assert (_runner(a) is not None) == (name in KERNEL)
    fx, stop, error = run_until_failure(a, U, i, w)
    want, k, exc, _ = _lockstep(b, U, i, w)
    assert (stop, error, k, exc) == (len(U), None, len(U), None)
    assert fx.dtype == np.float64 and np.array_equal(fx, want)


@pytest.mark.parametrize("name", sorted(KERNEL | {"rls mode 3"}))
@pytest.mark.parametrize("where", [0, 700, 1999])
def test_a_nan_input_under_the_raise_policy_stops_at_that_sample(name, where):
    """The kernel leaves a NaN sample to ``update``, whose policy raises: the run stops there
    with that exception, the estimates before it those of the per-sample calls."""
    U, i, w = _record()
    i[where] = np.nan
    a, b = BUILDERS[name](nonfinite="raise"), BUILDERS[name](nonfinite="raise")
    fx, stop, error = run_until_failure(a, U, i, w)
    want, k, exc, _ = _lockstep(b, U, i, w)
    assert stop == k == where
    assert type(error) is type(exc) and str(error) == str(exc) and str(error)
    assert np.array_equal(fx[:stop], want)


@pytest.mark.parametrize("name", ["pio_model", "kalman"])
def test_the_skip_policy_goes_on_past_nan_samples(name):
    U, i, w = _record()
    i[100], w[500], U[501] = np.nan, np.inf, np.nan
    a, b = BUILDERS[name](nonfinite="skip"), BUILDERS[name](nonfinite="skip")
    fx, stop, error = run_until_failure(a, U, i, w)
    want, k, exc, bad = _lockstep(b, U, i, w)
    assert (stop, error) == (k, exc) and stop <= len(U)
    assert np.array_equal(fx[:stop], want)
    if stop < len(U):  # a skipped sample's estimate may be NaN: that stops the method as well
        assert repr(float(fx[stop])) == repr(bad)


def test_an_overflowing_input_stops_the_kernel_path_with_the_estimators_error():
    """A sample whose state would overflow: the kernel hands it to ``update``, which raises its
    divergence error; the state before it is the per-sample one."""
    U, i, w = _record()
    U[1200] = 1e308
    a, b = BUILDERS["pio_model"](), BUILDERS["pio_model"]()
    fx, stop, error = run_until_failure(a, U, i, w)
    want, k, exc, _ = _lockstep(b, U, i, w)
    assert stop == k and type(error) is type(exc) and str(error) == str(exc)
    assert np.array_equal(fx[:stop], want)
    assert np.array_equal(a.core._s, b.core._s)


class _Planted:
    """An estimator that fails at sample ``at`` in the way ``how`` says; counts its calls."""

    def __init__(self, at: int, how: str) -> None:
        self.at, self.how, self.calls = at, how, 0

    def update(self, U: float, i: float, w: float):
        k, self.calls = self.calls, self.calls + 1
        if k == self.at:
            if self.how == "raise":
                raise RuntimeError(f"planted at sample {k}")
            return {"nan": math.nan, "inf": math.inf, "-inf": -math.inf, "text": "x", "none": None}[self.how]
        return U + 0.5 * i - w


@pytest.mark.parametrize("how", ["raise", "nan", "inf", "-inf", "text", "none"])
@pytest.mark.parametrize("at", [0, 37, 99])
def test_a_planted_failure_stops_the_run_and_feeds_no_later_sample(how, at):
    U, i, w = _record(100)
    est = _Planted(at, how)
    fx, stop, error = run_until_failure(est, U, i, w)
    want, k, exc, bad = _lockstep(_Planted(at, how), U, i, w)
    assert stop == k == at and est.calls == at + 1
    np.testing.assert_array_equal(fx[:stop], U[:at] + 0.5 * i[:at] - w[:at])
    assert np.array_equal(fx[:stop], want)
    if how in ("raise", "text", "none"):  # float("x"), float(None) raise as the loop's float() does
        assert type(error) is type(exc) and str(error) == str(exc)
    else:
        assert error is None and repr(float(fx[stop])) == repr(bad) == repr(float(how))


def test_inputs_of_different_lengths_are_refused():
    with pytest.raises(ValueError, match="one length"):
        run_until_failure(_Planted(5, "nan"), np.zeros(3), np.zeros(3), np.zeros(4))


def test_an_empty_record_feeds_nothing():
    est = _Planted(0, "raise")
    fx, stop, error = run_until_failure(est, np.zeros(0), np.zeros(0), np.zeros(0))
    assert (fx.shape, stop, error, est.calls) == ((0,), 0, None, 0)


def _hot_record(n=6000, seed=9):
    """A record of a winding hotter than the datasheet's (R 0.4 Ohm): the adapted PIO moves
    its R^ and rebuilds its model many times."""
    u, y, _ = edwm_io(n, seed=seed, params=P.with_R(0.4))
    return u[:, 0].copy(), y[:, 0].copy(), y[:, 1].copy()


@pytest.mark.parametrize("nonfinite", ["raise", "skip"])
def test_the_adapted_pio_runs_compiled_bit_for_bit_with_its_rebuilds(nonfinite):
    """run_samples of pio_adapt against one update per sample: every estimate, both state
    arrays and the count of models adopted and refused (the Python part the compiled run
    stops for), NaN samples under the skip policy included."""
    U, i, w = _hot_record()
    if nonfinite == "skip":
        i[1000], w[3000], U[3001] = np.nan, np.inf, np.nan
    a, b = (make_estimator("pio_adapt", TS, params=P, rebuild_tol=1e-4, nonfinite=nonfinite) for _ in range(2))
    got = run_samples(a, U, i, w)
    want = np.array([b.update(x, y, z) for x, y, z in zip(U.tolist(), i.tolist(), w.tolist())])
    assert np.array_equal(got, want, equal_nan=True)
    assert b.models_accepted_ > 10  # the rebuilds were exercised
    assert (a.models_accepted_, a.models_rejected_, a.last_rejection_) == (
        b.models_accepted_,
        b.models_rejected_,
        b.last_rejection_,
    )
    assert np.array_equal(a._es, b._es, equal_nan=True)
    assert np.array_equal(a.observer._s, b.observer._s, equal_nan=True)
    assert a.R_model == b.R_model != P.R
