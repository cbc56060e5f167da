"""Small dense linear algebra of the kernels, written once (compiled by numba or interpreted,
:mod:`estimators._jit`): a symmetric eigen-decomposition by cyclic Jacobi rotations and a
Cholesky solve, both for the few-by-few matrices of the model extractions.
"""

from __future__ import annotations

import math

import numpy as np

__all__: list[str] = []


def _jacobi_eigh(T):  # pragma: no cover - compiled
    """Eigen-decomposition of a small symmetric matrix by cyclic Jacobi rotations.

    Returns ``(w, V)`` with ascending eigenvalues ``w`` and orthonormal eigenvectors ``V``
    (columns), like ``numpy.linalg.eigh`` (``T`` is left unchanged).
    """
    k = T.shape[0]
    Awk = T.copy()
    V = np.eye(k)
    for _ in range(60):
        off = 0.0
        dia = 0.0
        for p in range(k):
            dia += Awk[p, p] * Awk[p, p]
            for q in range(p + 1, k):
                off += Awk[p, q] * Awk[p, q]
        if off <= 1e-36 * dia or off == 0.0:
            break
        for p in range(k - 1):
            for q in range(p + 1, k):
                if Awk[p, q] != 0.0:
                    _jacobi_rotate(Awk, V, p, q)
    w = np.empty(k)
    for p in range(k):
        w[p] = Awk[p, p]
    # ascending order (insertion sort of the few eigenpairs)
    for p in range(1, k):
        q = p
        while q > 0 and w[q - 1] > w[q]:
            x = w[q - 1]
            w[q - 1] = w[q]
            w[q] = x
            for r in range(k):
                x = V[r, q - 1]
                V[r, q - 1] = V[r, q]
                V[r, q] = x
            q -= 1
    return w, V


def _jacobi_rotate(Awk, V, p, q):  # pragma: no cover - compiled
    """One Jacobi rotation zeroing ``Awk[p, q]`` (in place on ``Awk`` and ``V``)."""
    k = Awk.shape[0]
    apq = Awk[p, q]
    tau = (Awk[q, q] - Awk[p, p]) / (2.0 * apq)
    if tau >= 0.0:
        t = 1.0 / (tau + math.sqrt(1.0 + tau * tau))
    else:
        t = -1.0 / (-tau + math.sqrt(1.0 + tau * tau))
    c = 1.0 / math.sqrt(1.0 + t * t)
    s = t * c
    for r in range(k):
        x = Awk[r, p]
        z = Awk[r, q]
        Awk[r, p] = c * x - s * z
        Awk[r, q] = s * x + c * z
    for r in range(k):
        x = Awk[p, r]
        z = Awk[q, r]
        Awk[p, r] = c * x - s * z
        Awk[q, r] = s * x + c * z
    Awk[p, q] = 0.0
    Awk[q, p] = 0.0
    for r in range(k):
        x = V[r, p]
        z = V[r, q]
        V[r, p] = c * x - s * z
        V[r, q] = s * x + c * z


def _chol_solve(Nm, R):  # pragma: no cover - compiled
    """Solve ``Nm X = R`` for a small symmetric positive definite ``Nm`` (on copies).

    Returns ``(ok, X, pivot)``; ``ok`` is False when a pivot is not positive (singular ``Nm``);
    ``pivot`` is the smallest squared Cholesky pivot (0 on failure).
    """
    p = Nm.shape[0]
    q = R.shape[1]
    L = np.zeros((p, p))
    scale = 0.0
    for a in range(p):
        scale = max(scale, abs(Nm[a, a]))
    pmin = math.inf
    for a in range(p):
        s = Nm[a, a]
        for c in range(a):
            s -= L[a, c] * L[a, c]
        if not s > 1e-14 * scale:
            return False, R, 0.0
        pmin = min(pmin, s)
        L[a, a] = math.sqrt(s)
        for b in range(a + 1, p):
            t = Nm[b, a]
            for c in range(a):
                t -= L[b, c] * L[a, c]
            L[b, a] = t / L[a, a]
    X = R.copy()
    for j in range(q):
        for a in range(p):
            t = X[a, j]
            for c in range(a):
                t -= L[a, c] * X[c, j]
            X[a, j] = t / L[a, a]
        for a in range(p - 1, -1, -1):
            t = X[a, j]
            for c in range(a + 1, p):
                t -= L[c, a] * X[c, j]
            X[a, j] = t / L[a, a]
    return True, X, pmin


KERNELS = ("_jacobi_eigh", "_jacobi_rotate", "_chol_solve")


def signatures(nt) -> dict:
    """Signatures of the kernels called from Python: none (they run inside the others)."""
    return {}
