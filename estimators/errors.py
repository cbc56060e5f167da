"""Exception classes of :mod:`estimators`, one per kind of failure (all subclass builtins)."""

from __future__ import annotations

__all__ = [
    "InsufficientExcitationError",
    "NotReadyError",
    "ModelExtractionError",
    "ObserverDesignError",
    "DivergenceError",
]


class InsufficientExcitationError(ValueError):
    """The input Hankel data ``U U^T`` is singular (or too ill-conditioned) to identify from."""


class NotReadyError(RuntimeError):
    """An online estimator was asked for a result before it has seen enough data."""


class ModelExtractionError(RuntimeError):
    """A state-space model could not be extracted from the data compression matrix."""


class ObserverDesignError(ValueError):
    """Observer gains could not be designed (unobservable pair, bad poles, unstable errors)."""


class DivergenceError(FloatingPointError):
    """An estimator's state overflowed float64 (became Inf/NaN) although its inputs were finite."""
