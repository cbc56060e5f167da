"""Check a method's hyperparameters without data, as a campaign does before its first cell.

:func:`check_hyperparameters` builds what the method builds when it runs, on the nominal EDWM
instead of an identified model: the identifier (identified methods; its keywords are those of
:func:`estimators.pipeline.identify`) and the estimator (:func:`estimators.pipeline.make_estimator`).
Every value the method would refuse later (a window too small for its block rows, a forgetting
factor outside (0, 1], poles in the right half-plane, a negative noise level, a size beyond the
machine's memory) is refused now, with the estimators' own message.

Example
-------
>>> from estimators.edwm import EDWMParams
>>> check_hyperparameters("csir", 1e-3, EDWMParams(), {"window": 500}, {"kp_scale": 0.5})
>>> check_hyperparameters("csir", 1e-3, EDWMParams(), {"window": 3}, {})
Traceback (most recent call last):
...
ValueError: window=3 is too small for block_rows=2: need at least m*block_rows + n = 6 columns ...
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from .edwm import EDWMParams, discretize
from .factory import make_estimator
from .identification import IdentificationResult, _electrical_hyper, make_identifier
from .registry import IDENTIFIED_METHODS
from .statespace import StateSpaceModel

__all__ = ["check_hyperparameters"]

#: keywords of identify() that the identifier itself does not take, with their valid values
_IDENTIFY_ONLY = {"fx_alignment": ("zoh", "midpoint"), "electrical_row": (None, "compensated")}


def check_hyperparameters(
    method: str, Ts: float, params: EDWMParams, ident_kw: Mapping[str, Any], est_kw: Mapping[str, Any]
) -> None:
    """Build ``method``'s identifier and estimator from one hyperparameter point.

    Parameters
    ----------
    method : str
        A method id of :data:`estimators.registry.METHODS`.
    Ts : float
        Sample time [s].
    params : EDWMParams
        Nominal physical parameters (the model the estimator is built on here).
    ident_kw, est_kw : mapping
        The point's identifier keywords (identified methods) and estimator keywords.

    Raises
    ------
    ValueError
        A value the method refuses (the message names the argument).
    """
    kw = dict(ident_kw)
    for key, valid in _IDENTIFY_ONLY.items():
        if key in kw and kw.pop(key) not in valid:
            raise ValueError(f"{key} must be one of {list(valid)}, got {ident_kw[key]!r}")
    split = ident_kw.get("electrical_row") is not None and method in IDENTIFIED_METHODS
    if split:
        _electrical_hyper(method, ident_kw["electrical_row"], kw)  # where the row split is defined
    if kw.get("noise_std") == "from_data":  # estimated by identify from the data: a stand-in
        kw["noise_std"] = (0.0, 0.0, 0.0, 0.0)
    est = dict(est_kw)
    identification = None
    if method in IDENTIFIED_METHODS:
        identification = _nominal(method, params, Ts, make_identifier(method, Ts, **kw), split)
    elif kw:
        raise ValueError(f"method {method!r} has no identifier; it takes no {sorted(kw)}")
    elif method == "kalman" and est.get("model") == "identified":
        identification = _nominal(method, params, Ts, None)
    make_estimator(method, Ts, params=params, identification=identification, **est)


def _nominal(method: str, params: EDWMParams, Ts: float, identifier: Any, split: bool = False) -> IdentificationResult:
    """An identification result holding the nominal EDWM in physical coordinates (``split``:
    as the row split's, its second identifier stood in by ``identifier``, so the estimator
    refuses what it refuses for a split model)."""
    d = discretize(params, Ts)
    model = StateSpaceModel(d.Ad, np.hstack([d.Bd, d.Dd]), np.eye(2), np.zeros((2, 2)), Ts)
    electrical = identifier if split else None
    return IdentificationResult(method, model, identifier, np.empty((0, 2), dtype=complex), electrical)
