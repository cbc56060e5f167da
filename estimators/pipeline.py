"""Per-wheel Fx estimators as the testbench runs them: the entry point of the estimator API.

Every estimator has the loop interface of ``docs/architecture.md``::

    est.update(U, i, w) -> Fx_hat [N]      # measured voltage [V], current [A], speed [rad/s]
    est.eigenvalues() -> complex ndarray or None   # discrete eigenvalues of the model in use

The identified methods are identified first (:func:`identify`, from dynamometer data with
measured Fx), then built (:func:`make_estimator`); the model-based ones are built from the
nominal parameters. Where each part lives:

* :mod:`estimators.registry`: the method ids (:data:`~estimators.registry.METHODS`), which are
  identified, their default identifier settings and the identifier's keywords.
* :mod:`estimators.identification`: :func:`identify`, :func:`make_identifier`,
  :class:`IdentificationResult`; :mod:`estimators.online_identifier`: the recursive identifier.
* :mod:`estimators.identified`: the identified Fx estimator (modes 2 and 3);
  :mod:`estimators.interface`: the loop interface and the fixed-model observers.
* :mod:`estimators.factory`: :func:`make_estimator`.

See ``docs/method.md`` for the equations.

Example
-------
>>> from estimators.edwm import EDWMParams
>>> est = make_estimator("pio_model", Ts=1e-3, params=EDWMParams())
>>> round(est.update(0.0, 0.0, 0.0), 6)
0.0
"""

from __future__ import annotations

from .factory import make_estimator
from .identification import IdentificationResult, identify, make_identifier
from .interface import FxEstimator

__all__ = ["FxEstimator", "IdentificationResult", "identify", "make_identifier", "make_estimator"]
