"""Lockstep steps per second of the plant FMUs at 1 ms, per integrator, with their accuracy.

For each FMU and integrator: ``set_inputs`` + ``advance(1 ms)`` + ``outputs()`` per sample over
a profile whose inputs change at every sample (a slow sine plus a small seeded jitter, as a
controller produces), timed as wall clock; accuracy is the largest deviation of any output
from a reference run (CVODE at rtol 1e-10), relative to that output's range.

Run:  python benchmarks/bench_plant.py [--samples N] [--models Vehicle4WIDEV,...] [--fmi2]

Prints a table; nothing is asserted (speed goals are read, not tested).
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
        print(f"{label:<28} {solver:<6} {str(opts):<18} {sps:>10,.0f} {err:>10.1e}   "
              f"{stats.get('steps', 0) / n:>6.1f}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=5000)
    parser.add_argument("--models", default="Vehicle4WIDEV,ElectricDriveWheel,ChassisDynamometer")
    parser.add_argument("--fmi2", action="store_true",
                        help="also measure the FMI 2.0 co-simulation wrappers of our FMUs")
    args = parser.parse_args(argv)
    n = args.samples
    print(f"{'FMU':<28} {'solver':<6} {'options':<18} {'steps/s':>10} {'max err':>10}   "
          f"{'int. steps/sample':>6}")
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
                configs.append(("cvode", {"interface": "cs"}))  # the FMU's own doStep
            bench_fmu(model, path, n, configs)
            if args.fmi2:
                from testbench.exporter.fmi2 import fmi3_to_fmi2

                with tempfile.TemporaryDirectory() as tmp:
                    cs = fmi3_to_fmi2(path, Path(tmp) / f"{model}.fmu")
                    bench_fmu(f"{model} (FMI2 CS)", cs, n, [("cvode", {"interface": "cs"})])
                    bench_fmu(f"{model} (FMI2 ME)", cs, n, ME_CONFIGS[:1] + ME_CONFIGS[2:3])

    # third-party test FMUs of the test suite (always available)
    spec = importlib.util.spec_from_file_location(
        "build_fmus", ROOT / "tests" / "fmu_sources" / "build_fmus.py")
    build_fmus = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(build_fmus)
    from testbench.plant.signal_map import identity_map

    with tempfile.TemporaryDirectory() as tmp:
        fmus = build_fmus.build_all(Path(tmp))
        for name, path in fmus.items():
            smap = identity_map(read_fmu_description(path))
            configs = ME_CONFIGS if name.endswith("_me") else [("cvode", {})]
            # the ball comes to rest (infinitely many bounces) near t = 4 s: stop before
            samples = min(n, 1500) if name == "ball_me" else n
            bench_fmu(f"test FMU {name}", path, samples, configs, signals=smap)
    return 0


if __name__ == "__main__":
    sys.exit(main())
