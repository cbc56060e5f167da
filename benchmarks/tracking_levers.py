"""Identifier levers on the eigenvalue error, measured on a finished run's identification and
tracking traces (docs/findings.md, "Tracking time-varying parameters").

    python benchmarks/tracking_levers.py RUN_DIR [--repeats N]

For every identification cell (nominal plant) and tracking cell of the run, every recursive
method is identified again over the cell's whole record with its chosen hyperparameters (from
the identification cell of the same case and repeat), then with one lever changed at a time,
and ``eig_err`` against the plant's true eigenvalues is printed: the mean over the repeats and
its 95 % interval per manoeuvre, case, method and lever; on the tracking runs with a step and a
stationary stretch (``[tracking]`` of the scenario) also ``track_delay`` [s] and
``track_spread`` [-]. Levers: the common prefilter (as the tuner chose it; 10 Hz; 40 Hz;
none), the bias-compensated structured extraction without prefilter (``noise_std =
"from_data"``, subspace methods), excitation-aware updating (``info_cond_max`` 1e3, 1e5:
subspace methods), directional forgetting (rls, with the chosen prefilter and without), the
force alignment, the update interval, the memory (ten
times shorter / longer) and AFF's threshold. The run needs the traces of every repeat
(``[campaign] traces = "all"``). Nothing here feeds back into a campaign: it measures what a
lever would do.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from finished_run_args import finished_run_parser  # noqa: E402

from estimators.edwm import EDWMParams  # noqa: E402
from testbench.campaign.identification import measured_data  # noqa: E402
from testbench.campaign.methods import fit_identification, split_hyper  # noqa: E402
from testbench.campaign.tracking import true_eigenvalues  # noqa: E402
from testbench.scenarios import load_scenario  # noqa: E402
from testbench.sim.metrics import eigenvalue_error  # noqa: E402
from testbench.sim.tracking_metrics import track_delay_censored, track_spread, tracked_eigenvalue  # noqa: E402

METHODS = ("cffsir", "csir", "aff", "rls", "riv")
SUBSPACE = ("cffsir", "csir", "aff")


def levers(method: str, base: dict) -> dict[str, dict]:
    """Lever name -> identifier keywords (the chosen ones with one change)."""
    out = {"chosen": dict(base)}
    raw = {k: v for k, v in base.items() if k != "prefilter"}
    out["prefilter 10 Hz"] = {**base, "prefilter": 10.0}
    out["prefilter 40 Hz"] = {**base, "prefilter": 40.0}
    out["no prefilter"] = dict(raw)
    if method in SUBSPACE:
        # errors in variables: the noise moments subtracted (white noise: no prefilter)
        out["bias compensation"] = {**raw, "noise_std": "from_data"}
        # excitation-aware updating: no new model while the window's normal matrix is
        # worse conditioned than this
        out["info cond 1e3"] = {**base, "info_cond_max": 1e3}
        out["info cond 1e5"] = {**base, "info_cond_max": 1e5}
    if method == "rls":  # forget only along the excited direction
        out["directional forgetting"] = {**base, "forgetting": "directional"}
        out["directional without prefilter"] = {**raw, "forgetting": "directional"}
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
    """``eig_err`` of ``method`` with identifier keywords ``kw`` over the cell's record."""
    return cell_metrics(traces, method, kw, truth, every, {})["eig_err"]


def cell_metrics(
    traces: pd.DataFrame, method: str, kw: dict, truth: np.ndarray, every: int, tracking: dict
) -> dict[str, float]:
    """``eig_err`` and, per the scenario's ``tracking`` table, ``track_delay`` [s] and
    ``track_spread`` [-] of ``method`` with identifier keywords ``kw`` over the cell's record
    (NaN: not defined; a delay that is right-censored, not settled by the end of the run)."""
    idx = np.arange(every - 1, len(traces), every)
    t = traces["t"].to_numpy()[idx]
    scored = traces["scored"].to_numpy(dtype=bool)[idx]
    est = fit_identification(method, measured_data(traces), 1e-3, kw).eigenvalue_track[idx]
    direct = np.abs(est[:, 0] - truth[:, 0]) + np.abs(est[:, 1] - truth[:, 1])
    swapped = np.abs(est[:, 1] - truth[:, 0]) + np.abs(est[:, 0] - truth[:, 1])
    est = np.where((swapped < direct)[:, None], est[:, ::-1], est)
    ok = scored & np.all(np.isfinite(est), axis=1)
    out = {
        "eig_err": eigenvalue_error(est[ok], truth[ok]) if ok.any() else float("nan"),
        "track_delay": float("nan"),
        "track_spread": float("nan"),
    }
    if tracking.get("eigenvalue"):
        e, tv = tracked_eigenvalue(est, truth, tracking["eigenvalue"])
        if tracking.get("step_time") is not None:
            d, censored = track_delay_censored(t, e, tv, tracking["step_time"])
            out["track_delay"] = float("nan") if censored else float(d)  # NaN: not settled
        if tracking.get("stationary") is not None:
            sp = track_spread(t, e, tv, *tracking["stationary"])
            out["track_spread"] = float("nan") if sp is None else float(sp)
    return out


def main(argv: list[str] | None = None) -> None:
    ap = finished_run_parser(__doc__)
    ap.add_argument("--csv", type=Path, default=None, help="also write every row to this CSV")
    ap.add_argument("--levers", default=None, help="comma-separated lever names to run (default: all)")
    a = ap.parse_args(argv)
    meta = json.loads((a.run_dir / "metadata.json").read_text())
    chosen = meta["tuning"]["chosen"]
    rows = []
    for cell in sorted((a.run_dir / "cells").iterdir()):
        st = json.loads((cell / "status.json").read_text())
        if st["state"] != "done" or st.get("variant", "nominal") != "nominal" or st["repeat"] >= a.repeats:
            continue
        if st["kind"] not in ("identification", "tracking") or st["case"] not in a.cases:
            continue
        key = next(
            k
            for k in chosen
            if k.startswith(st["case"])
            and (f"r{st['repeat']}" in k.split("__") or "__r" not in k)
            and "deviated" not in k
        )
        if not (cell / "traces.parquet").exists():
            print(f'{cell.name}: no traces (run with [campaign] traces = "all")', file=sys.stderr)
            continue
        traces = pd.read_parquet(cell / "traces.parquet")
        tracking = dict(load_scenario(st["manoeuvre"]).tracking) if st["kind"] == "tracking" else {}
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
                if a.levers is not None and lever not in a.levers.split(","):
                    continue
                try:
                    res = cell_metrics(traces, m, kw, truth, every, tracking)
                except Exception as exc:  # a lever that breaks the fit is reported as NaN
                    print(f"{cell.name} {m} {lever}: {type(exc).__name__}: {exc}", file=sys.stderr)
                    res = {"eig_err": float("nan"), "track_delay": float("nan"), "track_spread": float("nan")}
                rows.append(
                    {
                        "manoeuvre": st["manoeuvre"],
                        "case": st["case"],
                        "repeat": st["repeat"],
                        "method": m,
                        "lever": lever,
                        **res,
                    }
                )
        print(f"done {cell.name}", file=sys.stderr)
    df = pd.DataFrame(rows)
    if a.csv is not None:
        df.to_csv(a.csv, index=False)
    for metric in ("eig_err", "track_delay", "track_spread"):
        sub = df[np.isfinite(df[metric].to_numpy(dtype=float))]
        if sub.empty:
            continue
        table = sub.groupby(["manoeuvre", "case", "method", "lever"], sort=False)[metric].agg(_mean_ci).unstack("lever")
        print(f"\n{metric}: mean over the repeats [95 % interval]")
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
