"""Wall time of reading and checking a recorded log (kind = "recorded").

Writes a log of ``--hours`` hours at ``--rate`` Hz with 12 channels (U, i, w of the four wheels)
as MDF4 (and, with ``--csv``/``--parquet``, in those formats too) into a temporary folder, then
times, ``--repeat`` times each:

* ``read``: :func:`testbench.scenarios.recorded.read_log` of the time and the 12 channels;
* ``load``: :func:`testbench.scenarios.parse_scenario` of a scenario naming the log (the read
  plus every check made before the first cell: time, NaN, units, sample time).

and prints the median and the range [s]. The target of issue 20: a one-hour 1 kHz MDF4 log of
12 channels read in at most 10 s.

    python benchmarks/bench_recorded.py [--hours 1] [--rate 1000] [--repeat 3] [--csv] [--parquet]

Figures depend on the machine, its load and its file cache (the file was just written: the
read is from memory, not from disk).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import textwrap
import time
from functools import partial
from pathlib import Path

import numpy as np
import pandas as pd

from testbench.scenarios import parse_scenario
from testbench.scenarios.recorded import read_log

WHEELS = ("FL", "FR", "RL", "RR")
UNITS = {"U": "V", "i": "A", "w": "rad/s"}


def _frame(n: int, dt: float) -> pd.DataFrame:
    rng = np.random.default_rng(1)
    t = np.arange(n) * dt
    cols = {"t": t}
    for k, w in enumerate(WHEELS):
        cols[f"U_{w}"] = 100.0 + 20.0 * np.sin(0.3 * t + k) + rng.normal(0, 0.5, n)
        cols[f"i_{w}"] = 40.0 + 10.0 * np.sin(0.2 * t + k) + rng.normal(0, 0.3, n)
        cols[f"w_{w}"] = 50.0 + 5.0 * np.sin(0.1 * t + k) + rng.normal(0, 0.05, n)
    return pd.DataFrame(cols)


def _write(frame: pd.DataFrame, path: Path) -> None:
    if path.suffix == ".mf4":
        from asammdf import MDF, Signal

        mdf = MDF(version="4.10")
        t = frame["t"].to_numpy()
        mdf.append([Signal(frame[c].to_numpy(), t, name=c, unit=UNITS[c[0]]) for c in frame.columns[1:]])
        mdf.save(path, overwrite=True)
    elif path.suffix == ".csv":
        frame.to_csv(path, index=False)
    else:
        frame.to_parquet(path, index=False)


def _timed(fn, repeat: int) -> tuple[float, float, float]:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), min(times), max(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--rate", type=float, default=1000.0, help="samples per second [Hz]")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--csv", action="store_true")
    ap.add_argument("--parquet", action="store_true")
    args = ap.parse_args()
    n, dt = int(round(args.hours * 3600 * args.rate)), 1.0 / args.rate
    frame = _frame(n, dt)
    suffixes = [".mf4"] + [".csv"] * args.csv + [".parquet"] * args.parquet
    names = ["t"] + [c for c in frame.columns[1:]]
    channels = "\n".join(f'{c} = "{c}"' for c in frame.columns[1:])
    print(f"log: {args.hours:g} h at {args.rate:g} Hz = {n:,} samples x 12 channels")
    with tempfile.TemporaryDirectory(prefix="fxbench-bench-recorded-") as tmp:
        for suffix in suffixes:
            path = Path(tmp) / f"log{suffix}"
            _write(frame, path)
            time_name = "time" if suffix == ".mf4" else "t"
            scen = Path(tmp) / "bench_log.toml"
            scen.write_text(
                textwrap.dedent(f"""
                [scenario]
                name = "bench_log"
                kind = "recorded"
                [recorded]
                file = "{path.name}"
                time = "{time_name}"
                [recorded.channels]
            """)
                + channels
                + "\n[disturbance_reference]\nU = 100.0\ni = 40.0\nw = 50.0\n"
            )
            want = [time_name] + names[1:]
            size = path.stat().st_size / 1e6
            for what, fn in (("read", partial(read_log, path, want)), ("load", partial(parse_scenario, scen))):
                med, lo, hi = _timed(fn, args.repeat)
                print(
                    f"{suffix:<9} {size:8.0f} MB  {what}: median {med:6.2f} s  "
                    f"(range {lo:.2f} .. {hi:.2f} s, {args.repeat} runs)"
                )


if __name__ == "__main__":
    main()
