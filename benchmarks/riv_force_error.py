"""Why RIV's force error is large with noise: its identified wheel-speed row against the truth,
and the part of its Fx error the winding's resistance change explains (docs/findings.md,
section 7, "RIV's force error with noise").

    python benchmarks/riv_force_error.py RUN_DIR [--case noise] [--variant nominal]

From a finished run of the default campaign (or any run with ``riv`` and ``rls``):

1. per repeat, from the identification cell's ``tuning.json`` (the winning model of each
   method): the wheel-speed row of the identified discrete model (``a21, a22`` of ``A``, the
   voltage coefficient ``b2`` and the force coefficient ``Dw``) against the exact ZOH model of
   the nominal EDWM, the chosen memory, the identified model's spectral radius and the largest
   modulus of the observer's error eigenvalues with the chosen poles and ``kp_scale``, with the
   mean abs Fx error of that repeat on every validation manoeuvre (``metrics.csv``);
2. on every validation cell whose traces the run kept (repeat 0 by default), the force error
   the observer must make when the identified wheel-speed row differs from the plant's: the
   mismatch ``(row_true(R(t)) - row) . [i, w, U, Fx] / Dw`` evaluated on the true signals, and
   its part driven by the resistance change alone, ``(b2_true - b2) (R(t) - R_ident) i / Dw``
   (``R_ident`` the training runs' mean resistance), each against the observed error (mean
   abs [N] and the correlation of the two after 500 ms smoothing).

The plant's wheel-speed row at R(t) uses the nominal EDWM parameters (exact for the nominal
variant). Prints tables; writes nothing.
"""

from __future__ import annotations

import argparse
import ast
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from estimators.edwm import EDWMParams, discretize  # noqa: E402
from estimators.observer import PIObserver  # noqa: E402

TS = 1e-3
METHODS = ("riv", "rls")


def _quality(rec: dict) -> dict:
    q = rec.get("quality") or {}
    return ast.literal_eval(q) if isinstance(q, str) else q


def _reference_R(q: dict) -> float:
    """The training runs' mean resistance recorded with the identification quality [Ohm]."""
    r = q.get("reference_R")
    if isinstance(r, dict):
        return float(r["mean"])
    if isinstance(r, (list, tuple)):
        return float(r[0])
    if r is None:
        raise ValueError("tuning.json quality has no reference_R (a run from before it)")
    return float(r)


def per_repeat(run: Path, case: str, variant: str) -> pd.DataFrame:
    """Step 1 of the module docstring."""
    m = pd.read_csv(run / "metrics.csv")
    m = m[(m["metric"] == "mae") & (m["wheel"] == "mean") & (m["case"] == case) & (m["variant"] == variant)]
    d0 = discretize(EDWMParams(), TS)
    rows = []
    for cell in sorted((run / "cells").glob(f"*__{case}__{variant}__r*")):
        tj = cell / "tuning.json"
        if not tj.exists():
            continue
        rep = int(cell.name.rsplit("__r", 1)[1])
        tuning = json.loads(tj.read_text())
        for meth in METHODS:
            rec = tuning.get(meth)
            if not rec or not rec.get("model"):
                continue
            mod, ch = rec["model"], rec["chosen"]
            A, Bu, D = np.array(mod["A"]), np.array(mod["B_U"]), np.array(mod["B_Fx"])
            obs = PIObserver(A, Bu, D, TS, improved=True, poles=ch["poles"], kp_scale=ch["kp_scale"])
            row = {
                "repeat": rep,
                "method": meth,
                "a21": A[1, 0],
                "a22": A[1, 1],
                "b2": Bu[1],
                "Dw": D[1],
                "memory_s": rec.get("chosen_knobs", {}).get("memory_time"),
                "rho_A": float(max(abs(np.linalg.eigvals(A)))),
                "rho_observer": float(max(abs(obs.error_eigenvalues()))),
            }
            for man in sorted(set(m["manoeuvre"])):
                v = m[(m["manoeuvre"] == man) & (m["repeat"] == rep) & (m["method"] == meth)]["value"]
                row[f"mae_{man}"] = float(v.iloc[0]) if len(v) else np.nan
            rows.append(row)
    truth = {"repeat": -1, "method": "truth", "a21": d0.Ad[1, 0], "a22": d0.Ad[1, 1]}
    truth.update(b2=d0.Bd[1, 0], Dw=d0.Dd[1, 0])
    return pd.DataFrame([truth, *rows])


def decomposition(run: Path, case: str, variant: str) -> pd.DataFrame:
    """Step 2 of the module docstring, on every validation cell with traces."""
    p = EDWMParams()
    kernel = np.ones(500) / 500
    rows = []
    for cell in sorted((run / "cells").glob(f"*__{case}__{variant}__r*")):
        tr_path = cell / "traces.parquet"
        man, _, _, rep = cell.name.split("__")
        if man.endswith("_ident") or not tr_path.exists():
            continue
        idents = list((run / "cells").glob(f"*_ident__{case}__{variant}__{rep}"))
        if not idents:
            continue
        tuning = json.loads((idents[0] / "tuning.json").read_text())
        t = pd.read_parquet(tr_path)
        if "R_FL" not in t or "fx_riv_FL" not in t:
            continue
        R = t["R_FL"].to_numpy()
        grid = np.linspace(R.min(), R.max(), 40) if R.max() > R.min() else np.array([R.min(), R.min() + 1e-9])
        tab = np.array(
            [np.r_[d.Ad[1], d.Bd[1, 0], d.Dd[1, 0]] for d in (discretize(replace(p, R=float(Rg)), TS) for Rg in grid)]
        )
        row_true = np.array([np.interp(R, grid, tab[:, k]) for k in range(4)]).T
        x = np.c_[t["i_true_FL"], t["w_true_FL"], t["U_true_FL"], t["fx_true_FL"]]
        for meth in METHODS:
            rec = tuning.get(meth)
            if not rec or not rec.get("model") or f"fx_{meth}_FL" not in t:
                continue
            mod = rec["model"]
            row = np.r_[np.array(mod["A"])[1], mod["B_U"][1], mod["B_Fx"][1]]
            Dw = row[3]
            mismatch = np.sum((row_true - row) * x, axis=1) / Dw
            by_R = (row_true[:, 2] - row[2]) * (R - _reference_R(_quality(rec))) * x[:, 0] / Dw
            observed = (t[f"fx_{meth}_FL"] - t["fx_true_FL"]).to_numpy()
            sm = [np.convolve(v, kernel, "same") for v in (observed, mismatch, by_R)]
            rows.append(
                {
                    "manoeuvre": man,
                    "repeat": int(rep[1:]),
                    "method": meth,
                    "observed_N": float(np.mean(np.abs(observed))),
                    "row_mismatch_N": float(np.mean(np.abs(mismatch))),
                    "corr_mismatch": float(np.corrcoef(sm[0], sm[1])[0, 1]),
                    "by_R_N": float(np.mean(np.abs(by_R))),
                    "corr_by_R": float(np.corrcoef(sm[0], sm[2])[0, 1]),
                    "observed_minus_by_R_N": float(np.mean(np.abs(observed - by_R))),
                }
            )
    return pd.DataFrame(rows)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("--case", default="noise")
    ap.add_argument("--variant", default="nominal")
    a = ap.parse_args(argv)
    fmt = {"float_format": lambda v: f"{v:.4g}"}
    with pd.option_context("display.width", 250, "display.max_columns", 30):
        print(f"identified wheel-speed rows, {a.case}, {a.variant} (repeat -1: the nominal plant's ZOH model)")
        print(per_repeat(a.run, a.case, a.variant).to_string(index=False, **fmt))
        dec = decomposition(a.run, a.case, a.variant)
        if not dec.empty:
            print("\nforce error explained by the wheel-speed row's mismatch (cells with traces)")
            print(dec.to_string(index=False, **fmt))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
