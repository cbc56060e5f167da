"""Per-sample cost of ``identify`` with the row-split extraction (``electrical_row =
"compensated"``, docs/method.md section 5d) against the prefiltered identifier alone, for the
three subspace methods and the regression baselines rls and riv with the default campaign's
fixed hyperparameters.

    python benchmarks/bench_row_split.py [--samples N] [--repeats R]

Each configuration identifies the same simulated dynamometer record (``bench_est_update.record``);
the runs of the two configurations alternate. Prints the minimum and the median wall time per
sample [us] and the ratio of the medians. The estimator's own per-sample cost in mode 2 is
``benchmarks/bench_est_update.py``'s (the option changes only the identification). Figures
depend on the machine and its load.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
from bench_est_update import record  # noqa: E402

from estimators.pipeline import identify  # noqa: E402

TS = 1e-3
SUBSPACE = {"block_rows": 2, "update_every": 10, "extraction": "structured", "prefilter": 10.0}
REGRESSION = {"update_every": 10, "prefilter": 10.0}
METHODS = {
    "cffsir": {**SUBSPACE, "window": 12000, "beta": 0.9995},
    "csir": {**SUBSPACE, "window": 3000},
    "aff": {**SUBSPACE, "window": 12000, "beta": 0.9995},
    "rls": {**REGRESSION, "beta": 0.9995},
    "riv": {**REGRESSION, "beta": 0.9995, "iv_lag": 1},
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=12000)
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args()
    U, i, w, F = (np.asarray(v, dtype=float) for v in record(a.samples))
    print(f"{'method':8s} {'plain min/median [us]':>22s} {'split min/median [us]':>22s} {'ratio (medians)':>16s}")
    for m, kw in METHODS.items():
        times: dict[str, list[float]] = {"plain": [], "split": []}
        # warm-up: the compiled kernels load on the first call
        identify(m, U[:500], F[:500], i[:500], w[:500], TS, **{**kw, **({"window": 400} if "window" in kw else {})})
        for _ in range(a.repeats):
            for lab, extra in (("plain", {}), ("split", {"electrical_row": "compensated"})):
                t0 = time.perf_counter()
                identify(m, U, F, i, w, TS, fx_alignment="midpoint", **kw, **extra)
                times[lab].append((time.perf_counter() - t0) / len(U) * 1e6)
        p, s = times["plain"], times["split"]
        print(
            f"{m:8s} {min(p):10.2f} / {statistics.median(p):9.2f} {min(s):10.2f} / {statistics.median(s):9.2f} "
            f"{statistics.median(s) / statistics.median(p):16.2f}"
        )


if __name__ == "__main__":
    main()
