"""Electric drive wheel model (EDWM): one hub motor driving one wheel.

Continuous model (``docs/method.md`` section 1; Wang, Chen, Lu 2025, eq. (4)):

.. math::

    \\dot x = A x + B U + D F_x, \\qquad y = C x, \\qquad x = [i, \\omega]^T

    A = \\begin{bmatrix} -R/L & -K_a/L \\\\ K_t/J & -b/J \\end{bmatrix},\\quad
    B = \\begin{bmatrix} 1/L \\\\ 0 \\end{bmatrix},\\quad
    D = \\begin{bmatrix} 0 \\\\ -r/J \\end{bmatrix},\\quad C = I_2

with armature current ``i`` [A], wheel speed ``w`` [rad/s], bus voltage ``U`` [V] and the
longitudinal tire force ``Fx`` [N]. The discrete model holds ``U`` and ``Fx`` constant over a
sample (zero-order hold) and is exact for piecewise-constant inputs:

.. math::

    x[t+1] = A_d x[t] + B_d U[t] + D_d F_x[t], \\quad
    \\exp\\left(\\begin{bmatrix} A & [B\\ D] \\\\ 0 & 0 \\end{bmatrix} T_s\\right)
    = \\begin{bmatrix} A_d & [B_d\\ D_d] \\\\ 0 & I \\end{bmatrix}

The winding resistance ``R`` of the plant drifts with temperature; the eigenvalue helpers take an
optional ``R`` (scalar or array) so a testbench can compute the plant's true eigenvalues per sample.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import NamedTuple

import numpy as np
from scipy.linalg import expm

from .validation import check_sample_time

__all__ = [
    "EDWMParams",
    "ContinuousEDWM",
    "DiscreteEDWM",
    "continuous_matrices",
    "discretize",
    "continuous_eigenvalues",
    "discrete_eigenvalues",
]


@dataclass(frozen=True)
class EDWMParams:
    """Physical parameters of one electric drive wheel (SI units; all > 0 except ``b >= 0``).

    The defaults are those of the plant's Modelica model ``FxBench`` (winding at 20 degC) so the
    nominal model-based estimators match the plant as built; like there they are assumptions for
    the hub motor of a small (about 1200 kg) car, not values from the paper (which prints none).

    Parameters
    ----------
    R : float
        Armature (winding) resistance [Ohm].
    L : float
        Armature inductance [H].
    Ka : float
        Back-EMF constant [V s/rad].
    Kt : float
        Torque constant [N m/A].
    J : float
        Equivalent inertia of wheel plus rotor, J = J1 + J2 [kg m^2].
    b : float
        Equivalent viscous damping of the rotor [N m s/rad].
    r : float
        Effective rolling radius of the wheel [m].
    """

    R: float = 0.25
    L: float = 1.0e-3
    Ka: float = 0.8
    Kt: float = 0.8
    J: float = 1.2
    b: float = 0.05
    r: float = 0.3

    def __post_init__(self) -> None:
        problems = []
        for f in fields(self):
            value = getattr(self, f.name)
            try:
                fvalue = float(value)
            except (TypeError, ValueError):
                problems.append(f"{f.name}={value!r} is not a number")
                continue
            lower_ok = fvalue >= 0.0 if f.name == "b" else fvalue > 0.0
            if not math.isfinite(fvalue) or not lower_ok:
                bound = ">= 0" if f.name == "b" else "> 0"
                problems.append(f"{f.name}={value!r} must be finite and {bound}")
            object.__setattr__(self, f.name, fvalue)
        if problems:
            raise ValueError("invalid EDWMParams: " + "; ".join(problems))

    def with_R(self, R: float) -> EDWMParams:
        """Return a copy with another winding resistance ``R`` [Ohm]."""
        return replace(self, R=R)


class ContinuousEDWM(NamedTuple):
    """Continuous EDWM matrices: A (2, 2), B (2, 1) for U, D (2, 1) for Fx, C (2, 2)."""

    A: np.ndarray
    B: np.ndarray
    D: np.ndarray
    C: np.ndarray


class DiscreteEDWM(NamedTuple):
    """ZOH-discretised EDWM at sample time ``Ts`` [s]: Ad (2, 2), Bd (2, 1), Dd (2, 1), C (2, 2)."""

    Ad: np.ndarray
    Bd: np.ndarray
    Dd: np.ndarray
    C: np.ndarray
    Ts: float


def continuous_matrices(params: EDWMParams) -> ContinuousEDWM:
    """Continuous EDWM matrices ``A, B, D, C`` of the module docstring.

    Parameters
    ----------
    params : EDWMParams
        Physical parameters.

    Returns
    -------
    ContinuousEDWM
        ``A`` [1/s, mixed units], ``B`` [A/(V s); 0], ``D`` [0; rad/(N s^2)], ``C = I``.

    Examples
    --------
    >>> m = continuous_matrices(EDWMParams(R=0.1, L=1e-3, Ka=1.0, Kt=1.0, J=1.0, b=0.0, r=0.5))
    >>> m.A.tolist(), m.D.ravel().tolist()
    ([[-100.0, -1000.0], [1.0, -0.0]], [0.0, -0.5])
    """
    p = _check_params(params)
    A = np.array([[-p.R / p.L, -p.Ka / p.L], [p.Kt / p.J, -p.b / p.J]])
    B = np.array([[1.0 / p.L], [0.0]])
    D = np.array([[0.0], [-p.r / p.J]])
    return ContinuousEDWM(A, B, D, np.eye(2))


def discretize(params: EDWMParams | ContinuousEDWM, Ts: float) -> DiscreteEDWM:
    """Exact zero-order-hold discretisation of the EDWM for inputs ``[U, Fx]``.

    Parameters
    ----------
    params : EDWMParams or ContinuousEDWM
        Physical parameters, or continuous matrices (A, B, D, C).
    Ts : float
        Sample time [s], finite and > 0.

    Returns
    -------
    DiscreteEDWM
        ``Ad = expm(A Ts)``, ``Bd``, ``Dd`` from the block matrix exponential, ``C``, ``Ts``.
    """
    Ts = check_sample_time(Ts)
    cont = continuous_matrices(params) if isinstance(params, EDWMParams) else params
    A, B, D, C = (np.asarray(x, dtype=float) for x in cont)
    n = A.shape[0]
    BD = np.hstack([B.reshape(n, -1), D.reshape(n, -1)])
    k = BD.shape[1]
    big = np.zeros((n + k, n + k))
    big[:n, :n] = A
    big[:n, n:] = BD
    phi = expm(big * Ts)
    Ad = phi[:n, :n]
    Bd = phi[:n, n : n + B.reshape(n, -1).shape[1]]
    Dd = phi[:n, n + B.reshape(n, -1).shape[1] :]
    return DiscreteEDWM(Ad, Bd, Dd, C.copy(), Ts)


def continuous_eigenvalues(params: EDWMParams, R: float | np.ndarray | None = None) -> np.ndarray:
    """Eigenvalues of the continuous A [1/s], optionally for another resistance ``R`` [Ohm].

    Closed form of the 2x2 characteristic polynomial
    ``s^2 + (R/L + b/J) s + (R b + Ka Kt)/(L J)``, vectorised over ``R``.

    Parameters
    ----------
    params : EDWMParams
        Physical parameters (``params.R`` is used when ``R`` is None).
    R : float or array_like, optional
        Winding resistance(s) [Ohm], any shape.

    Returns
    -------
    numpy.ndarray
        Complex array of shape ``R.shape + (2,)`` (``(2,)`` for a scalar), the pair sorted with
        the non-negative imaginary part (or the larger real part) first.
    """
    p = _check_params(params)
    Rv = np.asarray(p.R if R is None else R, dtype=float)
    if not np.all(np.isfinite(Rv)) or np.any(Rv <= 0):
        raise ValueError(f"R must be finite and > 0 [Ohm], got {R!r}")
    trace = -(Rv / p.L + p.b / p.J)
    det = (Rv * p.b + p.Ka * p.Kt) / (p.L * p.J)
    disc = np.sqrt((trace * trace / 4.0 - det).astype(complex))
    s1 = trace / 2.0 + disc
    s2 = trace / 2.0 - disc
    return np.stack([s1, s2], axis=-1)


def discrete_eigenvalues(params: EDWMParams, Ts: float, R: float | np.ndarray | None = None) -> np.ndarray:
    """Eigenvalues of the ZOH-discretised ``Ad = expm(A Ts)``, i.e. ``exp(s Ts)``.

    Parameters
    ----------
    params : EDWMParams
        Physical parameters.
    Ts : float
        Sample time [s].
    R : float or array_like, optional
        Winding resistance(s) [Ohm] (the plant's drifting ``R_<w>`` signal); default ``params.R``.

    Returns
    -------
    numpy.ndarray
        Complex array of shape ``R.shape + (2,)``.
    """
    Ts = check_sample_time(Ts)
    return np.exp(continuous_eigenvalues(params, R) * Ts)


def _check_params(params: object) -> EDWMParams:
    if not isinstance(params, EDWMParams):
        raise TypeError(f"params must be an EDWMParams, got {type(params).__name__}")
    return params
