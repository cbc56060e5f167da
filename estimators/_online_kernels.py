"""Kernels of the pipeline's online identifier (:class:`estimators.pipeline.OnlineIdentifier`):
one sample ``(U, Fx, i, w)`` through the common low-pass, the fixed signal scales and the
identifier's own kernel, in one call (compiled by numba or interpreted, :mod:`estimators._jit`).

State ``os`` (float64, the ``O_*`` indices): inverse scales ``1/s_U, 1/s_Fx, 1/s_i, 1/s_w``,
whether the low-pass filters, whether its next sample sets its steady state, then scratch (the
sample, and the scaled ``u = [U, Fx]``, ``y = [i, w]`` the identifier got). The low-pass keeps its
own array (:class:`estimators.prefilter.CommonLowPass`), the identifier its own
(:mod:`estimators._kernels`, :mod:`estimators._regression_kernels`).
"""

from __future__ import annotations

from ._filter_kernels import lowpass_steady, lowpass_step
from ._rec_update import step
from ._regression_kernels import reg_step

__all__ = ["subspace_sample", "regression_sample"]

O_INV_SU = 0  # 1/s_U, 1/s_Fx
O_INV_SY = 2  # 1/s_i, 1/s_w
O_FILTER = 4  # the low-pass filters the samples (1) or not (0)
O_FROM_NEXT = 5  # the next sample sets the low-pass's steady state (data start in operation)
O_U = 6  # scaled (filtered) u = [U, Fx] the identifier got
O_Y = 8  # scaled (filtered) y = [i, w]
O_X = 10  # the sample (U, Fx, i, w), filtered in place
N_OS = 14


def _identifier_input(U, Fx, i, w, os, lp):  # pragma: no cover - compiled
    """``u = [U, Fx] / s_u``, ``y = [i, w] / s_y`` after the low-pass (views into ``os``)."""
    x = os[O_X : O_X + 4]
    x[0] = U
    x[1] = Fx
    x[2] = i
    x[3] = w
    if os[O_FILTER] != 0.0:
        if os[O_FROM_NEXT] != 0.0:
            os[O_FROM_NEXT] = 0.0
            lowpass_steady(x, lp)
        lowpass_step(x, x, lp)
    u = os[O_U : O_U + 2]
    y = os[O_Y : O_Y + 2]
    u[0] = x[0] * os[O_INV_SU]
    u[1] = x[1] * os[O_INV_SU + 1]
    y[0] = x[2] * os[O_INV_SY]
    y[1] = x[3] * os[O_INV_SY + 1]
    return u, y


def subspace_sample(U, Fx, i, w, os, lp, fa, ia):  # pragma: no cover - compiled
    """One sample into a recursive subspace identifier; its code (:func:`._kernels.step`)."""
    u, y = _identifier_input(U, Fx, i, w, os, lp)
    return step(u, y, fa, ia)


def regression_sample(U, Fx, i, w, os, lp, ra, ri):  # pragma: no cover - compiled
    """One sample into a regression identifier; its code (:func:`._regression_kernels.reg_step`)."""
    u, y = _identifier_input(U, Fx, i, w, os, lp)
    return reg_step(u, y, ra, ri)


KERNELS = ("_identifier_input", "subspace_sample", "regression_sample")


def signatures(nt) -> dict:
    """Signatures of the kernels called from Python (compiled eagerly)."""
    f8, f8c, i8c = nt.float64, nt.float64[::1], nt.int64[::1]
    return {
        "subspace_sample": nt.int64(f8, f8, f8, f8, f8c, f8c, f8c, i8c),
        "regression_sample": nt.int64(f8, f8, f8, f8, f8c, f8c, f8c, i8c),
    }
