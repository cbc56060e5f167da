"""EDWM physics against closed forms and an independent ODE integration."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from estimators.edwm import (
    EDWMParams,
    continuous_eigenvalues,
    continuous_matrices,
    discrete_eigenvalues,
    discretize,
)

P = EDWMParams(R=0.3, L=2e-3, Ka=0.9, Kt=0.85, J=1.1, b=0.07, r=0.31)


def test_continuous_matrices_closed_form():
    m = continuous_matrices(P)
    np.testing.assert_allclose(m.A, [[-0.3 / 2e-3, -0.9 / 2e-3], [0.85 / 1.1, -0.07 / 1.1]])
    np.testing.assert_allclose(m.B.ravel(), [1 / 2e-3, 0.0])
    np.testing.assert_allclose(m.D.ravel(), [0.0, -0.31 / 1.1])
    np.testing.assert_array_equal(m.C, np.eye(2))


@pytest.mark.parametrize("Ts", [1e-4, 1e-3, 5e-3])
def test_zoh_matches_independent_integration(Ts):
    """One ZOH step from x0 with constant U, Fx equals the ODE solution at Ts."""
    c = continuous_matrices(P)
    d = discretize(P, Ts)
    x0 = np.array([40.0, 20.0])
    U, F = 150.0, 800.0

    def rhs(_t, x):
        return c.A @ x + c.B[:, 0] * U + c.D[:, 0] * F

    sol = solve_ivp(rhs, (0.0, Ts), x0, method="Radau", rtol=1e-12, atol=1e-12)
    x1 = d.Ad @ x0 + d.Bd[:, 0] * U + d.Dd[:, 0] * F
    np.testing.assert_allclose(x1, sol.y[:, -1], rtol=1e-8, atol=1e-9)


def test_eigenvalues_closed_form_vectorised_over_R():
    R = np.array([0.1, 0.25, 0.6, 2.0])
    ev = continuous_eigenvalues(P, R)
    assert ev.shape == (4, 2)
    for k, Rk in enumerate(R):
        ref = np.linalg.eigvals(continuous_matrices(P.with_R(Rk)).A)
        np.testing.assert_allclose(np.sort_complex(ev[k]), np.sort_complex(ref), rtol=1e-12)
    Ts = 1e-3
    evd = discrete_eigenvalues(P, Ts, R)
    for k, Rk in enumerate(R):
        ref = np.linalg.eigvals(discretize(P.with_R(Rk), Ts).Ad)
        np.testing.assert_allclose(np.sort_complex(evd[k]), np.sort_complex(ref), rtol=1e-12)


def test_scalar_eigenvalues_default_R():
    np.testing.assert_allclose(
        np.sort_complex(discrete_eigenvalues(P, 1e-3)),
        np.sort_complex(np.linalg.eigvals(discretize(P, 1e-3).Ad)),
        rtol=1e-12,
    )


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"R": -1.0}, "R=-1.0 must be finite and > 0"),
        ({"J": float("nan")}, "J=nan"),
        ({"L": "x"}, "L='x' is not a number"),
    ],
)
def test_bad_params(kwargs, match):
    with pytest.raises(ValueError, match=match):
        EDWMParams(**kwargs)


def test_bad_ts_and_R():
    with pytest.raises(ValueError, match="Ts must be finite and > 0"):
        discretize(P, 0.0)
    with pytest.raises(ValueError, match="R must be finite and > 0"):
        continuous_eigenvalues(P, np.array([0.1, -0.2]))
