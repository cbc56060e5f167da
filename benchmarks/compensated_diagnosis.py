"""Why the bias-compensated identified models give a worse Fx estimate with noise than the
prefiltered ones, while the datasheet model gives the best (docs/findings.md section 7, "Why the
compensated model loses the force").

    python benchmarks/compensated_diagnosis.py PLAIN_RUN COMPENSATED_RUN [OTHER_RUN ...]
        [--repeats N] [--cases clean,noise,interference] [--replay]

Each RUN is a finished run directory of the same campaign seed (the default campaign and, for
example, ``benchmarks/compensated_campaign.toml``); the first is the reference "plain" run.
From every identification cell (nominal plant) it reads the winning identified model of each
identified method (``tuning.json``: ``model``) and the tuner's choices, and prints per case and
method over the repeats (mean and standard deviation, so bias and spread are told apart):

* every entry of ``A``, ``B_U`` and the force column ``D`` over the plant's exact ZOH model at the
  training runs' mean winding resistance (the reference ``tuning.json`` records);
* the ratios that set a slow observer's steady-state force estimate from the wheel-speed row,
  ``a_wi / d_w`` (~ ``-Kt / r``), ``(1 - a_ww) / d_w`` (~ ``-b / r``) and ``b_wU / d_w``, over the
  plant's;
* the eigenvalue error and the tuner's choices (memory, pole bandwidth, ``kp_scale``).

With ``--replay`` (the validation cells' traces of the second run are needed: ``traces =
"all"``) the improved PIO is run on each validation cell's measured signals with one set of gains
(the ones ``pio_model`` chose in that identification cell) on the reference model, on each
run's identified model, and on hybrids (the second run's electrical row with the first run's
wheel-speed row; the reference's electrical row with the second run's), and the mean absolute
Fx error [N] against the true force is printed. Nothing here
feeds back into a campaign.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from estimators.edwm import discretize  # noqa: E402
from estimators.interface import ModelBasedEstimator  # noqa: E402
from estimators.observer import PIObserver  # noqa: E402
from testbench.campaign.methods import nominal_params  # noqa: E402
from testbench.scenarios import load_scenario  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
METHODS = ("cffsir", "csir", "aff", "rls", "riv")
ENTRIES = ("a_ii", "a_iw", "a_wi", "a_ww", "b_iU", "b_wU", "d_i", "d_w")
VALIDATION = ("dyno_valid", "jturn", "sine_steer")


def reference_model(R: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The plant's exact ZOH model ``(Ad, Bd_U, Dd)`` at winding resistance ``R`` [Ohm]."""
    scen = load_scenario("dyno_ident")
    p = nominal_params(ROOT / "fmu" / "ChassisDynamometer.fmu", scen.plant_parameters)
    d = discretize(p.with_R(R), scen.dt)
    return np.asarray(d.Ad, dtype=float), np.ravel(d.Bd).astype(float), np.ravel(d.Dd).astype(float)


def entries(A: np.ndarray, B: np.ndarray, D: np.ndarray) -> dict[str, float]:
    """The eight model entries and the wheel-speed row's steady-state ratios."""
    e = {k: float(v) for k, v in zip(ENTRIES, (A[0, 0], A[0, 1], A[1, 0], A[1, 1], B[0], B[1], D[0], D[1]))}
    e["a_wi/d_w"] = A[1, 0] / D[1]
    e["(1-a_ww)/d_w"] = (1.0 - A[1, 1]) / D[1]
    e["b_wU/d_w"] = B[1] / D[1]
    return e


def knobs(chosen: dict) -> dict[str, float]:
    """The tuner's choices: memory [s] or window [columns], pole bandwidth [rad/s], kp_scale."""
    out = {"bandwidth": float(-np.real(chosen["poles"][0])), "kp_scale": float(chosen.get("kp_scale", np.nan))}
    if "beta" in chosen:
        out["memory_s"] = 1e-3 / (1.0 - chosen["beta"]) if chosen["beta"] < 1.0 else np.inf
    if chosen.get("window") is not None and "beta" not in chosen:
        out["window"] = float(chosen["window"])
    return out


def cell_dir(run: Path, manoeuvre: str, case: str, repeat: int) -> Path:
    """A cell of the nominal plant (named without the variant in a run of one variant)."""
    d = run / "cells" / f"{manoeuvre}__{case}__nominal__r{repeat}"
    return d if d.exists() else run / "cells" / f"{manoeuvre}__{case}__r{repeat}"


def cell_rows(run: Path, label: str, case: str, repeat: int) -> list[dict]:
    """One row per identified method of an identification cell: entries over the reference."""
    d = cell_dir(run, "dyno_ident", case, repeat)
    if not (d / "tuning.json").exists():
        return []
    tun = json.loads((d / "tuning.json").read_text())
    rows = []
    for m in METHODS:
        rec = tun.get(m)
        if not rec or rec.get("model") is None:
            continue
        R = rec["quality"]["reference_R"]["mean"]
        Ar, Br, Dr = reference_model(R)
        ref = entries(Ar, Br, Dr)
        A = np.array(rec["model"]["A"])
        got = entries(A, np.array(rec["model"]["B_U"]), np.array(rec["model"]["B_Fx"]))
        row = {"run": label, "case": case, "repeat": repeat, "method": m}
        row.update({k: got[k] / ref[k] for k in got})
        ev = np.sort(np.linalg.eigvals(A).real)
        evr = np.sort(np.linalg.eigvals(Ar).real)
        row["eig_el"], row["eig_mech"] = ev[0], ev[1]
        row["eig_el_true"], row["eig_mech_true"] = evr[0], evr[1]
        row.update(knobs(rec["chosen"]))
        rows.append(row)
    return rows


def replay(traces: pd.DataFrame, wheels: list[str], model: tuple, gains: dict) -> float:
    """Mean absolute Fx error [N] (scored samples, mean over the wheels) of the improved PIO
    with ``gains`` on ``model`` run over a validation cell's measured signals."""
    scored = traces["scored"].to_numpy(dtype=bool)
    errs = []
    for w in wheels:
        obs = PIObserver(*model, 1e-3, improved=True, poles=gains["poles"], kp_scale=gains["kp_scale"])
        est = ModelBasedEstimator(obs, "replay")
        U, i, om = (traces[f"{c}_{w}"].to_numpy().tolist() for c in ("U", "i", "w"))
        fx = np.array([est.update(a, b, c) for a, b, c in zip(U, i, om)])
        errs.append(np.mean(np.abs(fx - traces[f"fx_true_{w}"].to_numpy())[scored]))
    return float(np.mean(errs))


def _models(run: Path, case: str, repeat: int) -> tuple[dict, dict, tuple]:
    d = cell_dir(run, "dyno_ident", case, repeat)
    tun = json.loads((d / "tuning.json").read_text())
    out = {}
    for m in METHODS:
        rec = tun.get(m)
        if rec and rec.get("model") is not None:
            out[m] = (np.array(rec["model"]["A"]), np.array(rec["model"]["B_U"]), np.array(rec["model"]["B_Fx"]))
    R = next(iter(tun[m]["quality"]["reference_R"]["mean"] for m in out))
    return out, tun["pio_model"]["chosen"], reference_model(R)


def hybrid(el: tuple, mech: tuple) -> tuple:
    """The electrical row (current equation) of ``el`` with the wheel-speed row of ``mech``."""
    A = np.vstack([el[0][0], mech[0][1]])
    B = np.array([el[1][0], mech[1][1]])
    D = np.array([el[2][0], mech[2][1]])
    return A, B, D


def replay_table(runs: list[Path], labels: list[str], cases: list[str], repeats: int) -> pd.DataFrame:
    """Fx MAE of the replays (module docstring), one row per validation cell and model."""
    rows = []
    data_run = runs[1]
    for case in cases:
        for r in range(repeats):
            try:
                per = [_models(run, case, r) for run in runs]
            except FileNotFoundError:
                continue
            gains = per[0][1]
            ref = per[0][2]
            cand = {"reference": ref}
            for lab, (mods, _, _) in zip(labels, per):
                for m, mod in mods.items():
                    cand[f"{lab}:{m}"] = mod
            for m in ("cffsir", "csir", "aff"):
                if m in per[0][0] and m in per[1][0]:
                    # the improved PIO reads Fx from the wheel-speed row only: a hybrid gives
                    # the Fx of the run its wheel-speed row comes from
                    cand[f"{labels[1]} el + {labels[0]} mech:{m}"] = hybrid(per[1][0][m], per[0][0][m])
                    cand[f"reference el + {labels[1]} mech:{m}"] = hybrid(ref, per[1][0][m])
            for man in VALIDATION:
                p = cell_dir(data_run, man, case, r) / "traces.parquet"
                if not p.exists():
                    continue
                tr = pd.read_parquet(p)
                wheels = sorted({c[len("fx_true_") :] for c in tr.columns if c.startswith("fx_true_")})
                for name, mod in cand.items():
                    rows.append(
                        {
                            "case": case,
                            "repeat": r,
                            "manoeuvre": man,
                            "model": name,
                            "mae": replay(tr, wheels, mod, gains),
                        }
                    )
            print(f"replayed {case} r{r}", file=sys.stderr)
    return pd.DataFrame(rows)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", type=Path, nargs="+")
    ap.add_argument("--labels", default=None, help="comma-separated labels of the runs (default plain,comp,...)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--cases", default="clean,noise,interference")
    ap.add_argument("--replay", action="store_true")
    ap.add_argument("--csv", type=Path, default=None, help="also write the entry rows to this CSV")
    a = ap.parse_args(argv)
    labels = a.labels.split(",") if a.labels else ["plain", "comp"] + [f"run{k}" for k in range(2, len(a.runs))]
    cases = a.cases.split(",")
    rows = [
        row
        for lab, run in zip(labels, a.runs)
        for case in cases
        for r in range(a.repeats)
        for row in cell_rows(run, lab, case, r)
    ]
    df = pd.DataFrame(rows)
    if a.csv is not None:
        df.to_csv(a.csv, index=False)
    cols = [
        *ENTRIES,
        "a_wi/d_w",
        "(1-a_ww)/d_w",
        "b_wU/d_w",
        "eig_el",
        "eig_el_true",
        "eig_mech",
        "bandwidth",
        "kp_scale",
        "memory_s",
        "window",
    ]
    cols = [c for c in cols if c in df.columns]
    with pd.option_context("display.width", 250, "display.max_columns", 40, "display.precision", 4):
        print("model entries over the plant's (mean over the repeats)")
        print(df.groupby(["case", "method", "run"])[cols].mean().to_string())
        print("\nstandard deviation over the repeats")
        print(df.groupby(["case", "method", "run"])[cols].std().to_string())
    if a.replay:
        rep = replay_table(a.runs, labels, cases, a.repeats)
        if a.csv is not None:
            rep.to_csv(a.csv.with_name(a.csv.stem + "_replay.csv"), index=False)
        with pd.option_context("display.width", 250, "display.max_rows", 500, "display.precision", 4):
            print("\nFx MAE [N] of the improved PIO with pio_model's gains, mean over the repeats")
            print(rep.groupby(["case", "manoeuvre", "model"])["mae"].mean().unstack("manoeuvre").to_string())


if __name__ == "__main__":
    main()
