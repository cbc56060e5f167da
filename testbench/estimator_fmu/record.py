"""What a validation cell ran, per method and wheel, recorded in the run directory.

When a validation cell builds its estimators it writes ``cells/<cell_id>/estimators.json``::

    {"Ts": 0.001,
     "methods": {"<method>": {"<wheel>": <EstimatorModel record>
                                          | {"refused": "<why it has no fixed model>"}
                                          | {"error": "<why it could not be built>"}}},
     "format_version": 1}

(:class:`testbench.rundir.EstimatorsRecord`; runs before ``format_version`` have ``"format": 1``.)

The record holds the numbers the cell's estimators started from (model, gains, initial state,
NaN policy), so ``fxbench export-estimator`` rebuilds exactly what the run scored without
fitting anything again and without the plant FMU, whatever changed in the code since.
:func:`select_model` picks one record out of a run directory.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..rundir import ESTIMATORS_FILE, FORMAT_VERSION, EstimatorsRecord, RunDirError, load_run, read_estimator_record
from ..signals import WHEELS
from .model import EstimatorModel, ExportRefused, describe

__all__ = ["FORMAT", "entry_of", "record_of", "SelectionError", "Selected", "select_model"]

#: version of the estimators.json layout (the run directory's records: testbench.rundir.records)
FORMAT = FORMAT_VERSION


def entry_of(est: Any, method: str, Ts: float) -> dict[str, Any]:
    """The record entry of one freshly built estimator (or of the exception that replaced it)."""
    if isinstance(est, BaseException):
        return {"error": f"{type(est).__name__}: {est}"}
    try:
        return describe(est, method, Ts).to_dict()
    except ExportRefused as exc:
        return {"refused": str(exc)}


def record_of(entries: Mapping[str, Mapping[str, dict[str, Any]]], Ts: float) -> EstimatorsRecord:
    """The ``estimators.json`` record from ``{method: {wheel: entry}}``."""
    return EstimatorsRecord(Ts=float(Ts), methods={m: dict(per_wheel) for m, per_wheel in entries.items()})


class SelectionError(ValueError):
    """The run directory holds no exportable estimator for the selection (a user error)."""


@dataclass(frozen=True)
class Selected:
    """The estimator chosen by :func:`select_model`.

    Attributes
    ----------
    model : EstimatorModel
        With ``info`` filled: run, cells, case, variant, wheel.
    cells : tuple of str
        Validation cells whose record it is (identical in all of them).
    case, variant, wheel : str
    repeat : int
    """

    model: EstimatorModel
    cells: tuple[str, ...]
    case: str
    variant: str
    wheel: str
    repeat: int = 0


def _pick(what: str, value: str | None, available: list[str], default: str | None) -> str:
    if value is None:
        if default is not None and default in available:
            return default
        if len(available) == 1 or (default is None and available):
            return available[0]
        raise SelectionError(f"the run has several {what}s ({', '.join(available)}); choose one with --{what}")
    if value not in available:
        raise SelectionError(f"no {what} {value!r} in the run; {what}s: {', '.join(available) or 'none'}")
    return value


def select_model(
    run_dir: Path | str,
    method: str,
    *,
    case: str | None = None,
    variant: str | None = None,
    wheel: str | None = None,
    manoeuvre: str | None = None,
    repeat: int | None = None,
) -> Selected:
    """The recorded model of ``method`` for one case, variant, repeat and wheel of a run.

    Defaults: the run's first case (in the order of its configuration), variant ``nominal``,
    repeat 0, wheel ``FL``; every validation cell of that case, variant and repeat unless
    ``manoeuvre`` is given (their records must agree, which they do unless the manoeuvres'
    plants have different nominal parameters).

    Raises
    ------
    RunDirError
        Not a run directory, or a malformed file in it.
    SelectionError
        Unknown case/variant/wheel/manoeuvre/method, no record (a run of an older fxbench),
        a method that failed to build, or an estimator without a fixed model (message says why).
    """
    run = load_run(run_dir)
    cells = [c for c in run.cells if c.kind == "validation" and c.state == "done"]
    if not cells:
        raise SelectionError(f"{run.path}: no finished validation cell")
    order = list(run.config.get("campaign", {}).get("cases", []))
    cases = sorted({c.case for c in cells}, key=lambda c: (order.index(c) if c in order else len(order), c))
    case = _pick("case", case, cases, cases[0])
    cells = [c for c in cells if c.case == case]
    variants = sorted({c.variant for c in cells})
    variant = _pick("variant", variant, variants, "nominal")
    cells = [c for c in cells if c.variant == variant]
    repeats = sorted({str(c.repeat) for c in cells}, key=int)
    rep = _pick("repeat", None if repeat is None else str(repeat), repeats, "0")
    cells = [c for c in cells if str(c.repeat) == rep]
    if manoeuvre is not None:
        _pick("manoeuvre", manoeuvre, sorted({c.manoeuvre for c in cells}), None)
        cells = [c for c in cells if c.manoeuvre == manoeuvre]
    records: dict[str, dict[str, Any]] = {}
    for c in cells:
        rec = read_estimator_record(run.path, c.cell_id)
        if rec is None:
            raise SelectionError(
                f"{run.path / 'cells' / c.cell_id}: no {ESTIMATORS_FILE} (the run predates "
                "recorded estimator models); run the campaign again with this fxbench"
            )
        methods = rec.methods
        if method not in methods:
            raise SelectionError(
                f"method {method!r} did not run in cell {c.cell_id}; methods: {', '.join(methods) or 'none'}"
            )
        records[c.cell_id] = methods[method]
    wheels = sorted(
        {w for per_wheel in records.values() for w in per_wheel},
        key=lambda w: (WHEELS.index(w) if w in WHEELS else len(WHEELS), w),
    )
    wheel = _pick("wheel", wheel, wheels, "FL")
    found = {cid: per_wheel[wheel] for cid, per_wheel in records.items() if wheel in per_wheel}
    first = next(iter(found.values()))
    if "refused" in first:
        raise SelectionError(f"cannot export {method} (case {case}, wheel {wheel}): {first['refused']}")
    if "error" in first:
        raise SelectionError(
            f"cannot export {method} (case {case}, wheel {wheel}): it could not be built in the run: {first['error']}"
        )
    try:
        models = {cid: EstimatorModel.from_dict(e) for cid, e in found.items()}
    except ValueError as exc:
        raise RunDirError(f"{run.path}: {ESTIMATORS_FILE}: {exc}") from None
    digests = {cid: m.digest() for cid, m in models.items()}
    if len(set(digests.values())) > 1:
        raise SelectionError(
            f"{method} differs between the manoeuvres of case {case} ({', '.join(sorted(digests))}: "
            "their plants have different nominal parameters); choose one with --manoeuvre"
        )
    model = next(iter(models.values()))
    some = next(c for c in cells if c.cell_id in found)
    key = some.cell_id[len(some.manoeuvre) + 2 :]  # "<case>[__<variant>][__r<repeat>]"
    chosen = run.metadata.get("tuning", {}).get("chosen", {}).get(key, {}).get(method, {})
    model.info = {
        "run_dir": str(run.path.resolve()),
        "cells": sorted(found),
        "case": case,
        "variant": variant,
        "repeat": int(rep),
        "wheel": wheel,
        "method": method,
        "hyperparameters": chosen.get("chosen") if isinstance(chosen, dict) else None,
        "git_commit": run.git_commit,
    }
    return Selected(model, tuple(sorted(found)), case, variant, wheel, int(rep))
