"""Identifiability of the EDWM force column from dynamometer-like data, and the clear rejection
of identified models without a continuous-time equivalent (docs/method.md, identification).

Theory checked here: on a dynamometer the tire force is produced by the wheel/roller system
itself. If that system (order ``n_c``) is driven by the voltage alone, the future forces of a
Hankel column are fixed by its ``n_c`` states and the future voltages, so the input Hankel data
``[U_f; F_f]`` (``2 i`` rows) has rank ``i + n_c`` and ``U U^T`` is singular for
``block_rows i > n_c``. An independent absorber torque on the roller restores full rank, and on
exact ZOH data the identified force column equals ``Dd = Gamma(Ad) [0, -r/J]^T``.
"""

from __future__ import annotations

import numpy as np
import pytest

from estimators.edwm import EDWMParams, discretize
from estimators.errors import InsufficientExcitationError, ModelExtractionError
from estimators.pipeline import IdentificationResult, make_estimator, make_identifier
from estimators.statespace import StateSpaceModel
from estimators.subspace import n4sid

TS = 1e-3  # s
P = EDWMParams()  # R = 0.25 Ohm, L = 1 mH, Ka = Kt = 0.8, J = 1.2 kg m2, b = 0.05, r = 0.3 m


def _dyno_data(load_amp: float, n: int = 3000, seed: int = 3):
    """Wheel (exact ZOH EDWM) on a roller (Jr = 10 kg m2, Rr = 0.6 m) with a linear tire
    ``F = ks (r w - Rr wr)``: a 3-state loop. Voltage PRBS +-9 V every sample around 75 V;
    absorber torque PRBS +-``load_amp`` [N m] every 10 samples."""
    rng = np.random.default_rng(seed)
    d = discretize(P, TS)
    Ad, Bd, Dd = d.Ad, d.Bd.ravel(), d.Dd.ravel()
    ks, Jr, Rr, c = 2400.0, 10.0, 0.6, 0.5  # N/(m/s), kg m2, m, N m s/rad
    U = 75.0 + 9.0 * rng.choice([-1.0, 1.0], size=n)
    TL = load_amp * np.repeat(rng.choice([-1.0, 1.0], size=n // 10 + 1), 10)[:n]
    x = np.array([20.0, 60.0])
    wr = 60.0 * P.r / Rr
    F = np.empty(n)
    Y = np.empty((n, 2))
    for t in range(n):
        F[t] = ks * (P.r * x[1] - Rr * wr)
        Y[t] = x
        x = Ad @ x + Bd * U[t] + Dd * F[t]
        wr = wr + TS / Jr * (Rr * F[t] - c * wr - TL[t])
    return np.column_stack([U, F]), Y, d


def _scaled_n4sid(u, y, block_rows):
    su, sy = np.sqrt((u * u).mean(0)), np.sqrt((y * y).mean(0))
    m = n4sid(u / su, y / sy, 2, block_rows, feedthrough=False, dt=TS)
    return StateSpaceModel(m.A, m.B / su[None, :], m.C * sy[:, None], m.D * 0.0, TS).to_physical()


def test_voltage_excitation_alone_leaves_the_force_rows_rank_deficient():
    u, y, _ = _dyno_data(load_amp=0.0)
    i = 10
    # input Hankel data [U_f; F_f]: rank i + n_c (n_c = 3: current, wheel and roller speed)
    H = np.vstack([np.lib.stride_tricks.sliding_window_view(u[:, k], i).T for k in range(2)])
    s = np.linalg.svd(H / np.linalg.norm(H, axis=1, keepdims=True), compute_uv=False)
    assert int(np.sum(s > 1e-9 * s[0])) == i + 3
    with pytest.raises(InsufficientExcitationError, match="U U\\^T .* is singular"):
        _scaled_n4sid(u, y, block_rows=i)


def test_independent_load_torque_makes_the_force_column_identifiable():
    u, y, d = _dyno_data(load_amp=100.0)
    m = _scaled_n4sid(u, y, block_rows=10)
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(m.A).real), np.sort(np.linalg.eigvals(d.Ad).real), rtol=1e-6)
    np.testing.assert_allclose(m.A, d.Ad, rtol=1e-5, atol=1e-8)
    np.testing.assert_allclose(m.B[:, 0], d.Bd.ravel(), rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(m.B[:, 1], d.Dd.ravel(), rtol=1e-4, atol=1e-9)


def _fake_identification(A: np.ndarray) -> IdentificationResult:
    ident = make_identifier("csir", TS)
    model = StateSpaceModel(A, np.array([[0.86, 1e-4], [3e-4, -2.5e-4]]), np.eye(2), np.zeros((2, 2)), TS)
    return IdentificationResult("csir", model, ident, np.empty((0, 2), dtype=complex))


def test_model_with_negative_real_eigenvalue_is_rejected_with_the_reason():
    bad = _fake_identification(np.array([[-0.7, -0.6], [5e-4, 0.998]]))
    with pytest.raises(
        ModelExtractionError,
        match=r"csir: the identified model is rejected: it is not the "
        r"zero-order-hold discretisation .*non-positive real axis",
    ):
        make_estimator("csir", TS, identification=bad)
    # the same for the hybrid force column (it needs the logarithm as well)
    with pytest.raises(ModelExtractionError, match="not the zero-order-hold discretisation"):
        make_estimator("csir", TS, identification=bad, params=P, force_column="nominal")


def test_true_model_is_accepted_and_keeps_its_force_column():
    d = discretize(P, TS)
    res = _fake_identification(d.Ad)
    res.model = StateSpaceModel(d.Ad, np.column_stack([d.Bd.ravel(), d.Dd.ravel()]), np.eye(2), np.zeros((2, 2)), TS)
    est = make_estimator("csir", TS, identification=res, online=False)
    np.testing.assert_allclose(est.observer.Dd.ravel(), d.Dd.ravel(), rtol=1e-12)
    # the continuous force input vector recovered through the ZOH integral is [0, -r/J]
    np.testing.assert_allclose(est._Dc, [0.0, -P.r / P.J], atol=1e-9)
