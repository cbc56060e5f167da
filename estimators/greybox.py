r"""Grey-box fit of the EDWM's continuous-time structure from identification data
(``docs/method.md``, section "The continuous-time grey-box fit").

The continuous EDWM (``estimators.edwm``) has six free entries in a fixed zero pattern:

.. math::

    A_c = \begin{bmatrix} -R/L & -K_a/L \\ K_t/J & -b/J \end{bmatrix}, \quad
    B_c = \begin{bmatrix} 1/L & 0 \\ 0 & -r/J \end{bmatrix}
    \quad (\text{inputs } [U, F_x], \text{ states } [i, \omega])

the voltage does not act on the wheel speed and the force not on the current in continuous
time (after a zero-order hold both act on both). From measured ``[U, Fx] -> [i, w]`` the six
entries are identifiable, hence ``R``, ``L``, ``Ka`` (electrical) and the ratios ``Kt/J``,
``b/J``, ``r/J`` (mechanical: the data fix the mechanics only up to a common scale); with the
wheel radius ``r`` known (the datasheet's), ``J``, ``Kt`` and ``b`` follow.

The fit minimises the one-step prediction error of the exact ZOH discretisation over the six
entries (``theta``), each output scaled by its standard deviation,

.. math::

    \min_\theta \sum_t \left\| S^{-1} \left( x[t+1] - A_d(\theta) x[t] - B_d(\theta) u[t]
    \right) \right\|^2

by ``scipy.optimize.least_squares`` (trust region, analytic parameter scaling: ``theta``
relative to its start), started from the datasheet model (or from ``theta0``); no row spans two
segments. On noise-free data of an EDWM the minimum is zero at the true entries. The model is
then discretised (:func:`estimators.edwm.discretize`) for its eigenvalues.

Example
-------
>>> import numpy as np
>>> from estimators.edwm import EDWMParams, discretize
>>> p = EDWMParams(R=0.3, L=1.1e-3)
>>> d = discretize(p, 1e-3)
>>> rng = np.random.default_rng(0)
>>> u = np.column_stack([100 + 20 * np.sign(rng.standard_normal(3000)),
...                      600 + 200 * rng.standard_normal(3000)])
>>> x = np.zeros((3000, 2))
>>> for t in range(2999):
...     x[t + 1] = d.Ad @ x[t] + d.Bd[:, 0] * u[t, 0] + d.Dd[:, 0] * u[t, 1]
>>> fit = fit_greybox(u[:, 0], u[:, 1], x[:, 0], x[:, 1], 1e-3, EDWMParams())
>>> round(fit.params.R, 6), round(fit.params.L * 1e3, 6)
(0.3, 1.1)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm
from scipy.optimize import least_squares

from .edwm import EDWMParams, discretize
from .validation import check_sample_time

__all__ = ["GreyBoxFit", "fit_greybox", "entries_of", "params_of"]


@dataclass(frozen=True)
class GreyBoxFit:
    """A grey-box fit of the continuous EDWM.

    Attributes
    ----------
    theta : numpy.ndarray
        The six entries ``[-R/L, -Ka/L, Kt/J, -b/J, 1/L, -r/J]`` [1/s, V s/(rad H), ...].
    params : EDWMParams
        ``R`` [Ohm], ``L`` [H], ``Ka`` [V s/rad] from the data; ``J``, ``Kt``, ``b`` from the
        mechanical ratios with the given wheel radius ``r`` [m].
    Ad : numpy.ndarray
        ZOH-discretised state matrix (2, 2) at ``Ts``.
    cost : float
        Final mean squared scaled one-step error [-].
    rows : int
        Prediction rows fitted.
    nfev : int
        Model evaluations of the optimiser.
    """

    theta: np.ndarray
    params: EDWMParams
    Ad: np.ndarray
    cost: float
    rows: int
    nfev: int

    def eigenvalues(self) -> np.ndarray:
        """Discrete eigenvalues of the fitted model."""
        return np.linalg.eigvals(self.Ad).astype(complex)


def entries_of(params: EDWMParams) -> np.ndarray:
    """The six free entries ``[-R/L, -Ka/L, Kt/J, -b/J, 1/L, -r/J]`` of ``params``."""
    p = params
    return np.array([-p.R / p.L, -p.Ka / p.L, p.Kt / p.J, -p.b / p.J, 1.0 / p.L, -p.r / p.J])


def params_of(theta: np.ndarray, r: float) -> EDWMParams:
    """Physical parameters of the six entries with the wheel radius ``r`` [m] (the mechanical
    scale the data leave open). Raises ValueError when an entry has the wrong sign."""
    a11, a12, a21, a22, b1, d2 = (float(v) for v in theta)
    if not (b1 > 0 and a11 < 0 and a12 < 0 and a21 > 0 and a22 <= 0 and d2 < 0):
        raise ValueError(f"grey-box entries without a physical EDWM (signs): {list(theta)}")
    L = 1.0 / b1
    J = -r / d2
    return EDWMParams(R=-a11 * L, L=L, Ka=-a12 * L, Kt=a21 * J, J=J, b=-a22 * J, r=r)


def _discrete(theta: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    a11, a12, a21, a22, b1, d2 = theta
    big = np.zeros((4, 4))
    big[0, 0], big[0, 1], big[1, 0], big[1, 1] = a11, a12, a21, a22
    big[0, 2], big[1, 3] = b1, d2
    phi = expm(big * Ts)
    return phi[:2, :2], phi[:2, 2:]


def fit_greybox(
    U: np.ndarray,
    Fx: np.ndarray,
    i: np.ndarray,
    w: np.ndarray,
    Ts: float,
    prior: EDWMParams,
    *,
    segments: np.ndarray | None = None,
    theta0: np.ndarray | None = None,
    xtol: float = 1e-12,
) -> GreyBoxFit:
    """Fit the six continuous entries to measured data (module docstring).

    Parameters
    ----------
    U, Fx, i, w : numpy.ndarray
        Voltage [V], measured force [N], current [A], wheel speed [rad/s], shape (N,).
    Ts : float
        Sample time [s].
    prior : EDWMParams
        The start (datasheet) and the wheel radius ``r`` that fixes the mechanical scale.
    segments : numpy.ndarray, optional
        Segment id per sample: no prediction row spans a change.
    theta0 : numpy.ndarray, optional
        Another start for the six entries.
    xtol : float
        Relative step tolerance of the optimiser.

    Raises
    ------
    ValueError
        Arrays of different lengths, fewer than 10 usable rows, non-finite data, or a fit
        without a physical EDWM.
    """
    Ts = check_sample_time(Ts)
    arrs = [np.asarray(v, dtype=float).reshape(-1) for v in (U, Fx, i, w)]
    n = arrs[0].size
    if any(a.size != n for a in arrs):
        raise ValueError(f"U, Fx, i, w must have the same length, got {[a.size for a in arrs]}")
    for name, a in zip(("U", "Fx", "i", "w"), arrs):
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name} contains NaN/Inf")
    U, Fx, i, w = arrs
    ok = np.ones(n - 1, dtype=bool)
    if segments is not None:
        seg = np.asarray(segments).reshape(-1)
        if seg.size != n:
            raise ValueError(f"segments must have length {n}, got {seg.size}")
        ok = seg[1:] == seg[:-1]
    rows = int(ok.sum())
    if rows < 10:
        raise ValueError(f"fit_greybox needs at least 10 prediction rows, got {rows}")
    x0 = np.column_stack([i[:-1], w[:-1]])[ok]
    x1 = np.column_stack([i[1:], w[1:]])[ok]
    u = np.column_stack([U[:-1], Fx[:-1]])[ok]
    scale = np.std(np.column_stack([i, w]), axis=0)
    scale = np.where(scale > 0, scale, 1.0)
    start = entries_of(prior) if theta0 is None else np.asarray(theta0, dtype=float).reshape(6)

    def resid(z: np.ndarray) -> np.ndarray:
        Ad, Bd = _discrete(start * z, Ts)
        e = (x1 - x0 @ Ad.T - u @ Bd.T) / scale
        return e.reshape(-1)

    sol = least_squares(resid, np.ones(6), method="trf", xtol=xtol, ftol=1e-15, gtol=1e-15, max_nfev=2000)
    theta = start * sol.x
    params = params_of(theta, prior.r)
    return GreyBoxFit(
        theta=theta,
        params=params,
        Ad=discretize(params, Ts).Ad,
        cost=float(np.mean(sol.fun**2)),
        rows=rows,
        nfev=int(sol.nfev),
    )
