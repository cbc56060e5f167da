"""Kernels that run a filter's per-sample step over whole arrays (compiled by numba or
interpreted, :mod:`estimators._jit`): the same step kernels of :mod:`estimators._filter_kernels`
called in a loop, so the state and every estimate are bit for bit those of one call per sample.

A run stops at the first sample whose step returned NaN (a NaN/Inf input or a diverging state:
the step changed nothing) and returns its index, for the caller to handle that sample as the
per-sample path does (:func:`estimators.batch.run_samples`).
"""

from __future__ import annotations

from ._filter_kernels import kalman_step, pio_step

__all__ = ["pio_run", "kalman_run"]


def pio_run(volt, cur, speed, s, out, start):  # pragma: no cover - compiled
    """:func:`~estimators._filter_kernels.pio_step` on samples ``start, start + 1, ...`` of
    ``volt`` [V], ``cur`` [A], ``speed`` [rad/s] with state ``s``, each estimate Fx^ [N] into ``out``;
    returns the index of the first sample the step left to the caller (NaN), or ``len(volt)``."""
    n = volt.shape[0]
    for k in range(start, n):
        fx = pio_step(volt[k], cur[k], speed[k], s)
        if fx != fx:
            return k
        out[k] = fx
    return n


def kalman_run(volt, cur, speed, s, out, start):  # pragma: no cover - compiled
    """As :func:`pio_run`, with :func:`~estimators._filter_kernels.kalman_step`."""
    n = volt.shape[0]
    for k in range(start, n):
        fx = kalman_step(volt[k], cur[k], speed[k], s)
        if fx != fx:
            return k
        out[k] = fx
    return n


KERNELS = ("pio_run", "kalman_run")


def signatures(nt) -> dict:
    """Signatures of the kernels called from Python (compiled eagerly)."""
    f8c = nt.float64[::1]
    sig = nt.int64(f8c, f8c, f8c, f8c, f8c, nt.int64)
    return {"pio_run": sig, "kalman_run": sig}
