"""The EDWM's continuous-time grey-box fit as a lever on ``eig_err`` (issue 18, item 4;
docs/findings.md section 7).

    python benchmarks/greybox_eigs.py RUN_DIR [--repeats N] [--window S]

RUN_DIR: a run of the default campaign with every cell's traces kept (``[campaign] traces =
"all"``). For every identification cell (nominal plant) and tracking cell of the run, per case
and repeat:

* ``greybox``: :func:`estimators.greybox.fit_greybox` (the six entries of the continuous
  structure, zero pattern imposed, one-step prediction error of the exact ZOH model) on the
  identification cell's training runs, as measured (its held-out run left out); one constant
  model, scored on the identification run itself and on the tracking runs of the same case and
  repeat (a model fitted once, as the frozen datasheet model is given once);
* ``greybox_win``: the same fit over the last ``--window`` seconds (default 2 s) of the run
  itself, refitted every 0.5 s from the previous solution (a sliding-window grey-box tracker);

and prints their ``eig_err`` (the mean distance of the discrete eigenvalues from the plant's
true ones, at the times and over the scored samples of the run's identification.parquet) with
a 95 % interval over the repeats, next to the run's own ``eig_err`` of ``pio_model`` (frozen),
``pio_adapt``, ``cffsir``, ``csir``, ``aff``, ``rls`` and ``riv`` (its metrics.csv).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from estimators.edwm import EDWMParams  # noqa: E402
from estimators.greybox import entries_of, fit_greybox  # noqa: E402
from testbench.campaign.identification import measured_data  # noqa: E402
from testbench.report.intervals import mean_interval  # noqa: E402
from testbench.sim.metrics import eigenvalue_error  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RUNS = ("dyno_ident", "track_heat", "track_step", "track_periodic")
THEIRS = ("pio_model", "pio_adapt", "cffsir", "csir", "aff", "rls", "riv")
REFIT_S = 0.5


def _truth(ident: pd.DataFrame, cell: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Times [s], true eigenvalue pairs (T, 2) and scored flags of one cell's tracks."""
    d = ident[(ident.cell_id == cell) & (ident.method == "pio_model")].sort_values(["t", "k"])
    t = d.t.to_numpy()[::2]
    true = (d.true_re.to_numpy() + 1j * d.true_im.to_numpy()).reshape(-1, 2)
    return t, true, d.scored.to_numpy(dtype=bool)[::2]


def _window_track(data: dict, t_eval: np.ndarray, Ts: float, window: float, prior: EDWMParams) -> np.ndarray:
    """Eigenvalues at ``t_eval`` of the sliding-window grey-box fit (NaN before the first)."""
    n = len(data["U"])
    w = int(round(window / Ts))
    step = int(round(REFIT_S / Ts))
    out = np.full((t_eval.size, 2), np.nan, dtype=complex)
    theta = entries_of(prior)
    ends = np.arange(w, n + 1, step)
    eig_at = {}
    for end in ends:
        sl = slice(end - w, end)
        try:
            fit = fit_greybox(
                data["U"][sl],
                data["Fx"][sl],
                data["i"][sl],
                data["w"][sl],
                Ts,
                prior,
                segments=data["segment"][sl],
                theta0=theta,
                xtol=1e-10,
            )
        except ValueError:
            continue
        theta = fit.theta
        eig_at[end] = fit.eigenvalues()
    k_eval = np.round(t_eval / Ts).astype(int)
    last = None
    keys = sorted(eig_at)
    j = 0
    for r, k in enumerate(k_eval):
        while j < len(keys) and keys[j] <= k + 1:
            last = eig_at[keys[j]]
            j += 1
        if last is not None:
            out[r] = last
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--window", type=float, default=2.0)
    a = ap.parse_args(argv)
    run = a.run_dir
    ident = pd.read_parquet(run / "identification.parquet")
    metrics = pd.read_csv(run / "metrics.csv")
    prior = EDWMParams()  # the datasheet (the plant FMUs' start values)
    Ts = 1e-3
    res: dict[tuple[str, str, str], list[float]] = {}
    for case in ("clean", "noise", "interference"):
        for r in range(a.repeats):
            idc = f"dyno_ident__{case}__nominal__r{r}"
            tr = pd.read_parquet(run / "cells" / idc / "traces.parquet")
            seg = tr["segment"].to_numpy()
            train = measured_data(tr, seg < seg.max())
            fit = fit_greybox(train["U"], train["Fx"], train["i"], train["w"], Ts, prior, segments=train["segment"])
            ev = fit.eigenvalues()
            if r == 0:
                p = fit.params
                print(
                    f"{case} r0 grey-box fit: R {p.R:.4f} Ohm, L {p.L * 1e3:.4f} mH, Ka {p.Ka:.4f}, "
                    f"Kt {p.Kt:.4f}, J {p.J:.4f}, b {p.b:.4f} (r {p.r}); {fit.nfev} evaluations"
                )
            for man in RUNS:
                cell = idc if man == "dyno_ident" else f"{man}__{case}__nominal__r{r}"
                t, true, scored = _truth(ident, cell)
                const = np.tile(ev, (t.size, 1))
                res.setdefault((man, case, "greybox"), []).append(eigenvalue_error(const[scored], true[scored]))
                trc = tr if man == "dyno_ident" else pd.read_parquet(run / "cells" / cell / "traces.parquet")
                win = _window_track(measured_data(trc), t, Ts, a.window, prior)
                ok = scored & np.all(np.isfinite(win), axis=1)
                res.setdefault((man, case, "greybox_win"), []).append(eigenvalue_error(win[ok], true[ok]))
    sel = metrics[
        (metrics.metric == "eig_err")
        & (metrics.variant == "nominal")
        & (metrics.wheel == "FL")
        & (metrics.repeat < a.repeats)
    ]
    for man in RUNS:
        print(f"\n{man}: eig_err, mean over {a.repeats} repeats [95 % interval]")
        for case in ("clean", "noise", "interference"):
            cells = []
            for name in ("greybox", "greybox_win") + THEIRS:
                if name.startswith("greybox"):
                    v = np.array(res[(man, case, name)])
                else:
                    v = sel[(sel.manoeuvre == man) & (sel.case == case) & (sel.method == name)].value.to_numpy()
                if v.size == 0:
                    continue
                mi = mean_interval(v, lower_bound=0.0)
                cells.append(f"{name} {mi.mean:.2g} [{mi.low:.2g}, {mi.high:.2g}]")
            print(f"  {case:12s} " + "; ".join(cells))


if __name__ == "__main__":
    main()
