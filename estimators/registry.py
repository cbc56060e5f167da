"""The method registry: every built-in method id, which are identified, and their keywords.

Method ids and what they build (:func:`estimators.factory.make_estimator`):

``pio_model``
    Mode 1, model-based: nominal physical parameters, exact ZOH model, improved PIO.
``pio_adapt``
    The nominal model with its electrical equation adapted online: the winding resistance
    (optionally the back-EMF constant) by forgetting least squares from the measured ``U, i,
    w``, the mechanical equation kept; improved PIO (:mod:`estimators.electrical_adapt`).
``pi_classic``
    Baseline: the same nominal model with the classic PI observer (``Kp = 0``).
``kalman``
    Baseline: Kalman filter with Fx as random-walk state on the nominal model (or on the
    identified model with ``model="identified"``).
``csir``, ``cffsir``, ``aff``
    Modes 2 and 3: the discrete EDWM identified from dynamometer data with measured Fx
    (inputs ``[U, Fx]``, outputs ``[i, w]``) by the recursive subspace identifier of that
    variant (by default with the structured extraction, known ``C = I``; the paper's SVD
    extraction with ``extraction="subspace"``), in physical coordinates (``C = I``), running
    the improved PIO. With ``online=True`` (mode 3, default) the identifier keeps running on
    the validation data with ``[U, Fx^]`` as its input and the observer takes every accepted
    new model.
``rls``, ``riv``
    The same with recursive least squares (forgetting) or recursive instrumental variables on
    the EDWM regression ``[i, w][t+1] = A [i, w][t] + B [U, Fx][t]``
    (:mod:`estimators.least_squares`): the identified baselines a practitioner would pick.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

from .recursive import _OPTION_DEFAULTS as _RECURSIVE_OPTIONS

__all__ = [
    "MethodEntry",
    "REGISTRY",
    "METHOD_LABELS",
    "METHODS",
    "SUBSPACE_METHODS",
    "REGRESSION_METHODS",
    "IDENTIFIED_METHODS",
    "SUBSPACE_DEFAULTS",
    "REGRESSION_OPTIONS",
    "IDENTIFIER_KEYWORDS",
]

#: how a method gets its model: ``"subspace"`` (identified by a recursive subspace identifier),
#: ``"regression"`` (identified by a recursive regression), ``"nominal"`` (the nominal physical
#: parameters, adapted online or not)
MethodKind = Literal["subspace", "regression", "nominal"]


@dataclass(frozen=True)
class MethodEntry:
    """One built-in method: its ``id`` (configs, traces, metrics), the ``label`` the report shows
    and its ``kind`` (:data:`MethodKind`)."""

    id: str
    label: str
    kind: MethodKind

    @property
    def identified(self) -> bool:
        """Whether the model is identified from dynamometer data (identify, then make_estimator)."""
        return self.kind != "nominal"


#: every built-in method, in the order the report shows them
REGISTRY: tuple[MethodEntry, ...] = (
    MethodEntry("cffsir", "CFF-SIR", "subspace"),
    MethodEntry("csir", "C-SIR", "subspace"),
    MethodEntry("aff", "adaptive forgetting", "subspace"),
    MethodEntry("rls", "recursive least squares", "regression"),
    MethodEntry("riv", "recursive instrumental variables", "regression"),
    MethodEntry("pio_model", "model-based PIO", "nominal"),
    MethodEntry("pio_adapt", "PIO, adapted R", "nominal"),
    MethodEntry("pi_classic", "classic PI observer", "nominal"),
    MethodEntry("kalman", "Kalman", "nominal"),
)

#: the built-in method ids, in :data:`REGISTRY` order
METHODS = tuple(m.id for m in REGISTRY)
#: method id -> the label the report shows
METHOD_LABELS = {m.id: m.label for m in REGISTRY}
#: the paper's recursive subspace identifiers (recursion of the Hankel-data compression)
SUBSPACE_METHODS = tuple(m.id for m in REGISTRY if m.kind == "subspace")
#: recursive regressions on the EDWM structure (every state measured, C = I)
REGRESSION_METHODS = tuple(m.id for m in REGISTRY if m.kind == "regression")
#: methods whose model is identified from dynamometer data (identify, then make_estimator)
IDENTIFIED_METHODS = tuple(m.id for m in REGISTRY if m.identified)

#: default hyperparameters of the identified methods (per method). The subspace methods use the
#: structured extraction (known C = I, docs/method.md section 4b; ``extraction="subspace"`` is
#: the paper's SVD extraction) with 2 block rows. No prefilter by default (exact for exact
#: data); on bench data give ``prefilter`` (the default campaign: 10 Hz, docs/findings.md)
SUBSPACE_DEFAULTS: dict[str, dict[str, Any]] = {
    "csir": {"block_rows": 2, "window": 1000, "beta": 1.0, "update_every": 10, "extraction": "structured"},
    "cffsir": {"block_rows": 2, "window": 1000, "beta": 0.999, "update_every": 10, "extraction": "structured"},
    "aff": {"block_rows": 2, "window": 1000, "beta": 0.999, "update_every": 10, "extraction": "structured"},
    "rls": {"beta": 1.0, "update_every": 10},
    "riv": {"beta": 1.0, "update_every": 10, "iv_lag": 1},
}
#: options of the regression identifiers (RecursiveLeastSquares, RecursiveIV; iv_lag: riv
#: only; forgetting="directional": rls only) and their defaults, besides beta and update_every
REGRESSION_OPTIONS: dict[str, Any] = {"delta": 1e9, "min_rows": None, "iv_lag": 1, "forgetting": "exponential"}

#: hyperparameters of the identifier (keywords of :func:`identify` and :func:`make_identifier`:
#: their own, :class:`OnlineIdentifier`'s, the :class:`RecursiveN4SID` options and those of the
#: regression identifiers, except ``dt``, which is ``Ts``, and ``nonfinite``, which a
#: hyperparameter point gives to the estimator); the other keys of a point are
#: :func:`make_estimator`'s
IDENTIFIER_KEYWORDS = frozenset(
    {"scales", "fx_alignment", "block_rows", "window", "beta", "update_every", "prefilter", "noise_std"}
    | {"electrical_row"}  # identify(): the current equation from a second, raw-data fit
    | (set(_RECURSIVE_OPTIONS) - {"dt", "nonfinite", "noise_var"})
    | set(REGRESSION_OPTIONS)
)
