"""estimators.identifier_feed.feed_identifier: a record through an online identifier in
compiled runs, bit for bit the eigenvalue track, model and state of one ``update`` per sample
(with breaks between runs, the prefilter, the NaN policy)."""

from __future__ import annotations

import numpy as np
import pytest
from est_helpers import TS, noisy_edwm_record

from estimators.identification import make_identifier
from estimators.identifier_feed import feed_identifier
from estimators.registry import IDENTIFIED_METHODS


def _record(n=6000, seed=5, noise=0.005):
    return noisy_edwm_record(n, seed, noise)


def _one_by_one(ident, U, F, i, w, starts):
    """The reference: one update per sample, as identify fed it before."""
    track = np.full((U.size, 2), np.nan + 0j)
    ev = None
    for t, (a, b, c, d) in enumerate(zip(U.tolist(), F.tolist(), i.tolist(), w.tolist())):
        if starts[t]:
            ident.break_sequence()
        if ident.update(a, b, c, d):
            ev = ident.eigenvalues()
        if ev is not None:
            track[t] = ev
    return track


def _scales(*arrays):
    return [float(np.sqrt(np.mean(a * a))) for a in arrays]


def _same_state(a, b):
    rec_a, rec_b = a.rec, b.rec
    for name in ("_fa", "_ia", "_ra", "_ri"):
        if hasattr(rec_a, name):
            assert np.array_equal(getattr(rec_a, name), getattr(rec_b, name), equal_nan=True), name
    assert np.array_equal(a._os, b._os, equal_nan=True) and np.array_equal(a._lp, b._lp)


@pytest.mark.parametrize("method", IDENTIFIED_METHODS)
@pytest.mark.parametrize("prefilter", [None, 10.0])
def test_the_track_model_and_state_are_those_of_the_per_sample_updates(method, prefilter):
    U, F, i, w = _record()
    starts = np.zeros(U.size, dtype=bool)
    starts[[2000, 2001, 4500]] = True  # three runs and a one-sample one
    kw = {"scales": _scales(U, F, i, w), "prefilter": prefilter, "update_every": 7}
    a, b = make_identifier(method, TS, **kw), make_identifier(method, TS, **kw)
    got = feed_identifier(a, U, F, i, w, starts)
    want = _one_by_one(b, U, F, i, w, starts)
    assert np.isfinite(want[-1]).all()  # a model was identified
    assert np.array_equal(got, want, equal_nan=True)
    _same_state(a, b)
    ma, mb = a.model_physical(), b.model_physical()
    assert np.array_equal(ma.A, mb.A) and np.array_equal(ma.B, mb.B)


def test_bias_compensated_least_squares_is_fed_with_its_own_models():
    """rls with a noise level forms each model in its Python part (the compensated solve); the
    compiled feed must not give it the kernels' plain least-squares models."""
    U, F, i, w = _record(noise=0.05)
    starts = np.zeros(U.size, dtype=bool)
    starts[3000] = True
    kw = {"scales": _scales(U, F, i, w), "update_every": 7, "noise_std": [0.0, 0.0, 0.05, 0.05]}
    a, b = make_identifier("rls", TS, **kw), make_identifier("rls", TS, **kw)
    plain = make_identifier("rls", TS, scales=kw["scales"], update_every=7)
    got = feed_identifier(a, U, F, i, w, starts)
    want = _one_by_one(b, U, F, i, w, starts)
    assert np.isfinite(want[-1]).all()
    assert np.array_equal(got, want, equal_nan=True)
    assert np.array_equal(a.model_physical().A, b.model_physical().A)
    # the compensation moved the model: the check above would not see plain least squares
    assert not np.allclose(feed_identifier(plain, U, F, i, w, starts)[-1], want[-1], rtol=1e-6)


@pytest.mark.parametrize("method", ["csir", "cffsir"])
def test_nonfinite_samples_take_the_identifiers_policy(method):
    U, F, i, w = _record(3000)
    i[700] = np.nan
    F[1500] = np.inf
    starts = np.zeros(U.size, dtype=bool)
    kw = {"scales": [100.0, 600.0, 10.0, 50.0], "nonfinite": "skip"}
    a, b = make_identifier(method, TS, **kw), make_identifier(method, TS, **kw)
    assert np.array_equal(feed_identifier(a, U, F, i, w, starts), _one_by_one(b, U, F, i, w, starts), equal_nan=True)
    _same_state(a, b)


@pytest.mark.parametrize("method", ["cffsir", "rls"])
def test_a_record_the_identifier_refuses_raises_as_update_does(method):
    U, F, i, w = _record(1000)
    w[300] = np.nan
    starts = np.zeros(U.size, dtype=bool)
    errors = []
    for feed in (feed_identifier, _one_by_one):
        with pytest.raises(ValueError) as exc:
            feed(make_identifier(method, TS, scales=[100.0, 600.0, 10.0, 50.0]), U, F, i, w, starts)
        errors.append(str(exc.value))
    assert errors[0] == errors[1]


def test_another_identifier_is_fed_sample_by_sample():
    class Counting:
        def __init__(self):
            self.samples, self.breaks = 0, []

        def break_sequence(self):
            self.breaks.append(self.samples)

        def update(self, U, F, i, w):
            self.samples += 1
            return self.samples == 3

        def eigenvalues(self):
            return np.array([0.5 + 0j, 0.25 + 0j])

    U = np.arange(6.0)
    starts = np.array([False, False, True, False, False, True])
    ident = Counting()
    track = feed_identifier(ident, U, U, U, U, starts)
    assert ident.samples == 6 and ident.breaks == [2, 5]
    assert np.isnan(track[:2]).all() and np.array_equal(track[2:], np.tile([0.5, 0.25], (4, 1)))
