"""Argument validation shared by the estimators (clear ``ValueError`` messages)."""

from __future__ import annotations

import math
import numbers

import numpy as np

__all__ = [
    "check_io_arrays",
    "check_orders",
    "check_beta",
    "check_positive_int",
    "check_sample_time",
    "check_nonfinite_policy",
    "check_real",
    "to_float",
]


def check_positive_int(value: object, name: str, minimum: int = 1) -> int:
    """Validate an integer ``>= minimum``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def check_io_arrays(u: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Validate ``u`` (N, m) and ``y`` (N, l): 2-D (1-D = one channel), equal N, finite."""
    arrays = []
    for name, x in (("u", u), ("y", y)):
        a = np.asarray(x, dtype=float)
        if a.ndim == 1:
            a = a[:, None]
        if a.ndim != 2:
            raise ValueError(f"{name} must have shape (N, channels), got shape {a.shape}")
        bad = ~np.isfinite(a)
        if bad.any():
            row = int(np.argwhere(bad)[0][0])
            raise ValueError(
                f"{name} contains NaN/Inf ({int(bad.sum())} values, first at sample {row}); "
                "remove or interpolate them before identification"
            )
        arrays.append(a)
    if arrays[0].shape[0] != arrays[1].shape[0]:
        raise ValueError(
            f"u and y must have the same number of samples, got {arrays[0].shape[0]} and "
            f"{arrays[1].shape[0]}"
        )
    return arrays[0], arrays[1]


def check_orders(n: int, block_rows: int, l: int) -> None:  # noqa: E741
    """Validate the order ``n`` and ``block_rows`` against the number of outputs ``l``."""
    if not isinstance(block_rows, numbers.Integral) or block_rows < 2:
        raise ValueError(f"block_rows must be an integer >= 2, got {block_rows!r}")
    if not isinstance(n, numbers.Integral) or n < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}")
    if n > l * (block_rows - 1):
        raise ValueError(
            f"n={n} is too large for l={l} outputs and block_rows={block_rows}: need "
            f"n <= l*(block_rows-1) = {l * (block_rows - 1)} (n > l*block_rows is never "
            "identifiable); increase block_rows"
        )


def to_float(value: object) -> float | None:
    """``float(value)``, or None when ``value`` is not a real number (a bool counts as none)."""
    if isinstance(value, bool):
        return None
    try:
        return float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return None


def check_beta(beta: float, name: str = "beta") -> float:
    """Validate a forgetting factor in (0, 1]."""
    b = to_float(beta)
    if b is None:
        raise ValueError(f"{name} must be a number in (0, 1], got {beta!r}")
    if not (0.0 < b <= 1.0):
        raise ValueError(f"{name} must be in (0, 1], got {beta!r}")
    return b


def check_sample_time(Ts: object, name: str = "Ts") -> float:
    """Validate a sample time [s]: a finite number > 0."""
    value = to_float(Ts)
    if value is None:
        raise ValueError(f"{name} must be a sample time in seconds, got {Ts!r}")
    if not math.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be finite and > 0 [s], got {Ts!r}")
    return value


def check_nonfinite_policy(policy: object) -> str:
    """Validate the policy for NaN/Inf samples: ``"raise"`` or ``"skip"``."""
    if policy not in ("raise", "skip"):
        raise ValueError(f"nonfinite must be 'raise' or 'skip', got {policy!r}")
    return policy


def check_real(value: object, name: str, unit: str = "") -> float:
    """Validate a finite real number (``unit``, e.g. ``" [N]"``, is quoted in the message)."""
    v = to_float(value)
    if v is None or not math.isfinite(v):
        raise ValueError(f"{name} must be a finite number{unit}, got {value!r}")
    return v
