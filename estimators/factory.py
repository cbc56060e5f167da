"""The factory of the per-wheel estimators: :func:`make_estimator` builds a method id's estimator.
(:mod:`estimators.pipeline` has an example).
"""

from __future__ import annotations

from typing import Any

from .edwm import EDWMParams, discretize
from .electrical_adapt import ElectricalAdaptFxEstimator
from .identification import IdentificationResult, physical_edwm
from .identified import IdentifiedFxEstimator
from .interface import FxEstimator, ModelBasedEstimator
from .kalman import FxKalmanFilter
from .observer import PIObserver
from .registry import METHODS

__all__ = ["make_estimator"]


_OBSERVER_KEYS = {"poles", "kp_scale", "nonfinite"}
_ADAPT_KEYS = {"beta", "adapt_ka", "prior_samples", "update_every", "rebuild_tol", "poles", "kp_scale", "nonfinite"}
_KALMAN_KEYS = {"meas_std", "process_std", "fx_rate_std", "fx0", "fx0_std", "nonfinite", "model"}
_SUBSPACE_KEYS = {
    "online",
    "poles",
    "kp_scale",
    "max_spectral_radius",
    "accept_samples",
    "force_column",
    "nonfinite",
}


def make_estimator(
    method: str,
    Ts: float,
    *,
    params: EDWMParams | None = None,
    identification: IdentificationResult | None = None,
    **hyper: Any,
) -> FxEstimator:
    """Build the per-wheel estimator of a method id.

    Parameters
    ----------
    method : str
        One of :data:`METHODS`: ``cffsir``, ``csir``, ``aff``, ``rls``, ``riv``, ``pio_model``,
        ``pi_classic``, ``kalman``.
    Ts : float
        Sample time [s].
    params : EDWMParams, optional
        Nominal physical parameters (required by ``pio_model``, ``pio_adapt``, ``pi_classic`` and by ``kalman``
        unless ``model="identified"``).
    identification : IdentificationResult, optional
        From :func:`identify` with the same method (required by the identified methods;
        by ``kalman`` with ``model="identified"``).
    **hyper
        Explicit hyperparameters:

        * ``pio_model``, ``pi_classic``: ``poles`` (3 continuous poles [rad/s]), ``kp_scale``
          (``pio_model`` only), ``nonfinite``.
        * ``pio_adapt``: ``beta``, ``adapt_ka``, ``prior_samples``, ``update_every``,
          ``rebuild_tol``, ``poles``, ``kp_scale``, ``nonfinite``
          (:class:`estimators.electrical_adapt.ElectricalAdaptFxEstimator`).
        * ``kalman``: ``meas_std``, ``process_std``, ``fx_rate_std``, ``fx0``, ``fx0_std``,
          ``nonfinite``, ``model`` ("nominal" or "identified").
        * ``cffsir``, ``csir``, ``aff``, ``rls``, ``riv``: ``online`` (mode 3, default True), ``poles``,
          ``kp_scale``, ``max_spectral_radius``, ``accept_samples``, ``force_column``
          ("identified" or "nominal", the latter with ``params``), ``nonfinite``. The identifier's own
          hyperparameters (``block_rows``, ``window``, ``beta``, ...) are those given to
          :func:`identify`.

    Raises
    ------
    ValueError
        Unknown method or hyperparameter (the message lists the valid ones), a missing
        ``params``/``identification``, or an identification made with another method.
    """
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; valid methods: {list(METHODS)}")
    allowed = {
        "pio_model": _OBSERVER_KEYS,
        "pi_classic": _OBSERVER_KEYS - {"kp_scale"},
        "kalman": _KALMAN_KEYS,
        "pio_adapt": _ADAPT_KEYS,
    }.get(method, _SUBSPACE_KEYS)
    unknown = sorted(set(hyper) - allowed)
    if unknown:
        raise ValueError(f"unknown hyperparameter(s) {unknown} for method {method!r}; valid: {sorted(allowed)}")
    if method in ("pio_model", "pi_classic"):
        if not isinstance(params, EDWMParams):
            raise ValueError(f"method {method!r} needs params=EDWMParams(...) (nominal model)")
        obs = PIObserver.from_params(params, Ts, improved=(method == "pio_model"), **hyper)
        return ModelBasedEstimator(obs, method)
    if method == "pio_adapt":
        if not isinstance(params, EDWMParams):
            raise ValueError("method 'pio_adapt' needs params=EDWMParams(...) (nominal model)")
        return ElectricalAdaptFxEstimator(params, Ts, **hyper)
    if method == "kalman":
        kw = dict(hyper)
        which = kw.pop("model", "nominal")
        if which == "nominal":
            if not isinstance(params, EDWMParams):
                raise ValueError("method 'kalman' needs params=EDWMParams(...) (or model='identified')")
            d = discretize(params, Ts)
            Ad, Bu, Dd = d.Ad, d.Bd, d.Dd
        elif which == "identified":
            if identification is None:
                raise ValueError("kalman with model='identified' needs identification=...")
            Ad, Bu, Dd = physical_edwm(identification.model)
        else:
            raise ValueError(f"kalman model must be 'nominal' or 'identified', got {which!r}")
        return ModelBasedEstimator(FxKalmanFilter(Ad, Bu, Dd, Ts, **kw), method)
    if identification is None:
        raise ValueError(
            f"method {method!r} needs identification=identify({method!r}, U, Fx, i, w, Ts, ...) "
            "from dynamometer data with measured Fx"
        )
    if identification.method != method:
        raise ValueError(f"identification was made with method {identification.method!r}, not {method!r}")
    if hyper.get("force_column") == "nominal":
        hyper = {**hyper, "params": params}
    return IdentifiedFxEstimator(identification, Ts, **hyper)
