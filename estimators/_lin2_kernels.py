"""2x2 linear algebra of the online model update (:mod:`estimators._adapt_kernels`), in
closed form, written once (compiled by numba or interpreted, :mod:`estimators._jit`).

:func:`eig2`
    Eigenvalues of a real 2x2 ``A`` and the condition number of its eigenvectors.
:func:`continuous2`
    The continuous-time equivalent ``Ac = log(A) / Ts``, ``Bc = Gamma^-1 Bd`` of a discrete
    2x2 model, by the matrix functions of a 2x2 matrix (Sylvester's formula for two
    eigenvalues): ``f(A) = f(l1) I + f[l1, l2] (A - l1 I)``, ``f[l1, l2]`` the divided
    difference ``(f(l1) - f(l2)) / (l1 - l2)``.
:func:`zoh2`
    The exact zero-order hold ``[[Ad, Bd], [0, I]] = expm([[Ac, Bc], [0, 0]] Ts)`` by scaling and
    squaring of the Taylor series.
"""

from __future__ import annotations

import cmath
import math

import numpy as np

__all__ = ["eig2", "continuous2", "zoh2"]

# statuses of continuous2 (the same numbers as the candidate statuses of _adapt_kernels)
ACCEPTED = 0
NO_LOG = 2  # an eigenvalue on the non-positive real axis (no real logarithm)
DEFECTIVE = 3  # (nearly) defective A: no continuous-time equivalent

# the near-defect limit of estimators.pipeline (Frobenius condition of the eigenvectors)
COND_LIMIT = 1e8


def eig2(A):  # pragma: no cover - compiled
    """Eigenvalues ``(l1, l2)`` (complex) of a real 2x2 ``A`` and the Frobenius condition
    number of its matrix of unit eigenvectors (``2 / |det V|``; inf when defective)."""
    a, b, c, d = A[0, 0], A[0, 1], A[1, 0], A[1, 1]
    m = 0.5 * (a + d)
    h = 0.5 * (a - d)
    disc = h * h + b * c
    if disc >= 0.0:
        r = math.sqrt(disc)
        big = m + r if m >= 0.0 else m - r
        det = a * d - b * c
        l1 = complex(big, 0.0)
        l2 = complex(det / big if big != 0.0 else m - (big - m), 0.0)
    else:
        r = math.sqrt(-disc)
        l1 = complex(m, r)
        l2 = complex(m, -r)
    if b == 0.0 and c == 0.0:
        return l1, l2, 2.0
    if abs(b) >= abs(c):
        n1 = b * b + abs(l1 - a) ** 2
        n2 = b * b + abs(l2 - a) ** 2
        dv = abs(b) * abs(l2 - l1)
    else:
        n1 = c * c + abs(l1 - d) ** 2
        n2 = c * c + abs(l2 - d) ** 2
        dv = abs(c) * abs(l1 - l2)
    if dv == 0.0:
        return l1, l2, math.inf
    return l1, l2, 2.0 * math.sqrt(n1) * math.sqrt(n2) / dv


def _matfun(A, f1, dd, l1, out):  # pragma: no cover - compiled
    """``out = Re(f1 I + dd (A - l1 I))``: ``f(A)`` from ``f(l1)`` and the divided difference
    ``f[l1, l2]`` (exact for 2x2)."""
    for r in range(2):
        for k in range(2):
            if r == k:
                v = dd * (A[r, k] - l1) + f1
            else:
                v = dd * A[r, k]
            out[r, k] = v.real


def _gamma_factor(lam, loglam, Ts):  # pragma: no cover - compiled
    """``Ts (lambda - 1) / log(lambda)`` (``Ts`` for ``log(lambda) ~ 0``)."""
    if abs(loglam) > 1e-12:
        return Ts * (lam - 1.0) / loglam
    return complex(Ts, 0.0)


def continuous2(A, Bd, Ts, Ac, Bc):  # pragma: no cover - compiled
    """``Ac = log(A) / Ts`` and ``Bc = Gamma^-1 Bd`` (``Gamma`` the ZOH integral) of a 2x2
    discrete model (``Bd`` (2,)); status ACCEPTED, NO_LOG or DEFECTIVE."""
    l1, l2, cond = eig2(A)
    for lam in (l1, l2):
        if abs(lam.imag) <= 1e-12 * abs(lam) and lam.real <= 0.0:
            return NO_LOG
    if not cond <= COND_LIMIT:
        return DEFECTIVE
    g1, g2 = cmath.log(l1), cmath.log(l2)
    r1 = 1.0 / _gamma_factor(l1, g1, Ts)
    r2 = 1.0 / _gamma_factor(l2, g2, Ts)
    if l1 != l2:
        dlog = (g1 - g2) / (l1 - l2)
        dr = (r1 - r2) / (l1 - l2)
    else:  # A = l1 I (a repeated eigenvalue of a non-defective 2x2): A - l1 I = 0
        dlog = complex(0.0, 0.0)
        dr = complex(0.0, 0.0)
    _matfun(A, g1 / Ts, dlog / Ts, l1, Ac)
    R = np.empty((2, 2))
    _matfun(A, r1, dr, l1, R)
    for r in range(2):
        Bc[r] = R[r, 0] * Bd[0] + R[r, 1] * Bd[1]
    return ACCEPTED


def zoh2(Ac, Bc, Ts, Ad, Bd):  # pragma: no cover - compiled
    """Exact zero-order hold of ``(Ac (2, 2), Bc (2, k))``: the top blocks of
    ``expm([[Ac, Bc], [0, 0]] Ts)`` by scaling and squaring of its Taylor series (to order 19
    after scaling the 1-norm to <= 1/2)."""
    k = Bc.shape[1]
    norm = 0.0
    for c in range(2 + k):
        col = 0.0
        for r in range(2):
            col += abs(Ac[r, c] if c < 2 else Bc[r, c - 2])
        norm = max(norm, col * Ts)
    sq = 0
    scale = Ts
    while norm > 0.5 and sq < 1000:
        norm *= 0.5
        scale *= 0.5
        sq += 1
    x00, x01, x10, x11 = Ac[0, 0] * scale, Ac[0, 1] * scale, Ac[1, 0] * scale, Ac[1, 1] * scale
    t00, t01, t10, t11 = 1.0, 0.0, 0.0, 1.0  # X^j / j!
    e00, e01, e10, e11 = 1.0, 0.0, 0.0, 1.0  # sum of X^j / j!
    p00, p01, p10, p11 = 1.0, 0.0, 0.0, 1.0  # sum of X^j / (j + 1)!
    for j in range(1, 20):
        t00, t01, t10, t11 = (
            (t00 * x00 + t01 * x10) / j,
            (t00 * x01 + t01 * x11) / j,
            (t10 * x00 + t11 * x10) / j,
            (t10 * x01 + t11 * x11) / j,
        )
        e00, e01, e10, e11 = e00 + t00, e01 + t01, e10 + t10, e11 + t11
        f = 1.0 / (j + 1)
        p00, p01, p10, p11 = p00 + t00 * f, p01 + t01 * f, p10 + t10 * f, p11 + t11 * f
    for c in range(k):
        b0 = Bc[0, c] * scale
        b1 = Bc[1, c] * scale
        Bd[0, c] = p00 * b0 + p01 * b1
        Bd[1, c] = p10 * b0 + p11 * b1
    for _ in range(sq):  # [[E, F], [0, I]]^2 = [[E E, E F + F], [0, I]]
        for c in range(k):
            f0, f1 = Bd[0, c], Bd[1, c]
            Bd[0, c] = e00 * f0 + e01 * f1 + f0
            Bd[1, c] = e10 * f0 + e11 * f1 + f1
        e00, e01, e10, e11 = (
            e00 * e00 + e01 * e10,
            e00 * e01 + e01 * e11,
            e10 * e00 + e11 * e10,
            e10 * e01 + e11 * e11,
        )
    Ad[0, 0] = e00
    Ad[0, 1] = e01
    Ad[1, 0] = e10
    Ad[1, 1] = e11


KERNELS = ("eig2", "_matfun", "_gamma_factor", "continuous2", "zoh2")


def signatures(nt) -> dict:
    """Signatures of the kernels called from Python: none eagerly (compiled on first call)."""
    return {}
