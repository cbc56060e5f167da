"""Kernels that run a filter's per-sample step over whole arrays (compiled by numba or
interpreted, :mod:`estimators._jit`): the same step kernels of :mod:`estimators._filter_kernels`
called in a loop, so the state and every estimate are bit for bit those of one call per sample.

A filter's run stops at the first sample whose step returned NaN (a NaN/Inf input or a
diverging state: the step changed nothing) and returns its index, for the caller to handle that
sample as the per-sample path does (:func:`estimators.batch.run_samples`). An online
identifier's run (the samples of :mod:`estimators._online_kernels`) stops after the first
sample whose code asks the identifier's Python part for something (an extraction, a restart,
the NaN policy: every code but 0 and 1) and returns its index and code
(:func:`estimators.identifier_feed.feed_identifier`). The electrically adapted PIO's run
(:func:`adapt_run`) stops after the first sample whose step returned NaN or asks for the
estimator's Python part (a rebuilt model to adopt or refuse) and returns its index.
"""

from __future__ import annotations

from ._adapt_kernels import E_CODE, electrical_sample
from ._filter_kernels import kalman_step, pio_step
from ._online_kernels import regression_sample, subspace_sample

__all__ = ["pio_run", "kalman_run", "subspace_run", "regression_run", "adapt_run"]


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


def subspace_run(volt, force, cur, speed, os, lp, fa, ia, start, stop):  # pragma: no cover - compiled
    """:func:`~estimators._online_kernels.subspace_sample` on samples ``start .. stop - 1`` of
    ``volt`` [V], ``force`` [N], ``cur`` [A], ``speed`` [rad/s]; returns ``(k, code)`` of the
    first sample whose code is neither 0 nor 1 (processed), or ``(stop, 0)``."""
    for k in range(start, stop):
        code = subspace_sample(volt[k], force[k], cur[k], speed[k], os, lp, fa, ia)
        if code < 0 or code > 1:
            return k, code
    return stop, 0


def regression_run(volt, force, cur, speed, os, lp, ra, ri, start, stop):  # pragma: no cover - compiled
    """As :func:`subspace_run`, with :func:`~estimators._online_kernels.regression_sample`."""
    for k in range(start, stop):
        code = regression_sample(volt[k], force[k], cur[k], speed[k], os, lp, ra, ri)
        if code < 0 or code > 1:
            return k, code
    return stop, 0


def adapt_run(volt, cur, speed, es, s, out, start):  # pragma: no cover - compiled
    """:func:`~estimators._adapt_kernels.electrical_sample` on samples ``start, start + 1, ...``
    of ``volt`` [V], ``cur`` [A], ``speed`` [rad/s] with the adaptation state ``es`` and the
    observer's state ``s``, each estimate Fx^ [N] (NaN included) into ``out``; returns the index
    of the first sample after which the estimator's Python part is needed (its step returned
    NaN, or ``es[E_CODE]`` is set: a rebuilt model's outcome), or ``len(volt)``."""
    n = volt.shape[0]
    for k in range(start, n):
        fx = electrical_sample(volt[k], cur[k], speed[k], es, s)
        out[k] = fx
        if fx != fx or es[E_CODE] != 0.0:
            return k
    return n


KERNELS = ("pio_run", "kalman_run", "subspace_run", "regression_run", "adapt_run")


def signatures(nt) -> dict:
    """Signatures of the kernels called from Python (compiled eagerly)."""
    f8c, i8c, i8 = nt.float64[::1], nt.int64[::1], nt.int64
    sig = i8(f8c, f8c, f8c, f8c, f8c, i8)
    ident = nt.UniTuple(i8, 2)(f8c, f8c, f8c, f8c, f8c, f8c, f8c, i8c, i8, i8)
    adapt = i8(f8c, f8c, f8c, f8c, f8c, f8c, i8)
    return {"pio_run": sig, "kalman_run": sig, "subspace_run": ident, "regression_run": ident, "adapt_run": adapt}
