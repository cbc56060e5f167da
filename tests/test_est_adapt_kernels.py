"""Kernels of the online estimator (mode 3): the closed-form 2x2 model update against the
matrix functions of scipy, the pole placement against its design equations, and the compiled
kernels against the same kernels interpreted."""

import numpy as np
import pytest
from est_helpers import TS, edwm_io, simulate_edwm_scalar
from scipy.linalg import expm, logm

from estimators import _adapt_kernels as AK
from estimators import _jit
from estimators.edwm import EDWMParams
from estimators.observer import DEFAULT_POLES, design_gains, pole_coefficients
from estimators.pipeline import identify, make_estimator

KERNELS = [_jit.interpreted()] + ([_jit.kernels()] if _jit.numba_enabled() else [])


def _random_discrete(rng, complex_pair):
    """A 2x2 ``Ad = expm(Ac Ts)`` with real or complex continuous eigenvalues."""
    V = rng.standard_normal((2, 2))
    if complex_pair:
        sig, om = -rng.uniform(5, 300), rng.uniform(10, 900)
        core = np.array([[sig, om], [-om, sig]])
    else:
        core = np.diag(-rng.uniform(0.1, 800, 2))
    Ac = V @ core @ np.linalg.inv(V)
    return Ac, expm(Ac * TS)


@pytest.mark.parametrize("kern", KERNELS, ids=lambda k: "compiled" if k.compiled else "interp")
@pytest.mark.parametrize("complex_pair", [False, True])
def test_continuous_and_zoh_match_the_matrix_functions(kern, complex_pair):
    rng = np.random.default_rng(5 + complex_pair)
    for _ in range(20):
        Ac, Ad = _random_discrete(rng, complex_pair)
        bd = rng.standard_normal(2)
        A_got, b_got = np.empty((2, 2)), np.empty(2)
        assert kern.continuous2(Ad, bd, TS, A_got, b_got) == AK.ACCEPTED
        L = np.real(logm(Ad)) / TS  # the principal logarithm
        np.testing.assert_allclose(A_got, L, rtol=1e-9, atol=1e-9 * np.abs(L).max())
        # B = Gamma^-1 Bd with Gamma = int_0^Ts expm(A t) dt from the block exponential
        big = np.zeros((4, 4))
        big[:2, :2] = L * TS
        big[:2, 2:] = np.eye(2) * TS
        gamma = expm(big)[:2, 2:]
        np.testing.assert_allclose(gamma @ b_got, bd, rtol=1e-9, atol=1e-12 * np.abs(bd).max())
        Bc = rng.standard_normal((2, 2))
        Ad2, Bd2 = np.empty((2, 2)), np.empty((2, 2))
        kern.zoh2(Ac, Bc, TS, Ad2, Bd2)
        big[:2, :2] = Ac * TS
        big[:2, 2:] = Bc * TS
        ref = expm(big)
        np.testing.assert_allclose(Ad2, ref[:2, :2], rtol=1e-13, atol=1e-14)
        np.testing.assert_allclose(Bd2, ref[:2, 2:], rtol=1e-12, atol=1e-13 * np.abs(ref[:2, 2:]).max())


@pytest.mark.parametrize("kern", KERNELS, ids=lambda k: "compiled" if k.compiled else "interp")
def test_eig2_and_no_logarithm(kern):
    rng = np.random.default_rng(3)
    for _ in range(50):
        A = rng.standard_normal((2, 2))
        l1, l2, cond = kern.eig2(A)
        want = np.sort_complex(np.linalg.eigvals(A).astype(complex))
        np.testing.assert_allclose(np.sort_complex(np.array([l1, l2])), want, rtol=1e-12, atol=1e-14)
        lam, V = np.linalg.eig(A)
        cond_ref = np.linalg.norm(V) * np.linalg.norm(np.linalg.inv(V))
        np.testing.assert_allclose(cond, cond_ref, rtol=1e-9)
    out, b = np.empty((2, 2)), np.empty(2)
    assert kern.continuous2(np.diag([0.9, -0.5]), np.ones(2), TS, out, b) == AK.NO_LOG
    assert kern.continuous2(np.array([[0.9, 1.0], [0.0, 0.9]]), np.ones(2), TS, out, b) == AK.DEFECTIVE


@pytest.mark.parametrize("kern", KERNELS, ids=lambda k: "compiled" if k.compiled else "interp")
def test_candidate_design_equals_the_observer_design(kern):
    """An accepted candidate writes the model and the gains of design_gains for it."""
    p = EDWMParams()
    from estimators.edwm import continuous_matrices, discretize

    c = continuous_matrices(p)
    d = discretize(p, TS)
    ms = np.zeros(AK.N_MS + 6 * 4)
    ms[AK.M_CAP] = 4
    ms[AK.M_COUNT] = 4
    ms[AK.M_INV_SY : AK.M_INV_SY + 2] = 1.0
    ms[AK.M_RHO_MAX] = 1.0
    ms[AK.M_TS] = TS
    ms[AK.M_MECH : AK.M_MECH + 2] = c.A[1]
    ms[AK.M_MECH_BU] = c.B[1, 0]
    ms[AK.M_DC : AK.M_DC + 2] = c.D[:, 0]
    ms[AK.M_PHI1], ms[AK.M_KAPPA], ms[AK.M_P3] = pole_coefficients(DEFAULT_POLES, TS)
    ms[AK.M_KP_SCALE] = 1.0
    s = np.zeros(25)
    s[9:13] = 10.0  # a current model that predicts badly: the candidate's cost is lower
    # buffer rows of the exact model: [U, Fx, i, w, i+, w+]
    rng = np.random.default_rng(1)
    for k in range(4):
        x, u = rng.standard_normal(2) * 10, np.array([100.0, 500.0]) * rng.uniform(0.5, 1.5)
        xn = d.Ad @ x + d.Bd[:, 0] * u[0] + d.Dd[:, 0] * u[1]
        ms[AK.M_BUF + 6 * k : AK.M_BUF + 6 * k + 6] = [u[0], u[1], x[0], x[1], xn[0], xn[1]]
    B = np.column_stack([d.Bd[:, 0], d.Dd[:, 0]])
    assert kern.take_candidate(d.Ad.copy(), B, ms, s) == AK.ACCEPTED
    np.testing.assert_allclose(s[9:13].reshape(2, 2), d.Ad, rtol=1e-12)
    np.testing.assert_allclose(s[13:15], d.Bd[:, 0], rtol=1e-11)
    np.testing.assert_allclose(s[15:17], d.Dd[:, 0], rtol=1e-11)
    g = design_gains(s[9:13].reshape(2, 2), s[15:17], TS, DEFAULT_POLES)
    scale = np.abs(np.concatenate([g.Kg.ravel(), g.Ki, g.Kp]))
    got = s[17:25]
    want = np.concatenate([g.Kg.ravel(), g.Ki, g.Kp])
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-12 * scale.max())
    np.testing.assert_allclose(ms[AK.M_AE : AK.M_AE + 9].reshape(3, 3), g.Ae, rtol=1e-12, atol=1e-15)
    # the prediction test: the current (exact) model is not beaten by a worse one
    s2 = s.copy()
    assert kern.take_candidate(d.Ad * 1.001, B, ms, s2) == AK.COST
    assert ms[AK.M_INFO] > ms[AK.M_INFO + 1]
    np.testing.assert_array_equal(s2, s)


@pytest.mark.parametrize("kern", KERNELS, ids=lambda k: "compiled" if k.compiled else "interp")
def test_schur_stability_test_equals_the_spectral_radius(kern):
    rng = np.random.default_rng(11)
    for _ in range(400):
        A = rng.standard_normal((3, 3)) * rng.uniform(0.2, 0.8)
        rho = np.max(np.abs(np.linalg.eigvals(A)))
        if abs(rho - 1.0) > 1e-9:
            assert kern._schur_stable3(A) == (rho < 1.0)


def _hotter_winding(method, seed, F):
    """``method`` identified on 1500 exciting samples, and a record with the force ``F`` and a
    random binary voltage of a winding 20 % hotter (R 0.3 Ohm): ``(identification, U, y)``."""
    u, y, _ = edwm_io(1500, seed=seed)
    ident = identify(method, u[:, 0], u[:, 1], y[:, 0], y[:, 1], TS)
    rng = np.random.default_rng(seed + 1)
    U = 120.0 + 10.0 * np.sign(rng.standard_normal(len(F)))
    return ident, U, simulate_edwm_scalar(EDWMParams().with_R(0.3), TS, U, F)


@pytest.mark.skipif(not _jit.numba_enabled(), reason="numba not installed or FXBENCH_NO_NUMBA set")
@pytest.mark.parametrize("method", ["csir", "rls"])
def test_online_estimator_compiled_equals_interpreted(method):
    """Mode 3 (observer, pairing, identifier, candidate models) compiled and interpreted: the
    same force estimates and model decisions (to the last bits of the logarithms)."""
    N = 1200
    F = 500.0 + 200.0 * np.sin(2 * np.pi * np.arange(N) * TS)
    ident, U, yv = _hotter_winding(method, 4, F)
    fast, slow = (make_estimator(method, TS, identification=ident, accept_samples=100) for _ in range(2))
    slow.identifier.rec._kern = _jit.interpreted()
    a = [fast.update(float(U[k]), float(yv[k, 0]), float(yv[k, 1])) for k in range(N)]
    b = [slow.update(float(U[k]), float(yv[k, 0]), float(yv[k, 1])) for k in range(N)]
    assert slow._kstep[0] is _jit.interpreted().mode3_sample
    assert fast.models_accepted_ > 0
    assert (fast.models_accepted_, fast.models_rejected_) == (slow.models_accepted_, slow.models_rejected_)
    np.testing.assert_allclose(a, b, rtol=1e-12)
    np.testing.assert_allclose(fast.observer.Ad, slow.observer.Ad, rtol=1e-12)


@pytest.mark.parametrize("method", ["cffsir", "riv"])
def test_models_formed_in_the_kernel_equal_the_identifiers_own(method):
    """Mode 3 forms and tests the identifier's models inside its per-sample kernel: the
    identifier then holds the model it holds when fed the same aligned samples
    ``(U[t-1], Fx^[t], i[t-1], w[t-1])`` one update at a time."""
    import copy

    N = 800
    ident, U, yv = _hotter_winding(method, 6, np.full(N, 450.0))
    est = make_estimator(method, TS, identification=ident)
    ref = copy.deepcopy(ident.identifier)
    ref.break_sequence(at_rest=False)
    models = 0
    for k in range(N):
        fx = est.update(float(U[k]), float(yv[k, 0]), float(yv[k, 1]))
        if k:
            models += ref.update(float(U[k - 1]), fx, float(yv[k - 1, 0]), float(yv[k - 1, 1]))
    assert models == est.models_accepted_ + est.models_rejected_ > 50
    got, want = est.identifier.model_physical(), ref.model_physical()
    np.testing.assert_array_equal(got.A, want.A)
    np.testing.assert_array_equal(got.B, want.B)
    np.testing.assert_array_equal(est.identifier.rec.model().A, ref.rec.model().A)


def test_subspace_candidate_converts_like_model_physical():
    """A model of the subspace extraction (other coordinates, C != I) tested by the kernel that
    converts it itself gives the decision and the observer coefficients of the model converted
    by OnlineIdentifier.model_physical (numpy)."""
    u, y, _ = edwm_io(1500, seed=12)
    ident = identify(
        "cffsir", u[:, 0], u[:, 1], y[:, 0], y[:, 1], TS, extraction="subspace", scales=(110.0, 650.0, 40.0, 30.0)
    )
    rec_model = ident.identifier.rec.model()
    assert np.abs(rec_model.C - np.eye(2)).max() > 0.1  # really other coordinates
    est = make_estimator("cffsir", TS, identification=ident, accept_samples=4)
    ms, s = est._ms, est.observer._s
    ms[AK.M_COUNT] = 4
    phys = ident.identifier.model_physical()
    rng = np.random.default_rng(3)
    for k in range(4):  # samples of the identified model: the candidate predicts them best
        x, uk = rng.uniform(5, 50, 2), rng.uniform(100, 600, 2)
        row = np.concatenate([uk, x, phys.A @ x + phys.B @ uk])
        ms[AK.M_BUF + 6 * k : AK.M_BUF + 6 * k + 6] = row
    s[9:13] *= 1.01  # the current model predicts worse than the identified one
    kern = _jit.kernels()
    out = []
    for convert in (True, False):
        ms2, s2 = ms.copy(), s.copy()
        if convert:
            st = kern.take_subspace_candidate(rec_model.A, rec_model.B, rec_model.C, ms2, s2)
        else:
            phys = ident.identifier.model_physical()
            st = kern.take_candidate(phys.A, phys.B, ms2, s2)
        out.append((st, s2))
    assert out[0][0] == out[1][0] == AK.ACCEPTED
    np.testing.assert_allclose(out[0][1], out[1][1], rtol=1e-11, atol=1e-13)
    bad = rec_model.C * np.array([[1.0], [0.0]])  # singular C
    assert kern.take_subspace_candidate(rec_model.A, rec_model.B, bad, ms.copy(), s.copy()) == AK.C_SINGULAR
