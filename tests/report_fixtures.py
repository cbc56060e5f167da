"""A small, explicit writer of synthetic run directories for the report's tests.

TEST DATA ONLY: the traces are closed-form signals with planted errors, never results of the
testbench.  The layout follows docs/architecture.md (run directory section); the metrics are
computed here from the synthetic traces with the documented definitions, so that tests can
predict every number the report must show.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from testbench.campaign.methods import method_display

WHEELS = ("FL", "FR", "RL", "RR")
MARKUP = '<script>alert("x")</script><b>bold</b>&amp;'

#: planted error per method: (bias [N], noise sigma [N]) -- CFF-SIR better than C-SIR except
#: where a test overrides it
DEFAULT_ERRORS = {"cffsir": (1.0, 2.0), "csir": (2.0, 4.0), "pio_model": (0.5, 6.0)}


@dataclass
class FixtureSpec:
    """What to put in a synthetic run directory."""

    name: str = "20261214-120000-fixture"
    validation: Sequence[str] = ("jturn", "sine_steering", "dyno_validation")
    identification: Sequence[str] = ("dyno_ident",)
    cases: Sequence[str] = ("clean", "noise", "interference")
    errors: dict[str, tuple[float, float]] = field(default_factory=lambda: dict(DEFAULT_ERRORS))
    #: (manoeuvre, case) -> {method: (bias, sigma)} overriding errors in that cell
    cell_errors: dict[tuple[str, str], dict[str, tuple[float, float]]] = field(default_factory=dict)
    failed: Sequence[tuple[str, str]] = ()  # cells recorded as failed (no traces, no metrics)
    n: int = 3000  # samples per cell
    dt: float = 1e-3  # [s]
    t_step: float = 1.9  # time of the Fx step (the "interesting" event)
    criteria_toml: str = ""  # appended verbatim to config.toml
    model_name: str = f"Vehicle4WIDEV{MARKUP}"
    seed: int = 7  # of the synthetic noise
    campaign_seed: int = 2025  # recorded in config.toml and metadata.json
    plant_hash: str = "9a" * 32  # recorded FMU source hash of every plant
    repeats: int = 1  # > 1: a column 'repeat', cell ids __r<k>
    variants: Sequence[str] = ()  # given: a column 'variant'; > 1: ids __<v>


def _true_fx(t: np.ndarray, wheel_index: int, t_step: float) -> np.ndarray:
    """Smooth Fx with one fast rise at t_step [N]."""
    base = 150.0 + 20.0 * wheel_index
    rise = 400.0 / (1.0 + np.exp(-(t - t_step) / 0.01))
    return base + rise + 30.0 * np.sin(2 * np.pi * 0.7 * t)


def _metrics_rows(
    man: str, case: str, method: str, wheels: Sequence[str], true: dict[str, np.ndarray], est: dict[str, np.ndarray]
) -> list[dict]:
    rows = []
    per = {k: [] for k in ("mae", "mse", "rmse", "max_abs", "nrmse_pct")}
    units = {"mae": "N", "mse": "N^2", "rmse": "N", "max_abs": "N", "nrmse_pct": "%"}
    for w in wheels:
        e = est[w] - true[w]
        vals = {
            "mae": np.mean(np.abs(e)),
            "mse": np.mean(e**2),
            "rmse": np.sqrt(np.mean(e**2)),
            "max_abs": np.max(np.abs(e)),
            "nrmse_pct": 100 * np.sqrt(np.mean(e**2)) / np.max(np.abs(true[w])),
        }
        for k, v in vals.items():
            per[k].append(float(v))
            rows.append(dict(manoeuvre=man, case=case, method=method, wheel=w, metric=k, value=float(v), unit=units[k]))
    for k, vs in per.items():
        rows.append(
            dict(
                manoeuvre=man, case=case, method=method, wheel="mean", metric=k, value=float(np.mean(vs)), unit=units[k]
            )
        )
    return rows


def write_run(root: Path, spec: FixtureSpec | None = None) -> Path:
    """Write a synthetic run directory under ``root`` and return its path."""
    spec = spec or FixtureSpec()
    run = Path(root) / spec.name
    (run / "cells").mkdir(parents=True)
    t = np.arange(spec.n) * spec.dt
    metric_rows: list[dict] = []
    ident_rows: list[pd.DataFrame] = []
    methods = list(spec.errors)
    cells = [(m, "identification") for m in spec.identification] + [(m, "validation") for m in spec.validation]
    variants = list(spec.variants) or ["nominal"]
    axes = [(v, r) for v in variants for r in range(spec.repeats)]
    for index, ((man, kind), case, (variant, repeat)) in enumerate(
        (c, k, a) for c in cells for k in spec.cases for a in axes
    ):
        # noise per (cell, variant, repeat): a failed cell shifts no other's, and repeat 0 of
        # a run with repeats has the samples of the same run without (as the campaign's seeds)
        rng = np.random.default_rng([spec.seed, index // len(axes), variants.index(variant), repeat])
        wheels = ("FL",) if "dyno" in man else WHEELS
        cell_id = f"{man}__{case}"
        if len(variants) > 1:
            cell_id += f"__{variant}"
        if spec.repeats > 1:
            cell_id += f"__r{repeat}"
        d = run / "cells" / cell_id
        d.mkdir()
        failed = (man, case) in spec.failed
        status = {
            "cell_id": cell_id,
            "manoeuvre": man,
            "case": case,
            "kind": kind,
            "state": "failed" if failed else "done",
            "error": f"FMU error in {spec.model_name}: step failed" if failed else None,
            "wall_time_s": 1.25,
        }
        if spec.variants:
            status["variant"] = variant
        if spec.repeats > 1:
            status["repeat"] = repeat
        (d / "status.json").write_text(json.dumps(status), encoding="utf-8")
        if failed:
            continue
        cols: dict[str, np.ndarray] = {"t": t}
        true, errs = {}, spec.cell_errors.get((man, case), {})
        for j, w in enumerate(wheels):
            true[w] = _true_fx(t, j, spec.t_step)
            cols[f"fx_true_{w}"] = true[w]
            cols[f"U_{w}"] = np.full_like(t, 100.0)
            cols[f"i_{w}"] = np.full_like(t, 10.0)
            cols[f"w_{w}"] = np.full_like(t, 40.0)
        for meth in methods:
            bias, sigma = errs.get(meth, spec.errors[meth])
            est = {w: true[w] + bias + sigma * rng.standard_normal(t.size) for w in wheels}
            for w in wheels:
                cols[f"fx_{meth}_{w}"] = est[w]
            if kind == "validation":
                metric_rows += [
                    dict(r, variant=variant, repeat=repeat) for r in _metrics_rows(man, case, meth, wheels, true, est)
                ]
        pd.DataFrame(cols).to_parquet(d / "traces.parquet", index=False)
        if kind == "identification":
            tt = t[::50]
            a = 0.995 - 0.002 * tt / tt[-1]  # slowly drifting true eigenvalue
            for meth in ("cffsir", "csir"):
                if meth not in methods:
                    continue
                off = 0.0005 if meth == "cffsir" else 0.0015
                for k, base in enumerate((a, a - 0.05)):
                    ident_rows.append(
                        pd.DataFrame(
                            {
                                "cell_id": cell_id,
                                "t": tt,
                                "method": meth,
                                "wheel": "FL",
                                "k": k,
                                "eig_re": base + off,
                                "eig_im": 0.0,
                                "true_re": base,
                                "true_im": 0.0,
                            }
                        )
                    )
                err = off * np.sqrt(2.0)
                metric_rows += [
                    dict(
                        manoeuvre=man,
                        case=case,
                        method=meth,
                        wheel=w,
                        metric="eig_err",
                        value=err,
                        unit="-",
                        variant=variant,
                        repeat=repeat,
                    )
                    for w in ("FL", "mean")
                ]
    columns = ["manoeuvre", "case", "method", "wheel", "metric", "value", "unit"]
    if spec.variants:
        columns.insert(2, "variant")
    if spec.repeats > 1:
        columns.append("repeat")
    metrics = pd.DataFrame(metric_rows, columns=columns)
    metrics.to_csv(run / "metrics.csv", index=False)
    metrics.to_parquet(run / "metrics.parquet", index=False)
    if ident_rows:
        pd.concat(ident_rows, ignore_index=True).to_parquet(run / "identification.parquet", index=False)
    meta = {
        "git": {"commit": "0123456789abcdef0123456789abcdef01234567", "dirty": False},
        "versions": {"fxbench": "0.1.0", "python": "3.11", "numpy": np.__version__},
        "fmus": {
            plant: {
                "path": f"fmu/{plant}.fmu",
                "signals": None,
                "modelica_sha256": spec.plant_hash,
                "fmu_sha256": "ab" * 32,
            }
            for plant in (spec.model_name, "ChassisDynamometer")
        },
        "seeds": {
            "campaign": spec.campaign_seed,
            **{
                f"{man}__{case}": 1000 + i for i, (man, case) in enumerate((m, c) for m, _ in cells for c in spec.cases)
            },
        },
        "tuning": {
            "procedure": "grid search on identification data only (fixture)",
            "budget": 2,
            "metric": "rmse",
            "chosen": {
                case: {m: {"chosen": {"window": 500, "beta": 0.995}, "score": 1.5, "points": 2} for m in methods}
                for case in spec.cases
            },
        },
        "start_time": "2026-12-14T12:00:00Z",
        "end_time": "2026-12-14T12:00:30Z",
        "wall_time_s": 30.0,
        "methods": methods,
        **method_display(methods),  # what the campaign records for the report
    }
    (run / "metadata.json").write_text(json.dumps(meta, indent=2), encoding="utf-8")
    config = (
        "# synthetic fixture configuration (test data)\n[campaign]\n"
        f"name = {json.dumps('fixture ' + MARKUP)}\n"
        f"methods = {json.dumps(methods)}\n"
        f"seed = {spec.campaign_seed}\n"
        + (f"repeats = {spec.repeats}\n" if spec.repeats > 1 else "")
        + (f"variants = {json.dumps(list(spec.variants))}\n" if spec.variants else "")
        + spec.criteria_toml
    )
    (run / "config.toml").write_text(config, encoding="utf-8")
    return run
