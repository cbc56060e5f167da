"""Argument validation shared by the estimators (clear ``ValueError`` messages).

Every message names the argument, what it got and what is valid. The per-sample entries
(``update`` of the observers, the Kalman filter and the pipeline's estimators) test
``isinstance(x, float)`` first, which Python floats and NumPy ``float64`` pass in tens of
nanoseconds, and call :func:`as_real_scalar` / :func:`as_real_vector` only for other types.
"""

from __future__ import annotations

import math
import numbers
import os

import numpy as np

from .errors import DivergenceError

__all__ = [
    "as_real_scalar",
    "as_real_vector",
    "check_memory",
    "divergence_error",
    "format_bytes",
    "machine_memory",
    "check_io_arrays",
    "check_orders",
    "check_beta",
    "check_positive_int",
    "check_sample_time",
    "check_nonfinite_policy",
    "check_real",
    "to_float",
]


def _describe(value: object) -> str:
    """A rejected value as a message shows it: shape for arrays, length for sequences."""
    if isinstance(value, np.ndarray):
        return f"an array of shape {value.shape} (dtype {value.dtype})"
    if isinstance(value, (list, tuple)):
        return f"a {type(value).__name__} of length {len(value)}"
    text = repr(value)
    if len(text) > 60:
        text = text[:57] + "..."
    return f"{text} ({type(value).__name__})"


def as_real_scalar(value: object, name: str, unit: str = "") -> float:
    """``value`` as a float: one real number (NaN and Inf pass: the caller's policy decides).

    Python and NumPy real numbers and 0-d arrays are accepted. Arrays with dimensions (even of
    size 1), sequences, bools, complex numbers, strings and None raise a ``ValueError`` naming
    ``name`` (``unit``, e.g. ``" [V]"``, is quoted in the message).
    """
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
    if isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_)):
        return float(value)
    if isinstance(value, (np.ndarray, list, tuple)):
        raise ValueError(f"{name} must be a single real number{unit} (one sample per call), got {_describe(value)}")
    raise ValueError(f"{name} must be a real number{unit}, got {_describe(value)}")


def as_real_vector(value: object, name: str, length: int, unit: str = "") -> np.ndarray:
    """``value`` as a new float array of shape ``(length,)`` (NaN and Inf pass).

    A sequence or array of ``length`` real numbers is accepted (a row or column of that size
    too, and a scalar when ``length`` is 1); anything else, including bools, complex numbers
    and strings, raises a ``ValueError`` naming ``name``.
    """
    try:
        a = np.asarray(value)
    except (TypeError, ValueError):  # ragged nesting
        a = None
    if a is None or a.dtype.kind not in "iuf":
        if a is not None and a.dtype == object and a.ndim == 1:
            for k, v in enumerate(a.tolist()):
                as_real_scalar(v, f"{name}[{k}]", unit)
            a = a.astype(float)
        else:
            raise ValueError(f"{name} must be {length} real number(s){unit}, got {_describe(value)}")
    if a.shape != (length,):
        if a.size != length or (a.ndim > 0 and sorted(a.shape)[:-1] != [1] * (a.ndim - 1)):
            raise ValueError(f"{name} must have shape ({length},){unit}, got {_describe(value)}")
        a = a.reshape(length)
    return np.array(a, dtype=float)


def divergence_error(what: str, sample: int, inputs: str) -> DivergenceError:
    """The :class:`DivergenceError` of an estimator whose state overflowed float64.

    ``what`` names the estimator, ``sample`` the sample index, ``inputs`` the sample's values.
    """
    return DivergenceError(
        f"{what} diverged at sample {sample}: its state overflowed float64 (Inf/NaN) although "
        f"the inputs were finite ({inputs}); inputs this large, or a model this unstable, are "
        "outside what it can represent (check units: V, A, rad/s, N). The state before this "
        "sample is kept"
    )


def machine_memory() -> int | None:
    """Physical memory of this machine [bytes], or None where the OS does not report it."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, ValueError, OSError):
        return None


_MEMORY = machine_memory()


def format_bytes(nbytes: float) -> str:
    """``nbytes`` in binary units, e.g. ``"2.9 TiB"``."""
    value = float(nbytes)
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"):
        if value < 1024.0 or unit == "EiB":
            return f"{value:.0f} {unit}" if unit == "B" else f"{value:.1f} {unit}"
        value /= 1024.0
    raise AssertionError("unreachable")


def check_memory(nbytes: int, args: str, what: str) -> None:
    """Refuse an allocation of ``nbytes`` that this machine's memory cannot hold.

    Parameters
    ----------
    nbytes : int
        Bytes the arrays set by ``args`` would take.
    args : str
        The arguments that set the size, as the caller was given them (``"window=10**9"``).
    what : str
        What the memory is for (``"the identifier's column window"``).

    Raises
    ------
    ValueError
        ``nbytes`` exceeds the physical memory (not checked where the OS does not report it).
    """
    if _MEMORY is not None and nbytes > _MEMORY:
        raise ValueError(
            f"{args} would need {format_bytes(nbytes)} of memory for {what}, more than this "
            f"machine has ({format_bytes(_MEMORY)}); choose a smaller value"
        )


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
            f"u and y must have the same number of samples, got {arrays[0].shape[0]} and {arrays[1].shape[0]}"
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
