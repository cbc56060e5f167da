"""Per-sample cost of ``est.update(U, i, w)`` for every method, as the lockstep loop calls it.

Each method's estimator is built as the campaign builds it (nominal EDWM parameters; the
identified methods identified first on simulated dynamometer data) and fed the same record of
Python floats, the type the loop passes. The identified methods have two rows: ``<method>/m2``
(mode 2, the offline model: what the default campaign runs) and ``<method>/m3`` (mode 3, the
default of ``make_estimator``: the identifier keeps running and new models are tested and
taken online). Prints the minimum and the median over repeats of the
wall time per call [ns] (the minimum is the figure least disturbed by other processes); with
``--against FILE`` (a previous run's output) also the ratio of the minima. For the model-based
methods, ``unchecked`` is the same record fed to the filter's own float entry (``_step``,
which skips the argument checks of ``update``), timed interleaved with ``update``: the
difference is the cost of the checks on the hot path.

    python benchmarks/bench_est_update.py [--samples N] [--repeats R] [--against FILE]

Figures depend on the machine and its load (other processes share the cores).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from estimators.edwm import EDWMParams, discretize  # noqa: E402
from estimators.pipeline import identify, make_estimator  # noqa: E402
from estimators.registry import IDENTIFIED_METHODS, METHODS  # noqa: E402

TS = 1e-3


def record(n: int, seed: int = 0) -> tuple[list[float], list[float], list[float], np.ndarray]:
    """EDWM response to a random binary voltage and a Gaussian force: U, i, w as float lists."""
    rng = np.random.default_rng(seed)
    p = EDWMParams()
    d = discretize(p, TS)
    U = 100.0 + 20.0 * np.sign(rng.standard_normal(n))
    F = 600.0 + 200.0 * rng.standard_normal(n)
    x = np.zeros(2)
    y = np.empty((n, 2))
    for t in range(n):
        y[t] = x
        x = d.Ad @ x + d.Bd[:, 0] * U[t] + d.Dd[:, 0] * F[t]
    return U.tolist(), y[:, 0].tolist(), y[:, 1].tolist(), F


def rows() -> list[tuple[str, str, bool | None]]:
    """``(label, method, online)`` of every printed row (online None: a model-based method)."""
    out: list[tuple[str, str, bool | None]] = []
    for method in METHODS:
        if method in IDENTIFIED_METHODS:
            out += [(f"{method}/m2", method, False), (f"{method}/m3", method, True)]
        else:
            out.append((method, method, None))
    return out


def build(method: str, online: bool | None, ident: dict) -> object:
    if online is not None:
        return make_estimator(method, TS, identification=ident[method], online=online)
    return make_estimator(method, TS, params=EDWMParams())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=20000, help="update calls per repeat")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument(
        "--against", type=Path, default=None, help="earlier output of this script: print the ratio to its minima"
    )
    a = ap.parse_args()
    U, i, w, F = record(a.samples + 3000)
    Ua, ia, wa = (np.asarray(v) for v in (U, i, w))
    ident = {m: identify(m, Ua[:3000], F[:3000], ia[:3000], wa[:3000], TS) for m in IDENTIFIED_METHODS}
    U, i, w = U[3000:], i[3000:], w[3000:]
    before = {}
    labels = {row[0] for row in rows()}
    if a.against is not None:
        for line in a.against.read_text().splitlines():
            parts = line.split()
            if len(parts) >= 2 and parts[0] in labels:
                before[parts[0]] = float(parts[1])
    print(
        f"{'method':<12}{'min ns':>9}{'median':>9}{'unchecked':>11}" + (f"{'before':>9}{'ratio':>7}" if before else "")
    )
    for label, method, online in rows():
        times: list[float] = []
        raw: list[float] = []
        for _ in range(a.repeats):
            for checked in (True, False):
                est = build(method, online, ident)
                est.update(U[0], i[0], w[0])  # first call compiles / starts outside the timing
                upd = est.update if checked else getattr(est, "_step", None)
                if upd is None:
                    continue
                t0 = time.perf_counter()
                for k in range(1, a.samples):
                    upd(U[k], i[k], w[k])
                (times if checked else raw).append((time.perf_counter() - t0) / (a.samples - 1) * 1e9)
        best, med = min(times), statistics.median(times)
        line = f"{label:<12}{best:9.0f}{med:9.0f}" + (f"{min(raw):11.0f}" if raw else f"{'':>11}")
        if label in before:
            line += f"{before[label]:9.0f}{best / before[label]:7.3f}"
        print(line)


if __name__ == "__main__":
    main()
