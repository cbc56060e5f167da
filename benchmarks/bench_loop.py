"""Wall time of the lockstep loop per simulated second, split by part, and campaign timings.

Prints, for one identification cell and one validation cell of each plant (clean case, all
methods on all wheels): wall time per simulated second split into plant, driver, sensors,
every estimator method and recording, the real-time factor (simulated s per wall s) and the
cell's CPU time. ``--estimators both`` runs every validation cell with the estimators after
the plant (the default) and with the lockstep reference path, and prints the CPU ratio and
whether the traces are the same.
With ``--campaign`` it also times ``fxbench run`` (default campaign or ``--quick``) with
``--jobs 1`` and ``--jobs 2``.

    python benchmarks/bench_loop.py [--duration S] [--estimators after|lockstep|both]
                                    [--campaign | --campaign-only] [--quick]

Figures depend on the machine and its load (other processes share the cores).
"""

from __future__ import annotations

import argparse
import dataclasses
import subprocess
import sys
import tempfile
import time

from testbench.campaign import load_config
from testbench.campaign.cell_task import cell_id_of
from testbench.campaign.identification import tune_and_fit
from testbench.campaign.methods import build_estimator, nominal_params
from testbench.campaign.runner import _resolve_fmus, cell_seed
from testbench.plant import Plant
from testbench.sim.loop import LoopProfile, simulate


def _shorten(scen, duration):
    if scen.plant == "Vehicle4WIDEV":
        seg = dataclasses.replace(scen.segments[0], duration=min(duration, scen.segments[0].duration))
        return dataclasses.replace(scen, segments=(seg,))
    return scen


def bench_cells(duration: float, paths: tuple[str, ...] = ("after",)) -> None:
    cfg = load_config(None)
    fmus = _resolve_fmus(cfg)
    case = cfg.case("clean")
    ident = cfg.identification
    params = nominal_params(fmus[ident.plant]["path"], ident.plant_parameters)
    t0 = time.perf_counter()
    traces = simulate(
        ident,
        case,
        cell_seed(cfg.seed, ident.seed),
        lambda: Plant.from_fmu(fmus[ident.plant]["path"], parameters=ident.plant_parameters, solver=cfg.solver),
    )
    t_sim = time.perf_counter() - t0
    t0 = time.perf_counter()
    tuned = tune_and_fit(
        traces,
        cfg.methods,
        {m: cfg.tuning_spec(m) for m in cfg.methods},
        cfg.tuning_metric,
        ident.dt,
        params,
        budget=cfg.tuning_budget,
        seed=cell_seed(cfg.seed, ident.seed),
    )
    t_tune = time.perf_counter() - t0
    fits, failed = tuned.fits, tuned.failed
    print(
        f"identification cell {cell_id_of(ident.name, 'clean')}: {ident.duration:.1f} s simulated "
        f"in {t_sim:.2f} s; tuning ({cfg.tuning_budget} points x {len(cfg.methods)} methods) "
        f"{t_tune:.2f} s" + (f"; failed: {failed}" if failed else "")
    )
    print()
    header = f"{'cell':<22}{'sim s':>7}{'wall s':>8}{'RTF':>7}  per simulated second [s]: part"
    print(header)
    print("-" * len(header))
    for scen in cfg.manoeuvres:
        scen = _shorten(scen, duration)
        p = nominal_params(fmus[scen.plant]["path"], scen.plant_parameters)

        def builder(w, p=p, scen=scen):
            return {
                m: build_estimator(m, scen.dt, p, fits[m]["identification"], fits[m]["est_kw"])
                for m in cfg.methods
                if m in fits
            }

        methods = tuple(m for m in cfg.methods if m in fits)
        cpu, traces = {}, {}
        for path in paths:
            prof = LoopProfile()
            t0, c0 = time.perf_counter(), time.process_time()
            traces[path] = simulate(
                scen,
                case,
                cell_seed(cfg.seed, scen.seed),
                lambda scen=scen: Plant.from_fmu(
                    fmus[scen.plant]["path"], parameters=scen.plant_parameters, solver=cfg.solver
                ),
                builder,
                methods,
                profile=prof,
                estimators=path,
            )
            wall, cpu[path] = time.perf_counter() - t0, time.process_time() - c0
            sim = scen.duration
            parts = {
                "plant": prof.plant,
                "driver": prof.driver,
                "sensors": prof.sensors,
                **{f"est:{m}": v for m, v in prof.estimators.items()},
                "recording": prof.recording,
            }
            print(
                f"{cell_id_of(scen.name, 'clean'):<22}{sim:7.1f}{wall:8.2f}{sim / wall:7.2f}  "
                f"({len(scen.wheels)} wheel(s) x {len(methods)} methods; estimators {path}; "
                f"CPU {cpu[path]:.2f} s)"
            )
            for k, v in parts.items():
                print(f"{'':<44}{v / sim:8.4f}  {k}")
            print(f"{'':<44}{(wall - prof.total()) / sim:8.4f}  loop overhead (untimed)")
        if len(paths) == 2:
            same = traces[paths[0]].equals(traces[paths[1]])
            print(f"{'':<22}CPU {paths[0]} / {paths[1]}: {cpu[paths[0]] / cpu[paths[1]]:.2f}; same traces: {same}")


def bench_campaign(quick: bool) -> None:
    for jobs in (1, 2):
        with tempfile.TemporaryDirectory() as tmp:
            cmd = [
                sys.executable,
                "-m",
                "testbench.cli",
                "run",
                "--jobs",
                str(jobs),
                "--no-progress",
                "--reports-dir",
                tmp,
            ] + (["--quick"] if quick else [])
            t0 = time.perf_counter()
            res = subprocess.run(cmd, capture_output=True, text=True)
            wall = time.perf_counter() - t0
            print(f"fxbench run {'--quick ' if quick else ''}--jobs {jobs}: {wall:.1f} s wall (exit {res.returncode})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=3.0, help="simulated seconds per vehicle cell")
    ap.add_argument(
        "--estimators",
        choices=("after", "lockstep", "both"),
        default="after",
        help="where the validation cells' estimators run (both: each, and their ratio)",
    )
    ap.add_argument("--campaign", action="store_true", help="also time whole campaigns")
    ap.add_argument("--quick", action="store_true", help="time the quick campaign instead of the default")
    ap.add_argument("--campaign-only", action="store_true", help="skip the per-cell breakdown")
    a = ap.parse_args()
    if not a.campaign_only:
        bench_cells(a.duration, ("after", "lockstep") if a.estimators == "both" else (a.estimators,))
    if a.campaign or a.campaign_only:
        print()
        bench_campaign(a.quick)


if __name__ == "__main__":
    main()
