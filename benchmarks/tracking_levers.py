"""Identifier levers on the eigenvalue error, measured on a finished run's identification and
tracking traces (docs/findings.md, "Tracking time-varying parameters").

    python benchmarks/tracking_levers.py RUN_DIR [--repeats N]

For every identification cell (nominal plant) and tracking cell of the run, every recursive
method is identified again over the cell's whole record with its chosen hyperparameters (from
the identification cell of the same case and repeat), then with one lever changed at a time,
and ``eig_err`` against the plant's true eigenvalues is printed: the mean over the repeats and
its 95 % interval per manoeuvre, case, method and lever. Levers: the common prefilter (10 Hz chosen; 40 Hz; none),
the force alignment, the update interval, the memory (ten times shorter / longer) and AFF's
threshold. Nothing
here feeds back into a campaign: it measures what a lever would do.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from estimators.edwm import EDWMParams  # noqa: E402
from testbench.campaign.identification import measured_data  # noqa: E402
from testbench.campaign.methods import fit_identification, split_hyper  # noqa: E402
from testbench.campaign.tracking import true_eigenvalues  # noqa: E402
from testbench.sim.metrics import eigenvalue_error  # noqa: E402

METHODS = ("cffsir", "csir", "aff", "rls", "riv")


def levers(method: str, base: dict) -> dict[str, dict]:
    """Lever name -> identifier keywords (the chosen ones with one change)."""
    out = {"chosen": dict(base)}
    if "prefilter" in base or method != "riv":
        out["prefilter 40 Hz"] = {**base, "prefilter": 40.0}
        out["no prefilter"] = {k: v for k, v in base.items() if k != "prefilter"}
    if method == "riv":
        out["prefilter 10 Hz"] = {**base, "prefilter": 10.0}
    out["fx zoh"] = {**base, "fx_alignment": "zoh"}
    out["update every 1"] = {**base, "update_every": 1}
    if "beta" in base and base["beta"] < 1.0:
        tau = 1.0 / (1.0 - base["beta"])
        out["memory x0.1"] = {**base, "beta": 1.0 - 10.0 / tau}
        out["memory x10"] = {**base, "beta": 1.0 - 0.1 / tau}
    if method == "aff":  # the adaptive factor's threshold kappa (default 10)
        out["aff threshold 3"] = {**base, "aff_threshold": 3.0}
        out["aff threshold 30"] = {**base, "aff_threshold": 30.0}
    if method == "csir":
        out["memory x0.1"] = {**base, "window": max(50, base["window"] // 10)}
        out["memory x10"] = {**base, "window": base["window"] * 10}
    return out


def cell_error(traces: pd.DataFrame, method: str, kw: dict, truth: np.ndarray, every: int) -> float:
    idx = np.arange(every - 1, len(traces), every)
    scored = traces["scored"].to_numpy(dtype=bool)[idx]
    est = fit_identification(method, measured_data(traces), 1e-3, kw).eigenvalue_track[idx]
    ok = scored & np.all(np.isfinite(est), axis=1)
    return eigenvalue_error(est[ok], truth[ok]) if ok.any() else float("nan")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--cases", default="clean,noise,interference")
    a = ap.parse_args(argv)
    meta = json.loads((a.run_dir / "metadata.json").read_text())
    chosen = meta["tuning"]["chosen"]
    rows = []
    for cell in sorted((a.run_dir / "cells").iterdir()):
        st = json.loads((cell / "status.json").read_text())
        if st["state"] != "done" or st.get("variant", "nominal") != "nominal" or st["repeat"] >= a.repeats:
            continue
        if st["kind"] not in ("identification", "tracking") or st["case"] not in a.cases.split(","):
            continue
        key = next(
            k
            for k in chosen
            if k.startswith(st["case"])
            and (f"r{st['repeat']}" in k.split("__") or "__r" not in k)
            and "deviated" not in k
        )
        traces = pd.read_parquet(cell / "traces.parquet")
        every = 10
        idx = np.arange(every - 1, len(traces), every)
        truth = true_eigenvalues(
            EDWMParams(),
            1e-3,
            traces["t"].to_numpy()[idx],
            traces["R_FL"].to_numpy()[idx],
            st.get("plant_parameters", {}),
        )
        for m in METHODS:
            if m not in chosen[key] or chosen[key][m].get("chosen") is None:
                continue
            base = split_hyper(m, chosen[key][m]["chosen"])[0]
            for lever, kw in levers(m, base).items():
                try:
                    err = cell_error(traces, m, kw, truth, every)
                except Exception as exc:  # a lever that breaks the fit is reported as NaN
                    print(f"{cell.name} {m} {lever}: {type(exc).__name__}: {exc}", file=sys.stderr)
                    err = float("nan")
                rows.append(
                    {
                        "manoeuvre": st["manoeuvre"],
                        "case": st["case"],
                        "repeat": st["repeat"],
                        "method": m,
                        "lever": lever,
                        "eig_err": err,
                    }
                )
        print(f"done {cell.name}", file=sys.stderr)
    df = pd.DataFrame(rows)
    table = df.groupby(["manoeuvre", "case", "method", "lever"], sort=False)["eig_err"].agg(_mean_ci).unstack("lever")
    with pd.option_context("display.width", 250, "display.max_columns", 20, "display.max_colwidth", 40):
        print(table.to_string())


def _mean_ci(values: pd.Series) -> str:
    """Mean and 95 % Student t interval over the repeats, as text."""
    from scipy import stats

    v = values.to_numpy(dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return "NaN"
    if v.size == 1:
        return f"{v[0]:.3g}"
    h = stats.t.ppf(0.975, v.size - 1) * v.std(ddof=1) / np.sqrt(v.size)
    return f"{v.mean():.3g} [{max(0.0, v.mean() - h):.3g}, {v.mean() + h:.3g}]"


if __name__ == "__main__":
    main()
