"""The structured extraction inside the compiled run of feed_identifier
(estimators._feed_kernels.structured_feed): bit for bit the models, the eigenvalue track, the
callbacks and the state of one ``update`` per sample, through bias compensation, extractions
that give no model (info_cond_max), excitation losses and restarts, the interpreted kernels,
and a full output buffer."""

from __future__ import annotations

import numpy as np
import pytest
from est_helpers import TS, noisy_edwm_record

import estimators.identification as identification_module
from estimators import _jit
from estimators.identification import identify, make_identifier
from estimators.identifier_feed import feed_identifier
from estimators.statespace import StateSpaceModel


def _record(n=5000, seed=11, noise=0.005):
    return noisy_edwm_record(n, seed, noise)


def _one_by_one(ident, U, F, i, w, starts):
    """The reference: one ``update`` per sample; the track and every new model (sample, A, B)."""
    track = np.full((U.size, 2), np.nan + 0j)
    models, ev = [], None
    for t, (a, b, c, d) in enumerate(zip(U.tolist(), F.tolist(), i.tolist(), w.tolist())):
        if starts[t]:
            ident.break_sequence()
        if ident.update(a, b, c, d):
            ev = ident.eigenvalues()
            m = ident.rec.model()
            models.append((t, m.A.copy(), m.B.copy()))
        if ev is not None:
            track[t] = ev
    return track, models


def _fed(ident, U, F, i, w, starts):
    models = []

    def seen(t):
        m = ident.rec.model()
        models.append((t, m.A.copy(), m.B.copy()))

    return feed_identifier(ident, U, F, i, w, starts, on_model=seen), models


def _same(a, b):
    for name in ("_fa", "_ia"):
        assert np.array_equal(getattr(a.rec, name), getattr(b.rec, name), equal_nan=True), name
    assert np.array_equal(a._os, b._os) and np.array_equal(a._lp, b._lp)
    for name in ("extraction_failures_", "excitation_losses_", "last_error_", "subspace_iterations_", "excitation_ok_"):
        assert getattr(a.rec, name) == getattr(b.rec, name), name
    ma, mb = a.rec.model(), b.rec.model()
    for x, y in ((ma.A, mb.A), (ma.B, mb.B), (ma.C, mb.C), (ma.D, mb.D)):
        assert np.array_equal(x, y) and x.flags.c_contiguous == y.flags.c_contiguous
    assert ma.dt == mb.dt and np.array_equal(a.eigenvalues(), b.eigenvalues())


def _check(method, kw, U, F, i, w, starts):
    a, b = make_identifier(method, TS, **kw), make_identifier(method, TS, **kw)
    got, got_models = _fed(a, U, F, i, w, starts)
    want, want_models = _one_by_one(b, U, F, i, w, starts)
    assert len(want_models) > 10  # models were identified
    assert np.array_equal(got, want, equal_nan=True)
    assert [t for t, _, _ in got_models] == [t for t, _, _ in want_models]
    for (_, A1, B1), (_, A2, B2) in zip(got_models, want_models):
        assert np.array_equal(A1, A2) and np.array_equal(B1, B2)
    _same(a, b)
    return a


SCALES = [100.0, 600.0, 0.5, 5.0]


@pytest.mark.parametrize("method", ["csir", "cffsir", "aff"])
@pytest.mark.parametrize("extra", [{"prefilter": 10.0}, {"noise_std": [0.0, 0.0, 0.005, 0.005]}])
def test_models_callbacks_track_and_state_are_those_of_the_per_sample_updates(method, extra):
    U, F, i, w = _record()
    starts = np.zeros(U.size, dtype=bool)
    starts[[1500, 3300]] = True
    _check(method, {"scales": SCALES, "update_every": 10, "window": 800, **extra}, U, F, i, w, starts)


@pytest.mark.parametrize("method", ["csir", "cffsir"])
def test_excitation_losses_and_restarts_take_the_python_part(method):
    U, F, i, w = _record(6000)
    quiet = slice(2000, 3500)  # no excitation at all: the window's moments become singular
    U[quiet], F[quiet], i[quiet], w[quiet] = 0.0, 0.0, 0.0, 0.0
    a = _check(method, {"scales": SCALES, "update_every": 5, "window": 400}, U, F, i, w, np.zeros(U.size, bool))
    assert a.rec.excitation_losses_ >= 1  # the case this test is about happened


def test_extractions_that_give_no_model_take_the_python_part():
    U, F, i, w = _record(5000)
    F[2500:] = 600.0  # the force stops exciting: the normal equations' condition grows
    kw = {"scales": SCALES, "update_every": 10, "window": 600, "info_cond_max": 200.0}
    a = _check("csir", kw, U, F, i, w, np.zeros(U.size, bool))
    assert a.rec.extraction_failures_ >= 100  # the case this test is about happened


def test_the_interpreted_kernels_give_the_compiled_run_bit_for_bit():
    U, F, i, w = _record(2500)
    starts = np.zeros(U.size, dtype=bool)
    kw = {"scales": SCALES, "update_every": 10, "window": 500, "prefilter": 10.0}
    a, b = make_identifier("cffsir", TS, **kw), make_identifier("cffsir", TS, **kw)
    b.rec._kern = _jit.interpreted()
    ta, ma = _fed(a, U, F, i, w, starts)
    tb, mb = _fed(b, U, F, i, w, starts)
    assert np.array_equal(ta, tb, equal_nan=True) and len(ma) == len(mb) > 10
    for (t1, A1, B1), (t2, A2, B2) in zip(ma, mb):
        assert t1 == t2 and np.array_equal(A1, A2) and np.array_equal(B1, B2)


def test_a_full_output_leaves_the_next_extraction_to_the_caller():
    """Room for one model: each run stops at the next extraction, which the caller's Python
    part then does; the models and the state are still those of the per-sample updates."""
    U, F, i, w = _record(3000)
    starts = np.zeros(U.size, dtype=bool)
    ident = make_identifier("csir", TS, scales=SCALES, update_every=10, window=500)
    _, want_models = _one_by_one(
        make_identifier("csir", TS, scales=SCALES, update_every=10, window=500), U, F, i, w, starts
    )
    rec, kern = ident.rec, ident.rec._kernels()
    at, ab = np.empty(1, dtype=np.int64), np.empty((1, 8))
    ev, has = np.empty((1, 2), dtype=complex), np.empty(1, dtype=np.int64)
    models, full_stops, k = [], 0, 0
    while k < U.size:
        j, code, n = kern.structured_feed(
            U, F, i, w, ident._os, ident._lp, rec._fa, rec._ia, k, U.size, at, ab, ev, has
        )
        if n:
            models.append((int(at[0]), ab[0, :4].reshape(2, 2).copy()))
            full_stops += code == 2
        if j == U.size:
            break
        if ident._after_sample(int(code)):
            models.append((j, ident.rec.model().A.copy()))
        k = j + 1
    assert full_stops > 10  # the case this test is about happened
    assert [t for t, _ in models] == [t for t, _, _ in want_models]
    assert all(np.array_equal(A, B) for (_, A), (_, B, _) in zip(models, want_models))


@pytest.mark.parametrize("method", ["csir", "cffsir"])
def test_the_row_split_identification_is_unchanged(method):
    """identify with the row split (its two identifiers' models through on_model) against the
    same record fed one update per sample, models combined as the split does."""
    U, F, i, w = _record(5000, noise=0.01)
    seg = np.repeat([0, 1], [2600, 2400])
    kw = {"prefilter": 10.0, "electrical_row": "compensated", "update_every": 10, "window": 900}
    got = identify(method, U, F, i, w, TS, segments=seg, fx_alignment="midpoint", **kw)

    class PerSample:  # not the kernels' identifier type: feed_identifier takes the update loop
        def __init__(self, inner):
            self.inner, self.rec = inner, inner.rec

        def break_sequence(self):
            self.inner.break_sequence()

        def update(self, *s):
            return self.inner.update(*s)

        def eigenvalues(self):
            return self.inner.eigenvalues()

    def slow(ident, *args, **kw):
        return feed_identifier(PerSample(ident), *args, **kw)

    mp = pytest.MonkeyPatch()
    mp.setattr(identification_module, "feed_identifier", slow)
    try:
        want = identify(method, U, F, i, w, TS, segments=seg, fx_alignment="midpoint", **kw)
    finally:
        mp.undo()
    assert np.array_equal(got.eigenvalue_track, want.eigenvalue_track, equal_nan=True)
    assert np.array_equal(got.model.A, want.model.A) and np.array_equal(got.model.B, want.model.B)
    for x, y in ((got.identifier, want.identifier), (got.electrical_identifier, want.electrical_identifier)):
        _same(x, y)


def test_the_ordered_closed_form_is_the_models_eigenvalues():
    rng = np.random.default_rng(3)
    mats = [rng.standard_normal((2, 2)) for _ in range(300)]
    mats += [np.array([[0.9, 0.0], [0.0, 0.9]]), np.array([[0.5, 1.0], [-1.0, 0.5]]), np.zeros((2, 2))]
    mats += [np.array([[0.8, 0.0], [0.0, 0.3]]), np.array([[0.3, 0.0], [0.0, 0.8]]), np.array([[1.0, 1e-300], [0, 1]])]
    for kern in (_jit.kernels(), _jit.interpreted()):
        for A in mats:
            ok, l1, l2 = kern.ordered_eig2(np.ascontiguousarray(A))
            want = StateSpaceModel(A, np.zeros((2, 1)), np.eye(2), np.zeros((2, 1))).eigenvalues()
            assert ok and np.array_equal(np.array([l1, l2]), want), A
        ok, _, _ = kern.ordered_eig2(np.array([[np.inf, 0.0], [0.0, 1.0]]))
        assert not ok  # not finite: left to LAPACK, as the model does


@pytest.mark.parametrize(
    "method, kw",
    [
        ("rls", {}),
        ("riv", {"prefilter": 10.0}),
        ("csir", {"window": 700}),
        ("aff", {"window": 700, "prefilter": 10.0}),
        ("csir", {"window": 700, "extraction": "subspace", "block_rows": 4}),
    ],
)
def test_on_models_gets_every_model_in_order_as_the_per_sample_updates(method, kw):
    U, F, i, w = _record(4000)
    starts = np.zeros(U.size, dtype=bool)
    starts[[1200, 2900]] = True
    kw = {"scales": SCALES, "update_every": 10, **kw}
    a, b = make_identifier(method, TS, **kw), make_identifier(method, TS, **kw)
    batches = []
    got = feed_identifier(a, U, F, i, w, starts, on_models=lambda ts, A: batches.append((ts, A)))
    want, want_models = _one_by_one(b, U, F, i, w, starts)
    assert np.array_equal(got, want, equal_nan=True) and len(want_models) > 10
    ts = np.concatenate([t for t, _ in batches])
    As = np.concatenate([A for _, A in batches])
    assert ts.tolist() == [t for t, _, _ in want_models]
    assert np.array_equal(As, np.array([A for _, A, _ in want_models]))
    ma, mb = a.rec.model(), b.rec.model()
    assert (
        np.array_equal(ma.A, mb.A) and np.array_equal(ma.B, mb.B) and np.array_equal(a.eigenvalues(), b.eigenvalues())
    )
    for name in ("_fa", "_ia", "_ra", "_ri"):
        if hasattr(a.rec, name):
            assert np.array_equal(getattr(a.rec, name), getattr(b.rec, name), equal_nan=True), name
