"""The loop interface of a per-wheel Fx estimator, and the observers on a fixed model behind it.

Every estimator has the loop interface of ``docs/architecture.md``::

    est.update(U, i, w) -> Fx_hat [N]      # measured voltage [V], current [A], speed [rad/s]
    est.eigenvalues() -> complex ndarray or None   # discrete eigenvalues of the model in use
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from .kalman import FxKalmanFilter
from .observer import PIObserver
from .validation import as_real_scalar

__all__ = ["FxEstimator", "ModelBasedEstimator", "check_sample"]


class FxEstimator(Protocol):
    """What the testbench loop calls, per wheel and method."""

    def update(self, U: float, i: float, w: float) -> float:  # pragma: no cover - protocol
        ...

    def eigenvalues(self) -> np.ndarray | None:  # pragma: no cover - protocol
        ...


def check_sample(U: object, i: object, w: object) -> tuple[float, float, float]:
    """``U`` [V], ``i`` [A], ``w`` [rad/s] of one sample as floats (NaN/Inf pass).

    The slow path of the estimators' ``update``, taken when an argument is not a float.

    Raises
    ------
    ValueError
        An argument is not one real number (an array, a sequence, a bool, a string, None...);
        the message names it.
    """
    return as_real_scalar(U, "U", " [V]"), as_real_scalar(i, "i", " [A]"), as_real_scalar(w, "w", " [rad/s]")


class ModelBasedEstimator:
    """An observer (PI, improved PIO or Kalman) on a fixed model.

    Parameters
    ----------
    core : PIObserver or FxKalmanFilter
        The filter; its ``update(u, y)`` returns Fx^.
    method : str
        Method id (for messages and reports).
    """

    def __init__(self, core: PIObserver | FxKalmanFilter, method: str) -> None:
        self.core = core
        self.method = method
        self._step = core._update2

    def update(self, U: float, i: float, w: float) -> float:
        """One sample: voltage ``U`` [V], current ``i`` [A], wheel speed ``w`` [rad/s] -> Fx^ [N].

        Raises ``ValueError`` when an argument is not one real number (see
        :func:`check_sample`), ``DivergenceError`` when the filter's state overflows.
        """
        if not (isinstance(U, float) and isinstance(i, float) and isinstance(w, float)):
            U, i, w = check_sample(U, i, w)
        return self._step(U, i, w)

    def eigenvalues(self) -> np.ndarray:
        """Discrete eigenvalues of the model in use."""
        return self.core.eigenvalues()
