"""The same low-pass filter on every channel of an identifier's data.

A linear time-invariant model ``x[t+1] = A x[t] + B u[t]`` also relates the filtered signals
``x_f = F(q) x``, ``u_f = F(q) u`` for any scalar filter ``F`` applied to every channel alike
(``F`` commutes with the model; from rest, initial state zero). Filtering all inputs and outputs
with one low-pass therefore leaves the model to identify unchanged and moves the fit's weight to
the band the filter passes: measurement noise above it is removed before it enters the
regressors (errors-in-variables bias), and the few-sample lag of a sensor (the gear-pulse speed
estimate) becomes small against the periods that remain. ``docs/findings.md`` has the measured
effect on the EDWM.

The filter is a second-order Butterworth low-pass (bilinear transform with the cutoff
prewarped): with ``K = tan(pi f_c T_s)`` and ``n = 1 / (1 + sqrt(2) K + K^2)``,

.. math::

    b = n K^2 [1, 2, 1], \\qquad a = [1,\\; 2 (K^2 - 1) n,\\; (1 - \\sqrt 2 K + K^2) n]

run in transposed direct form II per channel, state zero at the start and after
:meth:`CommonLowPass.reset` (a new run from standstill), or the steady state of given values
(data that start in operation).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from . import _filter_kernels as _fk
from . import _jit
from .validation import check_real, check_sample_time

__all__ = ["CommonLowPass"]


class CommonLowPass:
    """Second-order Butterworth low-pass, the same on each of ``channels`` signals.

    Parameters
    ----------
    cutoff : float
        Cutoff frequency [Hz], ``0 < cutoff < 1 / (2 Ts)``.
    Ts : float
        Sample time [s].
    channels : int
        Number of signals filtered together.

    Examples
    --------
    >>> f = CommonLowPass(10.0, 1e-3, 2)
    >>> out = [f([1.0, -2.0]) for _ in range(2000)][-1]   # unit DC gain
    >>> [round(v, 9) for v in out]
    [1.0, -2.0]
    """

    def __init__(self, cutoff: float, Ts: float, channels: int) -> None:
        self.Ts = check_sample_time(Ts)
        fc = check_real(cutoff, "prefilter cutoff", " [Hz]")
        nyq = 0.5 / self.Ts
        if not 0.0 < fc < nyq:
            raise ValueError(
                f"prefilter cutoff must be in (0, {nyq:g}) Hz (below the Nyquist frequency of "
                f"Ts={self.Ts:g} s), got {cutoff!r}"
            )
        self.cutoff = fc
        K = math.tan(math.pi * fc * self.Ts)
        n = 1.0 / (1.0 + math.sqrt(2.0) * K + K * K)
        b0 = K * K * n
        self.b0, self.b1, self.b2 = b0, 2.0 * b0, b0
        self.a1 = 2.0 * (K * K - 1.0) * n
        self.a2 = (1.0 - math.sqrt(2.0) * K + K * K) * n
        self.channels = int(channels)
        # coefficients and the channels' states: the kernel's array (estimators._filter_kernels)
        self._st = np.zeros(_fk.L_STATE + 2 * self.channels)
        self._st[: _fk.L_STATE] = (self.b0, self.b1, self.b2, self.a1, self.a2)
        self.reset()

    def reset(self, steady: Sequence[float] | None = None) -> None:
        """Zero state (signals at rest before the next sample), or with ``steady`` the state of
        signals constant at those values before it (unit DC gain: the output starts there)."""
        if steady is None:
            self._st[_fk.L_STATE :] = 0.0
            return
        x = np.array([float(v) for v in steady])
        if len(x) != self.channels:
            raise ValueError(f"steady must have {self.channels} values, got {len(x)}")
        _jit.kernels().lowpass_steady(x, self._st)

    def __call__(self, x: Sequence[float]) -> list[float]:
        """Filter one sample of every channel; returns the filtered values."""
        xa = np.array(x, dtype=float)
        if xa.shape != (self.channels,):
            raise ValueError(f"a sample of {self.channels} channels expected, got {xa.shape}")
        _jit.kernels().lowpass_step(xa, xa, self._st)
        return xa.tolist()
