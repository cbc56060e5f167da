"""estimators.batch.run_samples: a record through an estimator at once, bit for bit the
estimates (and the state) of one ``update`` per sample, NaN/Inf samples and errors included."""

from __future__ import annotations

import numpy as np
import pytest
from est_helpers import TS, edwm_io, noisy_edwm_record

from estimators import _jit
from estimators.batch import _batch_kernel, run_samples
from estimators.edwm import EDWMParams
from estimators.errors import DivergenceError
from estimators.pipeline import identify, make_estimator

P = EDWMParams()


def _record(n=3000, seed=3, noise=0.01):
    """``U`` [V], ``i`` [A], ``w`` [rad/s] of :func:`est_helpers.noisy_edwm_record`."""
    U, _, i, w = noisy_edwm_record(n, seed, noise)
    return U, i, w


def _one_by_one(est, U, i, w):
    return np.array([est.update(a, b, c) for a, b, c in zip(U.tolist(), i.tolist(), w.tolist())], dtype=float)


def _identified(method="rls", online=False):
    u, y, _ = edwm_io(4000, seed=7)
    fit = identify(method, u[:, 0], u[:, 1], y[:, 0], y[:, 1], TS)
    return lambda: make_estimator(method, TS, params=P, identification=fit, online=online)


BUILDERS = {
    "pio_model": lambda: make_estimator("pio_model", TS, params=P),
    "pi_classic": lambda: make_estimator("pi_classic", TS, params=P),
    "kalman": lambda: make_estimator("kalman", TS, params=P, meas_std=(0.01, 0.01)),
    "rls mode 2": _identified("rls"),
}


@pytest.mark.parametrize("name", sorted(BUILDERS))
def test_a_fixed_model_runs_in_the_batch_kernel_bit_for_bit(name):
    U, i, w = _record()
    a, b = BUILDERS[name](), BUILDERS[name]()
    assert _batch_kernel(a) is not None
    got = run_samples(a, U, i, w)
    want = _one_by_one(b, U, i, w)
    assert got.dtype == np.float64 and got.shape == U.shape
    assert np.array_equal(got, want)
    state = a.core._s if hasattr(a, "core") else a.observer._s
    ref = b.core._s if hasattr(b, "core") else b.observer._s
    assert np.array_equal(state, ref)  # the state after the run as well
    assert np.array_equal(run_samples(a, U[:50], i[:50], w[:50]), _one_by_one(b, U[:50], i[:50], w[:50]))


def test_both_kernel_paths_agree_with_the_per_sample_calls():
    """The interpreted kernels (no numba) give the same estimates as the compiled ones."""
    U, i, w = _record(800)
    est = BUILDERS["pio_model"]()
    s = est.core._s.copy()
    out_c, out_i = np.empty(U.size), np.empty(U.size)
    assert _jit.kernels().pio_run(U, i, w, s.copy(), out_c, 0) == U.size
    assert _jit.interpreted().pio_run(U, i, w, s.copy(), out_i, 0) == U.size
    assert np.array_equal(out_c, out_i)
    assert np.array_equal(out_c, _one_by_one(est, U, i, w))


@pytest.mark.parametrize("name", ["pio_model", "kalman"])
def test_nonfinite_samples_take_the_estimators_own_policy(name):
    U, i, w = _record(1000)
    i[100] = np.nan
    w[500] = np.inf
    U[501] = np.nan
    build = {
        "pio_model": lambda: make_estimator("pio_model", TS, params=P, nonfinite="skip"),
        "kalman": lambda: make_estimator("kalman", TS, params=P, meas_std=(0.01, 0.01), nonfinite="skip"),
    }[name]
    got, want = run_samples(build(), U, i, w), _one_by_one(build(), U, i, w)
    assert np.array_equal(got, want, equal_nan=True)
    assert np.isfinite(got[600:]).all()


def test_a_nonfinite_sample_under_raise_raises_as_update_does():
    U, i, w = _record(300)
    i[120] = np.nan
    with pytest.raises(ValueError) as batch:
        run_samples(make_estimator("pio_model", TS, params=P), U, i, w)
    with pytest.raises(ValueError) as single:
        _one_by_one(make_estimator("pio_model", TS, params=P), U, i, w)
    assert str(batch.value) == str(single.value) and "120" in str(batch.value)


def test_a_diverging_filter_raises_the_same_error():
    U, i, w = _record(300)
    w[200] = 1e308  # the gains times this overflow float64
    errors = []
    for run in (run_samples, _one_by_one):
        with pytest.raises(DivergenceError) as exc:
            run(make_estimator("pio_model", TS, params=P), U, i, w)
        errors.append(str(exc.value))
    assert errors[0] == errors[1]


def test_an_online_estimator_is_fed_sample_by_sample():
    U, i, w = _record(2000)
    build = _identified("rls", online=True)
    a = build()
    assert _batch_kernel(a) is None
    assert np.array_equal(run_samples(a, U, i, w), _one_by_one(build(), U, i, w))


def test_arrays_of_different_lengths_are_refused():
    U, i, w = _record(100)
    with pytest.raises(ValueError, match="one length"):
        run_samples(BUILDERS["pio_model"](), U, i[:-1], w)
