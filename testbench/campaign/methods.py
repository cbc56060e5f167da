"""The estimation methods as the campaign builds them, on top of :mod:`estimators.pipeline` and its
method registry (:mod:`estimators.registry`).

A hyperparameter point (one point the tuner tries, plus the fixed values) is split into the
identifier's keywords (:func:`estimators.pipeline.identify`: ``block_rows``, ``window``, ``beta``,
...) and the estimator's keywords (:func:`estimators.pipeline.make_estimator`: ``poles``,
``kp_scale``, ``meas_std``, ...). The nominal physical parameters of the model-based methods are
the plant FMU's own start values (with the scenario's overrides), so on the nominal plant
variant ``pio_model`` runs on the plant's exact model except for the winding resistance, which
drifts with temperature; a variant (:func:`variant_parameters`) changes the plant, not what the
methods are given.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from estimators.edwm import EDWMParams
from estimators.pipeline import identify, make_estimator
from estimators.registry import IDENTIFIED_METHODS, IDENTIFIER_KEYWORDS, METHODS, REGISTRY

from .plugins import build_plugin, is_plugin

__all__ = [
    "EDWM_PARAMETER_NAMES",
    "split_hyper",
    "start_values",
    "nominal_params",
    "variant_parameters",
    "fit_identification",
    "build_estimator",
    "METHOD_LABELS",
    "method_display",
]

#: what the report shows for each built-in method id: the labels of the method registry
#: (:data:`estimators.registry.REGISTRY`; a plug-in or an estimator FMU shows its id); recorded
#: per run in metadata.json (:func:`method_display`)
METHOD_LABELS = {m.id: m.label for m in REGISTRY}


def method_display(methods: tuple[str, ...] | list[str]) -> dict[str, Any]:
    """What a run records of its methods for the report (``metadata.json``): ``method_order``
    (the built-in ids in :data:`estimators.registry.METHODS` order, then the others sorted),
    ``method_labels`` (id -> the label shown) and ``identified_methods`` (those identified from
    the dynamometer data: the candidates of the report's pick)."""
    known = [m for m in METHODS if m in methods]
    order = known + sorted(set(methods) - set(known))
    return {
        "method_order": order,
        "method_labels": {m: METHOD_LABELS.get(m, m) for m in order},
        "identified_methods": [m for m in order if m in IDENTIFIED_METHODS],
    }


#: EDWMParams field -> FMU parameter name (our Vehicle4WIDEV and ChassisDynamometer)
EDWM_PARAMETER_NAMES = {
    "R": "motorR20",
    "L": "motorL",
    "Ka": "motorKa",
    "Kt": "motorKt",
    "J": "wheelJ",
    "b": "wheelB",
    "r": "rWheel",
}


def _tuples(value: Any) -> Any:
    # TOML gives lists; observer poles are sequences, fine either way, but keep them hashable
    if isinstance(value, list):
        return tuple(_tuples(v) for v in value)
    return value


def split_hyper(method: str, point: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """Split a hyperparameter point into (identifier keywords, estimator keywords)."""
    ident, est = {}, {}
    for k, v in point.items():
        if method in IDENTIFIED_METHODS and k in IDENTIFIER_KEYWORDS:
            ident[k] = _tuples(v) if k != "scales" else list(v)
        else:
            est[k] = _tuples(v)
    return ident, est


def _start_values(fmu_path: str) -> dict[str, float]:
    st = Path(fmu_path).stat()  # the cache key: a rebuilt FMU is read again
    return _read_start_values(fmu_path, st.st_mtime_ns, st.st_size)


@functools.lru_cache(maxsize=16)
def _read_start_values(fmu_path: str, mtime_ns: int, size: int) -> dict[str, float]:
    from fmpy import read_model_description

    md = read_model_description(fmu_path)
    out = {}
    for v in md.modelVariables:
        try:
            out[v.name] = float(v.start)
        except (TypeError, ValueError):  # no start value, or not a number
            continue
    return out


def start_values(fmu_path: Path | str) -> dict[str, float]:
    """Numeric start values of a plant FMU's variables, by FMU name (its nominal parameters)."""
    return dict(_start_values(str(fmu_path)))


def nominal_params(fmu_path: Path | str, overrides: Mapping[str, float]) -> EDWMParams:
    """EDWM parameters of a plant FMU: its start values, overridden by the scenario's values.

    Raises
    ------
    ValueError
        If the FMU lacks one of the parameters of :data:`EDWM_PARAMETER_NAMES` (a third-party
        plant must then be given them through the scenario's ``[plant_parameters]``).
    """
    starts = _start_values(str(fmu_path))
    values = {}
    missing = []
    for field, name in EDWM_PARAMETER_NAMES.items():
        if name in overrides:
            values[field] = float(overrides[name])
        elif name in starts:
            values[field] = starts[name]
        else:
            missing.append(name)
    if missing:
        raise ValueError(
            f"{fmu_path}: the FMU has no start value for EDWM parameter(s) {missing}; give them in "
            "the scenario's [plant_parameters]"
        )
    return EDWMParams(**values)


def variant_parameters(
    fmu_path: Path | str, overrides: Mapping[str, float], factors: Mapping[str, float]
) -> dict[str, float]:
    """The FMU parameters of a plant variant: the scenario's ``overrides`` with every parameter of
    ``factors`` that the FMU has set to its nominal value (the override, else the start value)
    times the factor. Parameters the FMU does not have are left out (a campaign's variant may
    name parameters of one of its plants only)."""
    starts = _start_values(str(fmu_path))
    out = {k: float(v) for k, v in overrides.items()}
    for name, f in factors.items():
        if name in out:
            out[name] = out[name] * f
        elif name in starts:
            out[name] = starts[name] * f
    return out


def fit_identification(method: str, data: Mapping[str, np.ndarray], Ts: float, ident_kw: Mapping[str, Any]) -> Any:
    """Identify the EDWM with the recursive identifier of ``method`` from identification data.

    Parameters
    ----------
    data : mapping
        ``U`` [V], ``Fx`` (measured) [N], ``i`` [A], ``w`` [rad/s], each shape (N,).

    Returns
    -------
    estimators.identification.IdentificationResult or None
        None for methods without identification (a plug-in's ``fit`` gets the cell's
        identification data when it is built: :func:`build_estimator`).
    """
    if method not in IDENTIFIED_METHODS:
        return None
    return identify(
        method, data["U"], data["Fx"], data["i"], data["w"], Ts, segments=data.get("segment"), **dict(ident_kw)
    )


def build_estimator(method: str, Ts: float, params: EDWMParams, identification: Any, est_kw: Mapping[str, Any]) -> Any:
    """One per-wheel estimator (``update(U, i, w) -> Fx_hat``); a plug-in of the cell
    (:mod:`testbench.campaign.plugins`) is built with ``est_kw`` as its options."""
    if is_plugin(method):
        return build_plugin(method, Ts, params, est_kw)
    if method in IDENTIFIED_METHODS:
        # params: used by the hybrid force_column="nominal" (wheel radius and inertia)
        return make_estimator(method, Ts, params=params, identification=identification, **dict(est_kw))
    kw = dict(est_kw)
    if method == "kalman" and kw.get("model") == "identified":
        return make_estimator(method, Ts, identification=identification, **kw)
    return make_estimator(method, Ts, params=params, **kw)
