"""Lockstep steps per second of the plant FMUs at 1 ms, per integrator, with their accuracy.

Part 1, the solver of the default campaign (``[campaign] solver`` of
``testbench/campaign/default.toml``): the vehicle's lockstep steps per second (median of
``--repeats`` runs over the profile below), and the accuracy of that solver on the default
campaign's manoeuvres themselves: every manoeuvre (identification and validation, clean case,
the campaign seed) run in closed loop with its driver through ``testbench.sim.loop.simulate``,
once with the solver and once with the tight reference (CVODE, rtol 1e-10); the largest
deviation of the true Fx, w and i of any wheel, relative to that signal's largest magnitude
over the manoeuvre.  CVODE at rtol 1e-6 (the default before) is measured alike for
comparison.

Part 2, every integrator: ``set_inputs`` + ``advance(1 ms)`` + ``outputs()`` per sample over a
profile whose inputs change at every sample (a slow sine plus a small seeded jitter, as a
controller produces), timed as wall clock; accuracy is the largest deviation of any output
from a reference run (CVODE at rtol 1e-10), relative to that output's range.

Run:  python benchmarks/bench_plant.py [--samples N] [--models Vehicle4WIDEV,...] [--fmi2]
                                       [--repeats R] [--skip-campaign]

Prints tables; nothing is asserted (speed goals are read, not tested).
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from testbench.plant import Plant, read_fmu_description

ROOT = Path(__file__).resolve().parents[1]
DT = 1e-3

#: (solver, options) combinations measured for Model Exchange FMUs
ME_CONFIGS = [
    ("cvode", {"rtol": 1e-6}),
    ("cvode", {"rtol": 1e-4}),
    ("rk4", {"substeps": 4}),
    ("rk4", {"substeps": 10}),
    ("euler", {"substeps": 20}),
]


def profile(input_names: tuple[str, ...], n: int, seed: int = 0) -> np.ndarray:
    """Inputs per sample [n x n_inputs]: a sine of 0.5 Hz plus uniform jitter."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * DT
    cols = []
    for name in input_names:
        if name.startswith("U"):  # motor voltage [V]
            cols.append(40 + 30 * np.sin(2 * np.pi * 0.5 * t) + rng.uniform(-1, 1, n))
        elif name == "delta":  # road-wheel angle [rad]
            cols.append(0.05 * np.sin(2 * np.pi * 0.3 * t))
        elif name == "Fx":  # tire force on the bare EDWM [N]
            cols.append(100 + 50 * np.sin(2 * np.pi * 0.7 * t))
        else:
            cols.append(np.sin(2 * np.pi * 0.5 * t) + rng.uniform(-0.1, 0.1, n))
    return np.column_stack(cols) if cols else np.zeros((n, 0))


def run(path: Path, n: int, signals=None, **options) -> tuple[np.ndarray, float, dict]:
    with Plant.from_fmu(path, signals=signals, **options) as plant:
        u = profile(plant.input_names, n)
        plant.reset(0.0)
        out = np.empty((n, len(plant.output_names)))
        t0 = time.perf_counter()
        for k in range(n):
            if u.shape[1]:
                plant.set_input_array(u[k])
            plant.advance(DT)
            out[k] = plant.output_array()
        elapsed = time.perf_counter() - t0
        return out, n / elapsed, plant.stats()


def rel_error(out: np.ndarray, ref: np.ndarray) -> float:
    span = np.maximum(np.abs(ref).max(axis=0), 1e-12)
    return float(np.max(np.abs(out - ref).max(axis=0) / span))


def bench_fmu(label: str, path: Path, n: int, configs, signals=None) -> None:
    ref, _, _ = run(path, n, signals=signals, solver="cvode", rtol=1e-10)
    for solver, opts in configs:
        try:
            out, sps, stats = run(path, n, signals=signals, solver=solver, **opts)
        except Exception as exc:  # noqa: BLE001 - report and go on
            print(f"{label:<28} {solver:<6} {str(opts):<18} failed: {exc}")
            continue
        err = rel_error(out, ref)
        print(f"{label:<28} {solver:<6} {str(opts):<18} {sps:>10,.0f} {err:>10.1e}   {stats.get('steps', 0) / n:>6.1f}")


REFERENCE = {"solver": "cvode", "rtol": 1e-10}


def _manoeuvre_outputs(scenario, case, seed: int, path: Path, options: dict):
    """All plant outputs at every sample of a closed-loop run of ``scenario`` (names, array)."""
    from testbench.sim.loop import simulate

    rows: list[np.ndarray] = []
    names: list[str] = []

    def factory():
        plant = Plant.from_fmu(path, parameters=scenario.plant_parameters, **options)
        names[:] = plant.output_names
        read = plant.output_array

        def recorded() -> np.ndarray:
            y = read()
            rows.append(y.copy())
            return y

        plant.output_array = recorded
        return plant

    simulate(scenario, case, seed, factory)
    return names, np.array(rows)


def _errors(names: list[str], got: np.ndarray, ref: np.ndarray) -> dict[str, float]:
    """max |got - ref| / max |ref| per output signal."""
    span = np.maximum(np.abs(ref).max(axis=0), 1e-12)
    return dict(zip(names, (np.abs(got - ref).max(axis=0) / span).tolist()))


def campaign_solver(n: int, repeats: int) -> None:
    """Part 1: speed and accuracy of the default campaign's solver (module docstring)."""
    from testbench.campaign import load_config
    from testbench.exporter import ensure_fmu
    from testbench.signals import WHEELS

    cfg = load_config(None)
    solver = cfg.solver
    print(f"Default campaign solver: {solver!r} ([campaign] solver of default.toml)")
    vehicle = Path(ensure_fmu("Vehicle4WIDEV"))
    candidates = [(solver, {"solver": solver})]
    if solver != "cvode":
        candidates.append(("cvode rtol 1e-6", {"solver": "cvode"}))
    for label, options in candidates:
        rates = [run(vehicle, n, **options)[1] for _ in range(repeats)]
        print(
            f"  Vehicle4WIDEV lockstep, {label:<16} median {np.median(rates):>9,.0f} steps/s "
            f"(runs: {', '.join(f'{r:,.0f}' for r in rates)}; {n} samples of 1 ms)"
        )
    clean = next(c for c in cfg.cases if c.name == "clean")
    print(
        f"  accuracy on the default manoeuvres (clean, seed {cfg.seed}, closed loop) against "
        f"CVODE rtol 1e-10: max |error| / max |signal| (Fx, w, i: worst wheel)"
    )
    print(f"  {'manoeuvre':<12} {'solver':<16} {'Fx':>9} {'w':>9} {'i':>9}   worst output")
    for scenario in (cfg.identification, *cfg.manoeuvres):
        path = Path(ensure_fmu(scenario.plant))
        names, ref = _manoeuvre_outputs(scenario, clean, cfg.seed, path, REFERENCE)
        for label, options in candidates:
            got_names, got = _manoeuvre_outputs(scenario, clean, cfg.seed, path, options)
            if got.shape != ref.shape:
                print(f"  {scenario.name:<12} {label:<16} run of another length: failed")
                continue
            err = _errors(names, got, ref)
            per = [
                max(e for k, e in err.items() if k == q or k in {f"{q}_{w}" for w in WHEELS}) for q in ("Fx", "w", "i")
            ]
            worst = max(err, key=err.get)
            print(
                f"  {scenario.name:<12} {label:<16} "
                + " ".join(f"{e:>9.1e}" for e in per)
                + f"   {worst} {err[worst]:.1e}"
            )
    print()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=5000)
    parser.add_argument("--models", default="Vehicle4WIDEV,ElectricDriveWheel,ChassisDynamometer")
    parser.add_argument(
        "--fmi2", action="store_true", help="also measure the FMI 2.0 co-simulation wrappers of our FMUs"
    )
    parser.add_argument("--repeats", type=int, default=3, help="timed runs of part 1")
    parser.add_argument("--skip-campaign", action="store_true", help="skip part 1 (the default campaign's solver)")
    args = parser.parse_args(argv)
    n = args.samples
    if not args.skip_campaign:
        campaign_solver(n, args.repeats)
    print(f"{'FMU':<28} {'solver':<6} {'options':<18} {'steps/s':>10} {'max err':>10}   {'int. steps/sample':>6}")
    try:
        from testbench.exporter import ensure_fmu
    except ImportError:
        ensure_fmu = None
    if ensure_fmu is not None:
        for model in filter(None, args.models.split(",")):
            try:
                path = Path(ensure_fmu(model))
            except Exception as exc:  # noqa: BLE001
                print(f"{model:<28} not available: {exc}")
                continue
            configs = list(ME_CONFIGS)
            if read_fmu_description(path).coSimulation is not None:
                configs.append(("cs", {}))  # the FMU's own doStep
            bench_fmu(model, path, n, configs)
            if args.fmi2:
                from testbench.exporter.fmi2 import fmi3_to_fmi2

                with tempfile.TemporaryDirectory() as tmp:
                    cs = fmi3_to_fmi2(path, Path(tmp) / f"{model}.fmu")
                    bench_fmu(f"{model} (FMI2 CS)", cs, n, [("cs", {})])
                    bench_fmu(f"{model} (FMI2 ME)", cs, n, ME_CONFIGS[:1] + ME_CONFIGS[2:3])

    # third-party test FMUs of the test suite (always available)
    spec = importlib.util.spec_from_file_location("build_fmus", ROOT / "tests" / "fmu_sources" / "build_fmus.py")
    build_fmus = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(build_fmus)
    from testbench.plant.signal_map import identity_map

    with tempfile.TemporaryDirectory() as tmp:
        fmus = build_fmus.build_all(Path(tmp))
        for name, path in fmus.items():
            if name == "crash_cs":  # segfaults on purpose (a test of crash containment)
                continue
            smap = identity_map(read_fmu_description(path))
            md = read_fmu_description(path)
            configs = (ME_CONFIGS if md.modelExchange is not None else []) + (
                [("cs", {})] if md.coSimulation is not None else []
            )
            # the ball comes to rest (infinitely many bounces) near t = 4 s: stop before
            samples = min(n, 1500) if name == "ball_me" else n
            bench_fmu(f"test FMU {name}", path, samples, configs, signals=smap)
    return 0


if __name__ == "__main__":
    sys.exit(main())
