"""The continuous-time grey-box fit of the EDWM (estimators.greybox): on noise-free data of an
EDWM it recovers the physical parameters (the mechanical ones given the wheel radius)."""

import numpy as np
import pytest

from estimators.edwm import EDWMParams, discretize
from estimators.greybox import entries_of, fit_greybox, params_of

TS = 1e-3
DATASHEET = EDWMParams()
# the deviated plant variant of the default campaign (R +10 %, L +15 %, Ka and Kt -6 %, J +8 %,
# b x3), radius as the datasheet's (the scale the data leave open)
TRUE = EDWMParams(R=0.275, L=1.15e-3, Ka=0.752, Kt=0.752, J=1.296, b=0.15, r=0.3)


def _data(p, N=6000, seed=3, segments=1):
    """Random binary voltage, Gaussian force, the exact ZOH response, restarted from rest at
    every segment (a row spanning two segments would not fit any model)."""
    rng = np.random.default_rng(seed)
    d = discretize(p, TS)
    U = 100.0 + 20.0 * np.sign(rng.standard_normal(N))
    F = 600.0 + 200.0 * rng.standard_normal(N)
    seg = np.repeat(np.arange(segments), -(-N // segments))[:N]
    x = np.zeros((N, 2))
    for t in range(N - 1):
        if seg[t + 1] != seg[t]:
            x[t + 1] = 0.0
            continue
        x[t + 1] = d.Ad @ x[t] + d.Bd[:, 0] * U[t] + d.Dd[:, 0] * F[t]
    return U, F, x[:, 0], x[:, 1], seg


@pytest.mark.parametrize("segments", [1, 3])
def test_noise_free_fit_recovers_the_parameters(segments):
    U, F, i, w, seg = _data(TRUE, segments=segments)
    fit = fit_greybox(U, F, i, w, TS, DATASHEET, segments=seg)
    for name in ("R", "L", "Ka", "Kt", "J", "b", "r"):
        assert getattr(fit.params, name) == pytest.approx(getattr(TRUE, name), rel=1e-6), name
    np.testing.assert_allclose(fit.theta, entries_of(TRUE), rtol=1e-6)
    np.testing.assert_allclose(
        np.sort_complex(fit.eigenvalues()), np.sort_complex(np.linalg.eigvals(discretize(TRUE, TS).Ad)), rtol=1e-9
    )
    assert fit.cost < 1e-20 and fit.rows == len(U) - segments


def test_the_mechanical_scale_comes_from_the_radius():
    """The data fix Kt/J, b/J, r/J: another radius scales J, Kt and b alike."""
    theta = entries_of(TRUE)
    p = params_of(theta, 2 * TRUE.r)
    assert (p.J, p.Kt, p.b) == pytest.approx((2 * TRUE.J, 2 * TRUE.Kt, 2 * TRUE.b), rel=1e-12)
    assert (p.R, p.L, p.Ka) == pytest.approx((TRUE.R, TRUE.L, TRUE.Ka), rel=1e-12)
    with pytest.raises(ValueError, match="signs"):
        params_of(-theta, TRUE.r)


def test_bad_input_is_named():
    U, F, i, w, _ = _data(TRUE, N=100)
    with pytest.raises(ValueError, match="same length"):
        fit_greybox(U[:-1], F, i, w, TS, DATASHEET)
    bad = i.copy()
    bad[5] = np.nan
    with pytest.raises(ValueError, match="i contains NaN"):
        fit_greybox(U, F, bad, w, TS, DATASHEET)
    with pytest.raises(ValueError, match="at least 10"):
        fit_greybox(U[:5], F[:5], i[:5], w[:5], TS, DATASHEET)
