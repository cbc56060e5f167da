"""Benchmark of the plant FMUs: export time per model, and lockstep steps per second at 1 ms.

    python benchmarks/bench_export.py [--seconds 5] [--out DIR]

Prints figures only (no pass/fail): export time of each model with the default backend, and
the rate of lockstep steps (set inputs, advance 1 ms, read outputs) of the vehicle and the EDWM
FMU through ``testbench.plant.Plant`` with the accurate integrator (CVODE, BDF), with inputs
changing at every sample and ("held") set once and held; with the plant's RK4 (1 substep per
sample); through the FMU's own Co-Simulation interface (RK4 embedded in C, 0.5 ms substeps);
and, for
comparison, through a minimal fmpy loop (tests/fmu_stepper.py) that either re-initialises CVode
at each input change or only sets its stop time at each sample.
Target on the 2-core project machine: >= 30,000 accurate vehicle steps per second.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

from testbench.exporter import MODELS, export_model


def bench_export(out: Path) -> dict[str, Path]:
    paths = {}
    for name in MODELS:
        t0 = time.perf_counter()
        paths[name] = export_model(name, out_dir=out)
        print(f"export {name:20s} {time.perf_counter() - t0:6.2f} s")
    return paths


def vehicle_inputs(t: float) -> dict[str, float]:
    """A driving profile whose inputs change every sample (sinusoidal steer, ramped voltage)."""
    u = 40.0 + 40.0 * min(t / 2.0, 1.0) + 5.0 * math.sin(2.0 * math.pi * 1.5 * t)
    return {"U_FL": u, "U_FR": u + 3.0, "U_RL": u, "U_RR": u + 3.0, "delta": 0.04 * math.sin(2.0 * math.pi * 0.5 * t)}


def edwm_inputs(t: float) -> dict[str, float]:
    return {
        "U": 60.0 + 20.0 * math.sin(2.0 * math.pi * 2.0 * t),
        "Fx": 200.0 + 50.0 * math.sin(2.0 * math.pi * 3.0 * t),
    }


def bench_plant(
    path: Path,
    start: dict,
    inputs,
    seconds: float,
    solver: str = "cvode",
    hold: bool = False,
    interface: str = "me",
    **options,
):
    """Lockstep through testbench.plant; ``hold``: inputs set once and then held constant."""
    from testbench.plant import Plant

    plant = Plant.from_fmu(path, parameters=start, solver=solver, interface=interface, **options)
    plant.reset(t0=0.0)
    n = int(round(seconds / 1e-3))
    t0, c0 = time.perf_counter(), time.process_time()
    for k in range(n):
        if not hold or k == 0:
            plant.set_inputs(inputs(k * 1e-3))
        plant.advance(1e-3)
        plant.outputs()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    stats = plant._integrator.stats() if getattr(plant, "_integrator", None) else {}
    plant.close()
    return n / wall, n / cpu, stats


def bench_raw(path: Path, start: dict, inputs, seconds: float, restart: bool) -> float:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from fmu_stepper import Me3Stepper

    s = Me3Stepper(path, start, rtol=1e-6, restart=restart)
    n = int(round(seconds / 1e-3))
    t0, c0 = time.perf_counter(), time.process_time()
    for k in range(n):
        s.set(inputs(k * 1e-3))
        s.advance((k + 1) * 1e-3)
        s.get(list(inputs(0.0)))
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    s.close()
    return n / wall, n / cpu


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=5.0, help="simulated time per run [s]")
    parser.add_argument("--out", type=Path, default=None, help="export folder (default: temp)")
    args = parser.parse_args(argv)
    out = args.out or Path(tempfile.mkdtemp(prefix="fxb_bench_"))
    paths = bench_export(out)
    cases = [("Vehicle4WIDEV", {"vx0": 10.0}, vehicle_inputs), ("ElectricDriveWheel", {}, edwm_inputs)]
    for name, start, inputs in cases:
        try:
            for hold in (False, True):
                rate, cpu_rate, stats = bench_plant(paths[name], start, inputs, args.seconds, hold=hold)
                label = "Plant/cvode held" if hold else "Plant/cvode     "
                print(
                    f"lockstep {name:20s} {label}{rate:8.0f} steps/s wall, "
                    f"{cpu_rate:8.0f} per CPU s (1 ms steps, {args.seconds:g} s simulated; "
                    f"{stats})"
                )
            variants = [
                ("Plant/rk4 x1     ", dict(solver="rk4", substeps=1)),
                ("Plant/CS (RK4)   ", dict(interface="cs")),
            ]
            for label, options in variants:
                rate, cpu_rate, _ = bench_plant(paths[name], start, inputs, args.seconds, **options)
                print(f"lockstep {name:20s} {label}{rate:8.0f} steps/s wall, {cpu_rate:8.0f} per CPU s")
        except ImportError as exc:
            print(f"lockstep {name:20s} Plant/cvode     unavailable ({exc})")
        for restart in (True, False):
            rate, cpu_rate = bench_raw(paths[name], start, inputs, args.seconds, restart)
            how = "re-initialised every sample" if restart else "stop time per sample, no restart"
            print(
                f"lockstep {name:20s} raw fmpy/cvode  {rate:8.0f} steps/s wall, {cpu_rate:8.0f} per CPU s (CVode {how})"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
