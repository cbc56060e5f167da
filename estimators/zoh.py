"""The zero-order hold taken back: a discrete model's continuous equivalent and ZOH integral.

Both come from the eigen-decomposition of ``Ad = expm(A Ts)``: ``A = V diag(log(lambda) / Ts)
V^-1`` and ``Gamma = int_0^Ts expm(A t) dt = V diag(Ts (lambda - 1) / log(lambda)) V^-1``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["zoh_integral", "continuous_equivalent", "no_log_message"]


def _eig_log(Ad: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(lambda, V, V^-1, log lambda)`` of ``Ad`` (ValueError: no real log, nearly defective)."""
    lam, V = np.linalg.eig(Ad)
    bad = (np.abs(lam.imag) <= 1e-12 * np.abs(lam)) & (lam.real <= 0)
    if np.any(bad):
        raise ValueError(no_log_message(lam[bad]))
    Vinv = np.linalg.inv(V)
    # Frobenius condition number (>= the 2-norm one): cheap for the small matrices here
    if not np.linalg.norm(V) * np.linalg.norm(Vinv) <= 1e8:
        raise ValueError("Ad is (nearly) defective")
    return lam, V, Vinv, np.log(lam.astype(complex))


def no_log_message(lam: np.ndarray) -> str:
    return (
        f"Ad has eigenvalue(s) {np.array2string(lam, precision=4)} on the non-positive "
        "real axis (no real matrix logarithm)"
    )


def _real(M: np.ndarray) -> np.ndarray:
    # V diag(f(lambda)) V^-1 of a real matrix is real; its imaginary part is rounding
    return M.real if np.iscomplexobj(M) else M


def zoh_integral(Ad: np.ndarray, Ts: float) -> np.ndarray:
    """``Gamma = int_0^Ts expm(A t) dt = A^-1 (Ad - I)`` for ``Ad = expm(A Ts)``.

    Computed from the eigenvalues ``lambda`` of ``Ad``: ``Gamma = V diag(Ts (lambda - 1) /
    log(lambda)) V^-1`` (``Ts`` for ``lambda = 1``).

    Raises
    ------
    ValueError
        If ``Ad`` has an eigenvalue on the closed negative real axis (no real logarithm: such a
        discrete model is not the ZOH discretisation of any real continuous-time model) or is
        not diagonalisable.
    """
    lam, V, Vinv, loglam = _eig_log(Ad)
    return _real((V * _gamma_factor(lam, loglam, Ts)) @ Vinv)


def _gamma_factor(lam: np.ndarray, loglam: np.ndarray, Ts: float) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(np.abs(loglam) > 1e-12, Ts * (lam - 1.0) / loglam, Ts)


def continuous_equivalent(Ad: np.ndarray, Bd: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """``(A, B)`` of the continuous model whose zero-order-hold discretisation is ``(Ad, Bd)``.

    ``A = V diag(log(lambda) / Ts) V^-1`` from the eigenvalues ``lambda`` of ``Ad`` and
    ``B = Gamma^-1 Bd`` (:func:`zoh_integral`).

    Raises
    ------
    ValueError
        As :func:`zoh_integral` (no real logarithm, nearly defective ``Ad``).
    """
    lam, V, Vinv, loglam = _eig_log(Ad)
    Ac = _real((V * (loglam / Ts)) @ Vinv)
    Bc = _real((V / _gamma_factor(lam, loglam, Ts)) @ (Vinv @ Bd))
    return Ac, Bc
