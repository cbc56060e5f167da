"""Eigenvalue tracking of the recursive identifiers after a parameter jump at a known sample.

The EDWM (plant defaults) runs with persistently exciting ``U`` and ``Fx``; at sample ``k0`` its
winding resistance and damping jump (R 0.25 -> 0.5 Ohm, b 0.05 -> 0.2 N m s/rad). For every
variant this prints the tracking delay (samples after ``k0`` until the largest eigenvalue error
stays below a tolerance) and the mean eigenvalue error over the second half of the record,
noise-free and with 1 % output noise. Figures only; the orderings theory guarantees are asserted
in ``tests/test_est_recursive.py``.

Run:  python benchmarks/bench_est_tracking.py
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from estimators.edwm import EDWMParams, discretize  # noqa: E402
from estimators.recursive import RecursiveN4SID  # noqa: E402

TS, K0, N, ROWS, WINDOW = 1e-3, 2000, 5000, 10, 500
CONFIGS = {
    "rn4sid": dict(beta=1.0, window=None),
    "ff(0.995)": dict(variant="ff", beta=0.995, window=None),
    "csir": dict(beta=1.0, window=WINDOW),
    "cffsir(0.995)": dict(variant="cffsir", beta=0.995, window=WINDOW),
    "cffsir(0.98)": dict(variant="cffsir", beta=0.98, window=WINDOW),
    "aff(0.998)": dict(variant="aff", beta=0.998, window=WINDOW),
}


def data(noise: float, seed: int = 0):
    rng = np.random.default_rng(seed)
    d1 = discretize(EDWMParams(), TS)
    d2 = discretize(EDWMParams(R=0.5, b=0.2), TS)
    u = np.column_stack([100 + 20 * np.sign(rng.standard_normal(N)), 600 + 200 * rng.standard_normal(N)])
    x = np.zeros(2)
    y = np.empty((N, 2))
    for t in range(N):
        d = d1 if t < K0 else d2
        y[t] = x
        x = d.Ad @ x + d.Bd[:, 0] * u[t, 0] + d.Dd[:, 0] * u[t, 1]
    y += noise * y.std(axis=0) * rng.standard_normal(y.shape)
    return u, y, np.sort_complex(np.linalg.eigvals(d1.Ad)), np.sort_complex(np.linalg.eigvals(d2.Ad))


def run(name: str, cfg: dict, u, y, ev1, ev2, tol: float):
    cfg = dict(cfg)
    variant = cfg.pop("variant", name)
    rec = RecursiveN4SID(2, 2, 2, ROWS, variant, update_every=10, feedthrough=False, **cfg)
    err = np.full(N, np.nan)
    for t in range(N):
        rec.update(u[t], y[t])
        if rec.has_model():
            ev = np.sort_complex(rec.eigenvalues())
            err[t] = np.abs(ev - (ev1 if t < K0 else ev2)).max()
    after = err[K0:]
    bad = np.nonzero(~(after < tol))[0]
    delay = (bad[-1] + 1) if bad.size else 0
    delay_txt = f"{delay:6d}" if delay < len(after) else "   >" + str(len(after))
    return delay_txt, np.nanmean(err[K0 + (N - K0) // 2 :])


def main() -> int:
    print(f"jump at sample {K0} of {N}; block_rows={ROWS}, window={WINDOW}, model every 10 samples")
    for noise, tol in ((0.0, 1e-6), (0.01, 5e-3)):
        u, y, ev1, ev2 = data(noise)
        print(f"\noutput noise {noise * 100:.0f} % of std; delay = samples until |eig error| < {tol:g} for good")
        print(f"{'variant':14s} {'delay':>8s} {'mean |eig err| (2nd half)':>27s}")
        for name, cfg in CONFIGS.items():
            delay, mean_err = run(name, cfg, u, y, ev1, ev2, tol)
            print(f"{name:14s} {delay:>8s} {mean_err:27.3e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
