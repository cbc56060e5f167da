"""Per-sample cost of the recursive subspace identifiers against re-running batch N4SID.

Prints, for n = 2, m = 2, l = 2, block_rows = 10, window = 500 (the issue's configuration):
the median per-sample cost of ``RecursiveN4SID.update`` for every variant with model extraction
every sample and every 10 samples [us], the cost of one batch ``n4sid`` over the same window
[us], their ratio (median of per-repeat ratios, the batch timed next to each repeat); the same
with the structured extraction in the configuration the pipeline uses (``block_rows`` = 2,
window 1000); the per-wheel estimators of ``estimators.pipeline`` of every identified method in
mode 3 (online, the default of ``make_estimator``) and mode 2 (what the default campaign runs);
and a breakdown of where the time goes (column update vs model extraction).

Both paths of ``RecursiveN4SID`` are timed: its kernels (:mod:`estimators._rec_update`,
:mod:`estimators._rec_extract`) compiled by numba and the same kernels interpreted
(``FXBENCH_NO_NUMBA=1``). The batch baseline is the library's own ``estimators.subspace.n4sid``
(numpy: Hankel moments by one BLAS product, Cholesky, ``eigh`` of ``Xi``, least squares),
unchanged. The first-call compile cost of the kernels is measured in a fresh process with an
empty numba cache, then with the cache.

Times are CPU times of this process (``time.process_time``), so that other jobs on a shared
machine inflate them less than wall-clock times would; the load average is printed.

Run:  python benchmarks/bench_subspace.py [--repeats 5] [--samples 2000]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# one BLAS thread (set before numpy loads OpenBLAS): the matrices are tiny, and BLAS threads on
# a loaded 2-core machine made one 40x509x40 product (batch n4sid) 50x slower (measured)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from estimators import _jit  # noqa: E402
from estimators.edwm import EDWMParams, discretize  # noqa: E402
from estimators.pipeline import identify, make_estimator  # noqa: E402
from estimators.recursive import RecursiveN4SID  # noqa: E402
from estimators.registry import IDENTIFIED_METHODS  # noqa: E402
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
    u = np.column_stack([100 + 20 * np.sign(rng.standard_normal(N)), 600 + 200 * rng.standard_normal(N)])
    B = np.hstack([d.Bd, d.Dd])
    x = np.zeros(2)
    y = np.empty((N, 2))
    for t in range(N):
        y[t] = x
        x = d.Ad @ x + B @ u[t]
    y += 0.01 * y.std(axis=0) * rng.standard_normal(y.shape)
    return u, y


#: the structured extraction as the pipeline configures it (estimators.pipeline.SUBSPACE_DEFAULTS)
STRUCTURED = dict(rows=2, window=1000)


def per_sample_us(
    variant: str, update_every: int, u, y, warm: int, repeats: int, compiled: bool = True, structured: bool = False
) -> float:
    times = []
    for _ in range(repeats):
        cfg = dict(VARIANTS[variant])
        rows = ROWS
        if structured:
            rows = STRUCTURED["rows"]
            if cfg["window"] is not None:
                cfg["window"] = STRUCTURED["window"]
            cfg["extraction"] = "structured"
        rec = RecursiveN4SID(N_ORDER, M_IN, L_OUT, rows, variant, update_every=update_every, feedthrough=False, **cfg)
        if not compiled:
            rec._kern = _jit.interpreted()  # as with FXBENCH_NO_NUMBA=1
        for t in range(warm):
            rec.update(u[t], y[t])
        t0 = time.process_time()
        for t in range(warm, len(u)):
            rec.update(u[t], y[t])
        times.append((time.process_time() - t0) / (len(u) - warm) * 1e6)
        if compiled and not rec.compiled:
            raise RuntimeError("the compiled kernels are not in use (numba missing?)")
    return statistics.median(times)


def compile_cost_s() -> tuple[float, float]:
    """First-call kernel compile time [s] in a fresh process: empty cache, then cached."""
    code = (
        "import numpy as np; from estimators import _jit as K; "
        "from estimators.recursive import RecursiveN4SID as R; "
        "r = R(2, 2, 2, 3, 'rn4sid'); r.update(np.zeros(2), np.zeros(2)); "
        "print(K.compile_seconds())"
    )
    root = str(Path(__file__).resolve().parents[1])
    out = []
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache, "PYTHONPATH": root}
        env.pop("FXBENCH_NO_NUMBA", None)
        for _ in range(2):
            res = subprocess.run(
                [sys.executable, "-c", code], env=env, cwd=root, capture_output=True, text=True, check=True
            )
            out.append(float(res.stdout.strip().splitlines()[-1]))
    return out[0], out[1]


def batch_us(u, y, repeats: int) -> float:
    span = WINDOW + ROWS - 1
    times = []
    for r in range(repeats):
        s = 1000 + r
        t0 = time.process_time()
        for k in range(20):
            n4sid(u[s + k : s + k + span], y[s + k : s + k + span], N_ORDER, ROWS, feedthrough=False)
        times.append((time.process_time() - t0) / 20 * 1e6)
    return statistics.median(times)


def paired(variant: str, update_every: int, u, y, warm: int, repeats: int, compiled: bool) -> tuple[float, float]:
    """Median per-sample cost [us] and median ratio batch / recursive, the batch re-run timed
    right before each recursive repeat (so that both see the same machine load)."""
    times, ratios = [], []
    for _ in range(repeats):
        tb = batch_us(u, y, 1)
        t = per_sample_us(variant, update_every, u, y, warm, 1, compiled)
        times.append(t)
        ratios.append(tb / t)
    return statistics.median(times), statistics.median(ratios)


def extraction_us(u, y, repeats: int) -> tuple[float, float]:
    """Numpy model extraction alone and the ``eigh`` of ``Xi`` inside it [us]."""
    rec = RecursiveN4SID(
        N_ORDER, M_IN, L_OUT, ROWS, "cffsir", update_every=10**9, feedthrough=False, **VARIANTS["cffsir"]
    )
    for t in range(min(1500, len(u))):
        rec.update(u[t], y[t])
    mi = M_IN * ROWS
    Xi, H = rec._S[mi:, mi:].copy(), rec._S[mi:, :mi].copy()
    times = []
    for _ in range(repeats):
        t0 = time.process_time()
        for _ in range(200):
            extract_model(Xi, H, N_ORDER, M_IN, L_OUT, ROWS, row_beta=rec.row_beta, feedthrough=False)
        times.append((time.process_time() - t0) / 200 * 1e6)
    eig = []
    for _ in range(repeats):
        t0 = time.process_time()
        for _ in range(200):
            np.linalg.eigh(Xi)
        eig.append((time.process_time() - t0) / 200 * 1e6)
    return statistics.median(times), statistics.median(eig)


def compiled_extraction_us(u, y, repeats: int) -> tuple[float, float]:
    """Cost of one compiled extraction [us] (update_every=10 minus no extraction) and the mean
    number of subspace iterations it needed (extractions that fell back to the full eigh are
    left out of the mean and counted apart)."""
    warm = 1000
    iters = []
    rec = RecursiveN4SID(N_ORDER, M_IN, L_OUT, ROWS, "cffsir", update_every=10, feedthrough=False, **VARIANTS["cffsir"])
    for t in range(len(u)):
        if rec.update(u[t], y[t]) and t >= warm:
            iters.append(rec.subspace_iterations_)
    t10 = per_sample_us("cffsir", 10, u, y, warm, repeats)
    t0 = per_sample_us("cffsir", 10**9, u, y, warm, repeats)
    fallbacks = sum(1 for k in iters if k < 0)
    if fallbacks:
        print(f"  ({fallbacks} of {len(iters)} extractions fell back to the full eigh)")
    warm_started = [k for k in iters if k >= 0]
    return (t10 - t0) * 10, statistics.mean(warm_started) if warm_started else float("nan")


def per_wheel_us(method: str, u, y, repeats: int, compiled: bool, online: bool = True) -> float:
    """CPU time per ``update(U, i, w)`` [us] of the per-wheel estimator: mode 3 (online: the
    identifier with its defaults + improved PIO + model acceptance test) or mode 2 (the
    improved PIO on the offline model)."""
    n_id = 3000
    res = identify(method, u[:n_id, 0], u[:n_id, 1], y[:n_id, 0], y[:n_id, 1], 1e-3)
    times = []
    for _ in range(repeats):
        est = make_estimator(method, 1e-3, identification=res, online=online)
        rec = est.identifier.rec if online else None
        kernels = rec is not None
        if kernels and not compiled:
            rec._kern = _jit.interpreted()
        t0 = time.process_time()
        for t in range(n_id, len(u)):
            est.update(u[t, 0], y[t, 0], y[t, 1])
        times.append((time.process_time() - t0) / (len(u) - n_id) * 1e6)
        if kernels and rec.compiled != compiled:
            raise RuntimeError("unexpected implementation in use")
    return statistics.median(times)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--samples", type=int, default=2000, help="timed samples per repeat (at least 500)")
    args = ap.parse_args(argv)
    if args.samples < 500 or args.repeats < 1:
        ap.error("--samples must be >= 500 and --repeats >= 1")
    warm = 1000
    u, y = edwm_data(warm + args.samples)
    print(
        f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; "
        f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}"
    )
    print(
        f"n={N_ORDER} m={M_IN} l={L_OUT} block_rows={ROWS} window={WINDOW}; "
        f"median of {args.repeats} repeats x {args.samples} samples"
    )
    if not _jit.numba_enabled():
        print("numba not available or FXBENCH_NO_NUMBA set: only the interpreted kernels are timed")
    else:
        first, cached = compile_cost_s()
        print(
            f"kernel compile on first use: {first:.2f} s (empty cache), {cached:.2f} s (numba cache of this checkout)"
        )
    tb = batch_us(u, y, args.repeats)
    print(f"batch estimators.subspace.n4sid (numpy) over one window ({WINDOW + ROWS - 1} samples): {tb:9.1f} us")
    paths = [("interpreted", False)]
    if _jit.numba_enabled():
        paths.insert(0, ("compiled", True))
    for label, compiled in paths:
        print(f"RecursiveN4SID.update, {label} path [us per sample]")
        print(
            f"{'variant':8s} {'every 1':>9s} {'every 10':>9s} {'no extr.':>9s} "
            f"{'batch/rec(1)':>13s} {'batch/rec(10)':>14s}"
        )
        for v in VARIANTS:
            t1, r1 = paired(v, 1, u, y, warm, args.repeats, compiled)
            t10, r10 = paired(v, 10, u, y, warm, args.repeats, compiled)
            t0 = per_sample_us(v, 10**9, u, y, warm, args.repeats, compiled)
            print(f"{v:8s} {t1:9.1f} {t10:9.1f} {t0:9.1f} {r1:13.1f} {r10:14.1f}")
    for label, compiled in paths:
        print(
            f"RecursiveN4SID.update, structured extraction (block_rows={STRUCTURED['rows']}, "
            f"window {STRUCTURED['window']}), {label} path [us per sample]"
        )
        print(f"{'variant':8s} {'every 1':>9s} {'every 10':>9s} {'no extr.':>9s}")
        for v in VARIANTS:
            ts = [per_sample_us(v, e, u, y, warm, args.repeats, compiled, structured=True) for e in (1, 10, 10**9)]
            print(f"{v:8s} {ts[0]:9.1f} {ts[1]:9.1f} {ts[2]:9.1f}")
    uw, yw = edwm_data(3000 + args.samples, seed=1)
    for label, compiled in paths:
        for online in (True, False):
            figs = ", ".join(
                f"{m} {per_wheel_us(m, uw, yw, args.repeats, compiled, online):.1f}" for m in IDENTIFIED_METHODS
            )
            mode = "mode 3 (online)" if online else "mode 2"
            print(f"per-wheel estimator update(U, i, w), {mode}, {label} path [us]: {figs}")
    te, teig = extraction_us(u, y, args.repeats)
    print(
        f"numpy model extraction alone: {te:.1f} us (of which eigh of the {L_OUT * ROWS}x"
        f"{L_OUT * ROWS} Xi: {teig:.1f} us)"
    )
    if _jit.numba_enabled():
        tc, iters = compiled_extraction_us(u, y, args.repeats)
        print(
            f"compiled model extraction alone (every 10 samples, warm start): {tc:.1f} us, "
            f"{iters:.2f} subspace iterations on average"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
