"""The frozen model against online adaptation on a vehicle manoeuvre that heats the windings
strongly (issue 18, item 5; docs/findings.md section 7).

    python benchmarks/heating_vehicle.py RUN_DIR [--repeats N] [--cases clean,noise,interference]

RUN_DIR: a run of the default campaign with the identification cells' traces kept (``[campaign]
traces = "all"``). For every repeat of its identification cells (nominal plant) the methods are
built from what that cell chose, exactly as a validation cell builds them, and run on the
vehicle scenario ``heat_launches`` (three launches to 12 m/s within 24 s; the winding resistance
rises from 0.25 to about 0.66 Ohm): ``pio_model`` (the datasheet model, frozen), ``pio_adapt``
(the same with its winding resistance estimated online from the electrical equation) and
``pio_adapt_ka`` (``adapt_ka = true``: the back-EMF constant too), ``cffsir`` and ``rls`` in
mode 2 (the identified model, frozen) and in mode 3 (``online = true``: the identifier keeps
running on the driving data and a new model is taken when it is better). Prints the rise of R,
the Fx RMSE (mean over the four wheels, scored samples) per method with its 95 % interval over
the repeats, and the paired ratio of every method to ``pio_model`` with its interval (below 1:
better than the frozen datasheet model), and the final R^ of ``pio_adapt`` against the true R.
Seeds as the campaign's (campaign seed 2025).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from finished_run_args import finished_run_parser  # noqa: E402

from testbench.campaign.cells import ident_spec_of, refit  # noqa: E402
from testbench.campaign.methods import build_estimator, nominal_params  # noqa: E402
from testbench.campaign.runner import cell_seed  # noqa: E402
from testbench.plant import Plant  # noqa: E402
from testbench.report.intervals import mean_interval, paired_ratio_interval  # noqa: E402
from testbench.scenarios import load_scenario  # noqa: E402
from testbench.sim.disturbances import DisturbanceCase  # noqa: E402
from testbench.sim.loop import simulate  # noqa: E402
from testbench.sim.metrics import cell_metrics  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
#: (column name, method, mode 3 for the identified ones / adapt_ka for pio_adapt)
VARIANTS = (
    ("pio_model", "pio_model", False),
    ("pio_adapt", "pio_adapt", False),
    ("pio_adapt_ka", "pio_adapt", True),
    ("cffsir", "cffsir", False),
    ("cffsir_m3", "cffsir", True),
    ("rls", "rls", False),
    ("rls_m3", "rls", True),
)
ADAPTED = {}  # (column, wheel) -> the last built pio_adapt estimator (its R^ after the run)


def run_one(run_dir: Path, case: str, repeat: int, scen, fmu: Path) -> dict[str, float]:
    d = run_dir / "cells" / f"dyno_ident__{case}__nominal__r{repeat}"
    traces = pd.read_parquet(d / "traces.parquet")
    tuning = json.loads((d / "tuning.json").read_text())
    methods = tuple(dict.fromkeys(m for _, m, _ in VARIANTS))
    spec = ident_spec_of(traces, {m: tuning[m] for m in methods}, {})
    fits, errors = refit(spec, methods, scen.dt)
    if errors:
        raise RuntimeError(f"{d}: {errors}")
    params = nominal_params(fmu, scen.plant_parameters)

    def builder(wheel: str) -> dict:
        out = {}
        for name, m, online in VARIANTS:
            kw = dict(fits[m]["est_kw"])
            if m == "pio_adapt":
                kw["adapt_ka"] = online
            elif m != "pio_model":
                kw["online"] = online
            out[name] = build_estimator(m, scen.dt, params, fits[m]["identification"], kw)
            if m == "pio_adapt":
                ADAPTED[name, wheel] = out[name]
        return out

    names = tuple(n for n, _, _ in VARIANTS)
    dist = DisturbanceCase(case, 0.05)
    tr = simulate(
        scen,
        dist,
        cell_seed(2025, scen.seed, repeat),
        lambda: Plant.from_fmu(fmu, parameters=scen.plant_parameters, solver="cs"),
        builder,
        names,
    )
    m = cell_metrics(tr, scen.name, case, names, scen.wheels)
    sel = m[(m.wheel == "mean") & (m.metric == "rmse")]
    out = dict(zip(sel.method, sel.value))
    R = tr[[f"R_{w}" for w in scen.wheels]].to_numpy()
    out["R_max"], out["R_min"] = float(R.max()), float(R.min())
    # R^ of pio_adapt at the end of the run against the true R there, mean over the wheels
    out["R_hat_err"] = float(
        np.mean([ADAPTED["pio_adapt", w].R_hat / R[-1, k] - 1.0 for k, w in enumerate(scen.wheels)])
    )
    return out


def main(argv: list[str] | None = None) -> None:
    ap = finished_run_parser(__doc__)
    a = ap.parse_args(argv)
    scen = load_scenario("heat_launches")
    fmu = ROOT / "fmu" / "Vehicle4WIDEV.fmu"
    for case in a.cases:
        res = [run_one(a.run_dir, case, r, scen, fmu) for r in range(a.repeats)]
        r0, r1 = min(r["R_min"] for r in res), max(r["R_max"] for r in res)
        print(
            f"{case}: Fx RMSE [N], mean over the wheels, {a.repeats} repeats; R from "
            f"{r0:.3f} to {r1:.3f} Ohm (+{100 * (r1 / r0 - 1):.0f} %); pio_adapt's final R^ "
            f"against the true R: {np.mean([r['R_hat_err'] for r in res]):+.2%} (mean)"
        )
        for name, _, _ in VARIANTS:
            v = np.array([r[name] for r in res])
            mi = mean_interval(v, lower_bound=0.0)
            line = f"  {name:10s} {mi.mean:9.3f} [{mi.low:.3f}, {mi.high:.3f}]"
            if name != "pio_model":
                ri = paired_ratio_interval(v, np.array([r["pio_model"] for r in res]))
                line += f"   / pio_model {ri.ratio:.3f} [{ri.low:.3f}, {ri.high:.3f}]"
            print(line)


if __name__ == "__main__":
    main()
