r"""The improved PIO on the datasheet EDWM with its electrical equation adapted online
(method ``pio_adapt``; ``docs/method.md``, section "Adapting the electrical equation").

The winding resistance ``R`` drifts with the winding temperature (on a vehicle it can more than
double within a minute of hard launches); the datasheet model keeps its cold value. What the
driving data determine without any test signal is the electrical equation
``L di/dt = U - R i - Ka w``: every sample gives one row of

.. math::

    y[t] = U[t-1] - L \frac{i[t] - i[t-1]}{T_s}
         = R \frac{i[t-1] + i[t]}{2} + K_a \frac{\omega[t-1] + \omega[t]}{2}

(the voltage held over the sample, the current and speed integrated by the trapezoidal rule),
linear in ``theta = [R, Ka]`` with the datasheet inductance ``L``. ``R`` (and, with
``adapt_ka``, ``Ka``) is estimated by exponentially forgetting least squares with the datasheet
values as a prior:

.. math::

    \hat\theta[t] = \arg\min_\theta \sum_{k \le t} \beta^{t-k} (y[k] - \varphi[k]^T \theta)^2
                    + (\theta - \theta_0)^T \Lambda_0 (\theta - \theta_0)

computed recursively in information form, ``S[t] = beta S[t-1] + phi phi^T``,
``s[t] = beta s[t-1] + phi y``, ``theta^ = (Lambda0 + S)^-1 (Lambda0 theta0 + s)`` (a closed
form 1x1 or 2x2 solve per sample). The prior ``Lambda0 = diag(n0 I_ref^2, n0 W_ref^2)`` weighs as
much as ``n0 = prior_samples`` rows at :data:`I_REF` and :data:`W_REF`: it keeps the estimate
defined when the current is near zero (coasting, standstill) and lets the data take over
whenever the motor works. Without ``adapt_ka`` ``Ka`` stays the datasheet value and only ``R``
is fitted to ``y - Ka phi_w``.

The mechanical equation ``J dw/dt = Kt i - b w - r Fx`` and the force input stay at their
datasheet values (the driving data with Fx unknown do not determine them). Every
``update_every`` rows, when ``R^`` (or ``Ka^``) has moved by more than ``rebuild_tol`` relative
to the model in use, the EDWM with the new electrical equation is discretised again (ZOH) and
the observer gets new gains by the same pole placement (``estimators.observer``); its state
estimates carry over. The per-sample work is one compiled kernel
(:func:`estimators._adapt_kernels.electrical_sample`).

Example
-------
>>> from estimators.edwm import EDWMParams
>>> est = ElectricalAdaptFxEstimator(EDWMParams(), Ts=1e-3)
>>> round(est.update(0.0, 0.0, 0.0), 6), est.R_hat
(0.0, 0.25)
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from . import _adapt_kernels as AK
from . import _jit
from .edwm import EDWMParams
from .observer import DEFAULT_POLES, PIObserver, pole_coefficients
from .validation import as_real_scalar, check_positive_int, check_real, check_sample_time

__all__ = ["ElectricalAdaptFxEstimator", "I_REF", "W_REF", "regression_rows"]

#: reference current [A] and wheel speed [rad/s] of the prior's weight (``prior_samples`` rows
#: at these magnitudes): a hub motor's working current and a wheel at about 15 m/s
I_REF = 100.0
W_REF = 50.0

_STATUS_TEXT = {
    AK.DESIGN_NO_FORCE: "Dd has no wheel-speed component",
    AK.DESIGN_UNSTABLE: "the observer's error system is not stable",
    AK.NAN_NEW: "the discretised model contains NaN/Inf",
    AK.NOT_PHYSICAL: "R^ or Ka^ is not finite and > 0",
}


def regression_rows(U: np.ndarray, i: np.ndarray, w: np.ndarray, Ts: float, L: float) -> tuple[np.ndarray, np.ndarray]:
    """The rows of the electrical regression (module docstring) of samples ``U`` [V], ``i`` [A],
    ``w`` [rad/s]: ``y`` [V], shape (N-1,), and ``phi = [(i[t-1]+i[t])/2, (w[t-1]+w[t])/2]``,
    shape (N-1, 2)."""
    U, i, w = (np.asarray(x, dtype=float) for x in (U, i, w))
    y = U[:-1] - L * np.diff(i) / Ts
    phi = np.column_stack([0.5 * (i[:-1] + i[1:]), 0.5 * (w[:-1] + w[1:])])
    return y, phi


class ElectricalAdaptFxEstimator:
    """Improved PIO whose model's winding resistance (and optionally back-EMF constant) is
    estimated online from the electrical equation (module docstring).

    Parameters
    ----------
    params : EDWMParams
        Datasheet parameters: the prior of ``R``, ``Ka`` and the fixed ``L``, ``Kt``, ``J``,
        ``b``, ``r``.
    Ts : float
        Sample time [s].
    beta : float
        Forgetting factor in (0, 1] (memory ``Ts / (1 - beta)`` [s]).
    adapt_ka : bool
        Estimate ``Ka`` too (default: ``R`` only, ``Ka`` the datasheet value).
    prior_samples : float
        Weight ``n0 > 0`` of the datasheet prior, in rows at :data:`I_REF`, :data:`W_REF`.
    update_every : int
        Rows between the checks whether the model is rebuilt.
    rebuild_tol : float
        Relative change of ``R^`` (or ``Ka^``) against the model in use that rebuilds it (>= 0).
    poles, kp_scale, nonfinite
        The observer's (:class:`estimators.observer.PIObserver`).

    Attributes
    ----------
    observer : PIObserver
    models_accepted_, models_rejected_ : int
        Rebuilt models taken / refused (``last_rejection_`` says why).
    """

    method = "pio_adapt"
    #: it adapts its model online (no fixed model: not exported as an FMU)
    online = True

    def __init__(
        self,
        params: EDWMParams,
        Ts: float,
        *,
        beta: float = 0.9995,
        adapt_ka: bool = False,
        prior_samples: float = 1.0,
        update_every: int = 10,
        rebuild_tol: float = 1e-3,
        poles: Sequence[complex] = DEFAULT_POLES,
        kp_scale: float = 1.0,
        nonfinite: str = "raise",
    ) -> None:
        if not isinstance(params, EDWMParams):
            raise TypeError(f"params must be an EDWMParams, got {type(params).__name__}")
        self.Ts = check_sample_time(Ts)
        beta = check_real(beta, "beta")
        if not 0.0 < beta <= 1.0:
            raise ValueError(f"beta must be in (0, 1], got {beta!r}")
        n0 = check_real(prior_samples, "prior_samples")
        if not n0 > 0.0:
            raise ValueError(f"prior_samples must be > 0, got {prior_samples!r}")
        tol = check_real(rebuild_tol, "rebuild_tol")
        if not tol >= 0.0:
            raise ValueError(f"rebuild_tol must be >= 0, got {rebuild_tol!r}")
        if not isinstance(adapt_ka, (bool, np.bool_)):
            raise ValueError(f"adapt_ka must be true or false, got {adapt_ka!r}")
        every = check_positive_int(update_every, "update_every")
        self.params = params
        self.beta, self.adapt_ka, self.prior_samples = beta, bool(adapt_ka), n0
        self.update_every, self.rebuild_tol = every, tol
        self.observer = PIObserver.from_params(
            params, self.Ts, improved=True, poles=poles, kp_scale=kp_scale, nonfinite=nonfinite
        )
        es = np.zeros(AK.N_ES)
        es[AK.M_PHI1], es[AK.M_KAPPA], es[AK.M_P3] = pole_coefficients(poles, self.Ts)
        es[AK.M_KP_SCALE] = self.observer.kp_scale
        es[AK.E_TS] = self.Ts
        es[AK.E_L], es[AK.E_KT], es[AK.E_J] = params.L, params.Kt, params.J
        es[AK.E_B], es[AK.E_RW] = params.b, params.r
        es[AK.E_BETA] = beta
        es[AK.E_ADAPT_KA] = self.adapt_ka
        es[AK.E_LAM0] = n0 * I_REF**2
        es[AK.E_LAM0 + 1] = n0 * W_REF**2
        for k in (AK.E_TH0, AK.E_THETA, AK.E_MODEL):
            es[k], es[k + 1] = params.R, params.Ka
        es[AK.E_EVERY] = every
        es[AK.E_TOL] = tol
        self._es = es
        self.models_accepted_ = 0
        self.models_rejected_ = 0
        self.last_rejection_: str | None = None
        self._kstep = None

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_kstep"] = None  # the kernels are per process
        return state

    @property
    def R_hat(self) -> float:
        """Current estimate of the winding resistance [Ohm]."""
        return float(self._es[AK.E_THETA])

    @property
    def Ka_hat(self) -> float:
        """Current estimate of the back-EMF constant [V s/rad] (the datasheet value unless
        ``adapt_ka``)."""
        return float(self._es[AK.E_THETA + 1])

    @property
    def R_model(self) -> float:
        """Winding resistance of the model the observer uses now [Ohm]."""
        return float(self._es[AK.E_MODEL])

    @property
    def rows_(self) -> int:
        """Regression rows added so far."""
        return int(self._es[AK.E_ROWS])

    def update(self, U: float, i: float, w: float) -> float:
        """One sample: ``U`` [V], ``i`` [A], ``w`` [rad/s] -> Fx^ [N].

        A NaN/Inf sample (``nonfinite="skip"``) adds no row and breaks the pair of samples a
        row is made of. Raises ``ValueError`` when an argument is not one real number,
        ``DivergenceError`` when the observer's state overflows.
        """
        if not (isinstance(U, float) and isinstance(i, float) and isinstance(w, float)):
            U, i, w = (
                as_real_scalar(U, "U", " [V]"),
                as_real_scalar(i, "i", " [A]"),
                as_real_scalar(w, "w", " [rad/s]"),
            )
        step = self._kstep
        if step is None:
            step = self._kstep = _jit.kernels().electrical_sample
        fx = step(U, i, w, self._es, self.observer._s)
        if fx != fx:
            return self.observer._after_nan(U, i, w)
        code = self._es[AK.E_CODE]
        if code != 0.0:
            self._outcome(int(code) - 1)
        return fx

    def _outcome(self, status: int) -> None:
        es = self._es
        if status == AK.ACCEPTED:
            self.observer._adopt_coefficients(es[AK.M_AE : AK.M_AE + 9].reshape(3, 3).copy())
            self.models_accepted_ += 1
            return
        self.models_rejected_ += 1
        self.last_rejection_ = (
            f"R^={es[AK.E_THETA]:.6g} Ohm, Ka^={es[AK.E_THETA + 1]:.6g} "
            f"V s/rad: {_STATUS_TEXT.get(status, f'status {status}')}"
        )

    def eigenvalues(self) -> np.ndarray:
        """Discrete eigenvalues of the model the observer uses now."""
        return self.observer.eigenvalues()
