"""Per-sample cost of the recursive subspace identifiers against re-running batch N4SID.

Prints, for n = 2, m = 2, l = 2, block_rows = 10, window = 500 (the issue's configuration):
the median per-sample cost of ``RecursiveN4SID.update`` for every variant with model extraction
every sample and every 10 samples [us], the cost of one batch ``n4sid`` over the same window
[us], their ratio, and a breakdown of where the time goes (column update vs model extraction).

Times are CPU times of this process (``time.process_time``), so that other jobs on a shared
machine inflate them less than wall-clock times would; the load average is printed.

Run:  python benchmarks/bench_subspace.py [--repeats 5] [--samples 2000]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

# one BLAS thread (set before numpy loads OpenBLAS): the matrices are tiny, and BLAS threads on
# a loaded 2-core machine made one 40x509x40 product (batch n4sid) 50x slower (measured)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from estimators.edwm import EDWMParams, discretize  # noqa: E402
from estimators.recursive import RecursiveN4SID  # noqa: E402
from estimators.subspace import n4sid  # noqa: E402
from estimators.subspace_core import extract_model  # noqa: E402

N_ORDER, M_IN, L_OUT, ROWS, WINDOW = 2, 2, 2, 10, 500
VARIANTS = {
    "rn4sid": dict(beta=1.0, window=None),
    "ff": dict(beta=0.995, window=None),
    "csir": dict(beta=1.0, window=WINDOW),
    "cffsir": dict(beta=0.995, window=WINDOW),
    "aff": dict(beta=0.998, window=WINDOW),
}


def edwm_data(N: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Exciting EDWM data with 1 % output noise (so every variant has real work to do)."""
    rng = np.random.default_rng(seed)
    d = discretize(EDWMParams(), 1e-3)
    u = np.column_stack([100 + 20 * np.sign(rng.standard_normal(N)),
                         600 + 200 * rng.standard_normal(N)])
    B = np.hstack([d.Bd, d.Dd])
    x = np.zeros(2)
    y = np.empty((N, 2))
    for t in range(N):
        y[t] = x
        x = d.Ad @ x + B @ u[t]
    y += 0.01 * y.std(axis=0) * rng.standard_normal(y.shape)
    return u, y


def per_sample_us(variant: str, update_every: int, u, y, warm: int, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        rec = RecursiveN4SID(N_ORDER, M_IN, L_OUT, ROWS, variant, update_every=update_every,
                             feedthrough=False, **VARIANTS[variant])
        for t in range(warm):
            rec.update(u[t], y[t])
        t0 = time.process_time()
        for t in range(warm, len(u)):
            rec.update(u[t], y[t])
        times.append((time.process_time() - t0) / (len(u) - warm) * 1e6)
    return statistics.median(times)


def batch_us(u, y, repeats: int) -> float:
    span = WINDOW + ROWS - 1
    times = []
    for r in range(repeats):
        s = 1000 + r
        t0 = time.process_time()
        for k in range(20):
            n4sid(u[s + k: s + k + span], y[s + k: s + k + span], N_ORDER, ROWS,
                  feedthrough=False)
        times.append((time.process_time() - t0) / 20 * 1e6)
    return statistics.median(times)


def extraction_us(u, y, repeats: int) -> float:
    rec = RecursiveN4SID(N_ORDER, M_IN, L_OUT, ROWS, "cffsir", update_every=10**9,
                         feedthrough=False, **VARIANTS["cffsir"])
    for t in range(1500):
        rec.update(u[t], y[t])
    mi = M_IN * ROWS
    Xi, H = rec._S[mi:, mi:].copy(), rec._S[mi:, :mi].copy()
    times = []
    for _ in range(repeats):
        t0 = time.process_time()
        for _ in range(200):
            extract_model(Xi, H, N_ORDER, M_IN, L_OUT, ROWS, row_beta=rec.row_beta,
                          feedthrough=False)
        times.append((time.process_time() - t0) / 200 * 1e6)
    eig = []
    for _ in range(repeats):
        t0 = time.process_time()
        for _ in range(200):
            np.linalg.eigh(Xi)
        eig.append((time.process_time() - t0) / 200 * 1e6)
    return statistics.median(times), statistics.median(eig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--samples", type=int, default=2000, help="timed samples per repeat")
    args = ap.parse_args(argv)
    warm = 1000
    u, y = edwm_data(warm + args.samples)
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; "
          f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}")
    print(f"n={N_ORDER} m={M_IN} l={L_OUT} block_rows={ROWS} window={WINDOW}; "
          f"median of {args.repeats} repeats x {args.samples} samples")
    tb = batch_us(u, y, args.repeats)
    print(f"batch n4sid over one window ({WINDOW + ROWS - 1} samples): {tb:9.1f} us")
    print(f"{'variant':8s} {'every 1 [us]':>13s} {'every 10 [us]':>14s} {'no extr. [us]':>14s} "
          f"{'batch/rec(1)':>13s} {'batch/rec(10)':>14s}")
    for v in VARIANTS:
        t1 = per_sample_us(v, 1, u, y, warm, args.repeats)
        t10 = per_sample_us(v, 10, u, y, warm, args.repeats)
        t0 = per_sample_us(v, 10**9, u, y, warm, args.repeats)
        print(f"{v:8s} {t1:13.1f} {t10:14.1f} {t0:14.1f} {tb / t1:13.1f} {tb / t10:14.1f}")
    te, teig = extraction_us(u, y, args.repeats)
    print(f"model extraction alone: {te:.1f} us (of which eigh of the {L_OUT * ROWS}x"
          f"{L_OUT * ROWS} Xi: {teig:.1f} us)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
