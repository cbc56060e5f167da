"""Discrete state-space models as returned by the identifiers.

.. math::

    x[t+1] = A x[t] + B u[t], \\qquad y[t] = C x[t] + D u[t]

An identified model is unique only up to a similarity transform ``x -> T x``; compare
eigenvalues of ``A`` or Markov parameters ``D, CB, CAB, ...``, never raw matrices.

Example
-------
>>> import numpy as np
>>> model = StateSpaceModel(np.array([[0.5]]), [[1.0]], [[2.0]], [[0.0]])
>>> model.markov_parameters(3)[:, 0, 0].tolist()  # D, CB, CAB
[0.0, 2.0, 1.0]
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ._jit import kernels
from .errors import ModelExtractionError

__all__ = ["StateSpaceModel"]


@dataclass(frozen=True)
class StateSpaceModel:
    """A discrete linear time-invariant model ``(A, B, C, D)``.

    Attributes
    ----------
    A : numpy.ndarray
        State matrix, shape (n, n).
    B : numpy.ndarray
        Input matrix, shape (n, m).
    C : numpy.ndarray
        Output matrix, shape (l, n).
    D : numpy.ndarray
        Feedthrough, shape (l, m).
    dt : float or None
        Sample time [s] if known.
    singular_values : numpy.ndarray or None
        Singular values of the data compression matrix the model came from (diagnostic: a clear
        gap after the n-th one indicates the order).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float | None = None
    singular_values: np.ndarray | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        A = np.atleast_2d(np.asarray(self.A, dtype=float))
        n = A.shape[0]
        B = np.asarray(self.B, dtype=float).reshape(n, -1)
        C = np.asarray(self.C, dtype=float).reshape(-1, n)
        D = np.asarray(self.D, dtype=float).reshape(C.shape[0], B.shape[1])
        if A.shape != (n, n):
            raise ValueError(f"A must be square, got shape {A.shape}")
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "B", B)
        object.__setattr__(self, "C", C)
        object.__setattr__(self, "D", D)

    @classmethod
    def _trusted(cls, A, B, C, D, dt=None, singular_values=None) -> StateSpaceModel:
        """Build without conversions from float arrays of consistent shapes (internal, hot path)."""
        obj = object.__new__(cls)
        for name, value in (("A", A), ("B", B), ("C", C), ("D", D), ("dt", dt), ("singular_values", singular_values)):
            object.__setattr__(obj, name, value)
        return obj

    @property
    def n(self) -> int:
        """State dimension."""
        return self.A.shape[0]

    @property
    def m(self) -> int:
        """Number of inputs."""
        return self.B.shape[1]

    @property
    def l(self) -> int:  # noqa: E743 - the usual name in subspace identification
        """Number of outputs."""
        return self.C.shape[0]

    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of ``A`` (discrete poles), complex array of shape (n,), sorted by
        descending imaginary part, then by descending real part."""
        A = self.A
        # the EDWM's order: the closed form the mode-3 kernels use (a fraction of eigvals' cost,
        # which identification pays at every new model); a sum that is not finite (NaN, inf or
        # an overflow) leaves it to LAPACK and its errors
        if A.shape == (2, 2) and math.isfinite(sum(A.ravel().tolist())):
            l1, l2, _ = kernels().eig2(A)
            if (l2.imag, l2.real) > (l1.imag, l1.real):
                l1, l2 = l2, l1
            return np.array([l1, l2])
        ev = np.linalg.eigvals(A).astype(complex)
        order = np.lexsort((-ev.real, -ev.imag))
        return ev[order]

    def markov_parameters(self, count: int) -> np.ndarray:
        """The first ``count`` Markov parameters ``D, CB, CAB, ..., C A^(count-2) B``.

        Returns
        -------
        numpy.ndarray
            Shape (count, l, m). They are invariant under similarity transforms.
        """
        out = np.empty((count, self.l, self.m))
        if count == 0:
            return out
        out[0] = self.D
        AkB = self.B.copy()
        for k in range(1, count):
            out[k] = self.C @ AkB
            AkB = self.A @ AkB
        return out

    def to_physical(self, max_condition: float = 1e8) -> StateSpaceModel:
        """Change coordinates with ``T = C`` so that the new ``C`` is the identity.

        With as many outputs as states (``n == l``; the EDWM measures both states ``i`` and
        ``w``) the similarity transform ``x_phys = C x`` gives
        ``A_p = C A C^-1``, ``B_p = C B``, ``C_p = I``, ``D_p = D``.

        Raises
        ------
        ModelExtractionError
            If ``n != l`` or ``C`` is singular or worse conditioned than ``max_condition``.
        """
        if self.n != self.l:
            raise ModelExtractionError(f"physical coordinates need n == l, got n={self.n}, l={self.l}")
        cond = np.linalg.cond(self.C)
        if not np.isfinite(cond) or cond > max_condition:
            raise ModelExtractionError(
                f"C is singular or ill-conditioned (cond={cond:.3g} > {max_condition:.3g}); "
                "cannot convert to physical coordinates"
            )
        T = self.C
        Tinv = np.linalg.inv(T)
        return StateSpaceModel(
            T @ self.A @ Tinv,
            T @ self.B,
            np.eye(self.n),
            self.D.copy(),
            self.dt,
            self.singular_values,
        )

    def simulate(self, u: np.ndarray, x0: np.ndarray | None = None) -> np.ndarray:
        """Simulate the outputs for inputs ``u`` of shape (N, m); returns ``y`` of shape (N, l)."""
        u = np.asarray(u, dtype=float).reshape(-1, self.m)
        x = np.zeros(self.n) if x0 is None else np.asarray(x0, dtype=float).reshape(self.n)
        y = np.empty((u.shape[0], self.l))
        for t in range(u.shape[0]):
            y[t] = self.C @ x + self.D @ u[t]
            x = self.A @ x + self.B @ u[t]
        return y


class LazyModel:
    """Descriptor of an identifier's current model (``obj._model``): a :class:`StateSpaceModel`
    or None, or built on first access from the arrays a kernel left (:meth:`pending`), so that a
    model a kernel extracts costs no Python object until it is asked for."""

    def __get__(self, obj, objtype=None):
        if obj is None:
            return self
        d = obj.__dict__
        pend = d.get("_pending_model")
        if pend is not None:
            src, off, n, m, dt = pend
            A = src[off : off + n * n].reshape(n, n).copy()
            B = src[off + n * n : off + n * n + n * m].reshape(n, m).copy()
            d["_model_obj"] = StateSpaceModel._trusted(A, B, np.eye(n), np.zeros((n, m)), dt)
            d["_pending_model"] = None
        return d.get("_model_obj")

    def __set__(self, obj, value) -> None:
        obj.__dict__["_pending_model"] = None
        obj.__dict__["_model_obj"] = value

    @staticmethod
    def pending(obj, src: np.ndarray, off: int, n: int, m: int, dt: float | None) -> None:
        """The model is ``A = src[off:][:n*n]`` (n, n), ``B`` the next ``n*m`` values (n, m),
        row-major, ``C = I``, ``D = 0``, read (copied) on first access."""
        obj.__dict__["_pending_model"] = (src, off, n, m, dt)
