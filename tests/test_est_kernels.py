"""Compiled kernels (numba) of RecursiveN4SID == the same kernels interpreted == the batch formulas."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from est_helpers import (
    assert_recovers_edwm,
    batch_weights,
    edwm_io,
    random_stable_system,
    rel_err,
    simulate_lti,
)

from estimators import _jit
from estimators.recursive import RecursiveN4SID
from estimators.subspace_core import batch_compression, extract_model

ROOT = Path(__file__).resolve().parents[1]

needs_numba = pytest.mark.skipif(not _jit.numba_enabled(), reason="numba not installed or FXBENCH_NO_NUMBA set")

I_ROWS = 6


def _pair(*args, **kwargs):
    """The same identifier twice: compiled kernels and the same kernels interpreted."""
    fast = RecursiveN4SID(*args, **kwargs)
    slow = RecursiveN4SID(*args, **kwargs)
    slow._kern = _jit.interpreted()  # what FXBENCH_NO_NUMBA=1 selects for the whole process
    return fast, slow


def _noisy_edwm(N, seed):
    u, y, _ = edwm_io(N, seed=seed)
    rng = np.random.default_rng(seed + 100)
    return u, y + 0.01 * y.std(axis=0) * rng.standard_normal(y.shape)


CASES = [
    ("rn4sid", 1.0, None, 10**9),
    ("ff", 0.99, None, 10**9),
    ("csir", 1.0, 200, 10**9),
    ("cffsir", 0.99, 200, 10**9),
    ("cffsir", 0.95, 100, 700),  # with exact refreshes in between
    ("aff", 0.995, 200, 10**9),
]


@needs_numba
@pytest.mark.parametrize("variant,beta,window,refresh", CASES, ids=[f"{c[0]}-{c[1]}-{c[3]}" for c in CASES])
def test_compiled_equals_interpreted_and_batch(variant, beta, window, refresh):
    u, y = _noisy_edwm(1600, seed=21)
    fast, slow = _pair(
        2,
        2,
        2,
        I_ROWS,
        variant,
        beta=beta,
        window=window,
        update_every=7,
        refresh_every=refresh,
        feedthrough=(variant == "csir"),
    )
    worst = 0.0
    for t in range(len(u)):
        new_f = fast.update(u[t], y[t])
        new_s = slow.update(u[t], y[t])
        assert new_f == new_s
        assert fast.beta_ == pytest.approx(slow.beta_, rel=1e-12, abs=0)
        if new_f:
            mf, ms = fast.model(), slow.model()
            for name in "ABCD":
                a, b = getattr(mf, name), getattr(ms, name)
                scale = max(np.abs(b).max(), 1e-300)
                worst = max(worst, np.abs(a - b).max() / scale)
            n = mf.n
            sv = ms.singular_values
            np.testing.assert_allclose(mf.singular_values[:n], sv[:n], rtol=0, atol=1e-11 * sv[0])
    assert fast.compiled and not slow.compiled
    # the same operations in the same order: equal up to an ulp of the transcendental
    # functions (libm interpreted, LLVM compiled) and integer powers
    assert worst < 1e-12
    assert fast.n_columns_ == slow.n_columns_ == len(u) - I_ROWS + 1
    for name in ("P", "G", "H", "Xi"):
        assert rel_err(getattr(fast, name), getattr(slow, name)) < 1e-12, name
    np.testing.assert_array_equal(fast._S, fast._S.T)  # exactly symmetric
    # both equal the batch formula over the data they represent
    ncol = fast.n_columns_
    if variant == "aff":
        w = np.zeros(ncol)
        w[-window:] = fast.column_weights()
    else:
        w = batch_weights(beta, window, ncol)
    ref = batch_compression(u, y, I_ROWS, w, row_beta=fast.row_beta)
    for name in ("P", "G", "H", "Xi"):
        assert rel_err(getattr(fast, name), getattr(ref, name)) < 1e-9, name


@needs_numba
def test_compiled_extraction_fallback_to_full_eigh():
    """Without subspace iterations the kernel falls back to eigh: same models."""
    u, y = _noisy_edwm(900, seed=5)
    fast, slow = _pair(2, 2, 2, 10, "cffsir", beta=0.99, window=300, update_every=10)
    fast.SUBSPACE_MAXITER = 0
    for t in range(len(u)):
        fast.update(u[t], y[t])
        slow.update(u[t], y[t])
    assert fast.compiled and fast.subspace_iterations_ == -1  # -1: full eigh was used
    for name in "ABCD":
        np.testing.assert_allclose(getattr(fast.model(), name), getattr(slow.model(), name), rtol=1e-10, atol=1e-12)


@needs_numba
def test_compiled_model_recovers_true_system_noise_free():
    u, y, d = edwm_io(1500, seed=5)
    rec = RecursiveN4SID(2, 2, 2, 10, "cffsir", beta=0.995, window=200, update_every=3, feedthrough=False)
    for t in range(len(u)):
        if rec.update(u[t], y[t]) and t > 1400:
            break  # the model belongs to the current Xi
    assert rec.compiled and t < len(u) - 1
    model = rec.model()
    assert_recovers_edwm(model, d)
    # the batch extraction of the same compression gives the same realisation (sign convention)
    ref = extract_model(rec.Xi, rec.H, 2, 2, 2, 10, row_beta=rec.row_beta, feedthrough=False).model
    for name in "ABC":
        np.testing.assert_allclose(getattr(model, name), getattr(ref, name), rtol=1e-9, atol=1e-12)


@needs_numba
def test_compiled_excitation_loss_and_nonfinite_skip_match_interpreted():
    """Constant input after exciting data: the downdate fails in both paths the same way."""
    rng = np.random.default_rng(3)
    N = 700
    u = rng.standard_normal((N, 2))
    u[400:] = 1.0
    y = rng.standard_normal((N, 2))
    y[250] = np.nan
    fast, slow = _pair(2, 2, 2, 4, "csir", window=60, update_every=5, nonfinite="skip")
    for t in range(N):
        assert fast.update(u[t], y[t]) == slow.update(u[t], y[t])
    assert fast.n_skipped_ == slow.n_skipped_ == 1
    assert fast.excitation_losses_ == slow.excitation_losses_ >= 1
    assert fast.excitation_ok_ is slow.excitation_ok_ is False
    assert fast.last_error_ == slow.last_error_
    assert "insufficient excitation" in fast.last_error_


@needs_numba
def test_compiled_nonfinite_raise_leaves_state_untouched():
    fast = RecursiveN4SID(2, 2, 2, 4, "rn4sid")
    rng = np.random.default_rng(0)
    for _ in range(50):
        fast.update(rng.standard_normal(2), rng.standard_normal(2))
    S = fast._S.copy()
    n = fast.n_samples_
    with pytest.raises(ValueError, match=r"non-finite sample at sample 50"):
        fast.update(np.array([np.inf, 0.0]), np.zeros(2))
    assert fast.n_samples_ == n
    np.testing.assert_array_equal(fast._S, S)


def _run_python(code: str, env_extra: dict) -> str:
    env = {**os.environ, **env_extra, "PYTHONPATH": str(ROOT)}
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120, cwd=ROOT)
    assert res.returncode == 0, res.stderr
    return res.stdout.strip()


def test_numba_is_not_imported_at_import_time_and_env_switch():
    code = (
        "import sys, numpy as np\n"
        "import estimators.recursive as r, estimators.pipeline\n"
        "print('numba' in sys.modules)\n"
        "rec = r.RecursiveN4SID(2, 2, 2, 3, 'rn4sid')\n"
        "rec.update(np.zeros(2), np.zeros(2))\n"
        "print(rec.compiled)\n"
    )
    out = _run_python(code, {"FXBENCH_NO_NUMBA": "1"}).splitlines()
    assert out == ["False", "False"]


@pytest.mark.parametrize("how", ["deepcopy", "pickle"])
def test_copies_continue_like_the_original(how):
    """A copy (the online estimators continue from a deep copy) owns its arrays and kernels."""
    import copy
    import pickle

    u, y = _noisy_edwm(700, seed=8)
    rec = RecursiveN4SID(2, 2, 2, 6, "cffsir", beta=0.99, window=120, update_every=5)
    for t in range(400):
        rec.update(u[t], y[t])
    twin = copy.deepcopy(rec) if how == "deepcopy" else pickle.loads(pickle.dumps(rec))
    assert np.shares_memory(twin._ub, twin._buf) and not np.shares_memory(twin._buf, rec._buf)
    for t in range(400, 700):
        assert rec.update(u[t], y[t]) == twin.update(u[t], y[t])
    np.testing.assert_array_equal(twin._S, rec._S)
    for name in "ABCD":
        np.testing.assert_array_equal(getattr(twin.model(), name), getattr(rec.model(), name))


@needs_numba
@pytest.mark.parametrize("n,m,l,variant", [(3, 1, 2, "cffsir"), (1, 2, 1, "ff"), (4, 3, 3, "aff")])
def test_compiled_equals_interpreted_other_dimensions(n, m, l, variant):  # noqa: E741
    A, B, C, D = random_stable_system(n, m, l, seed=n + 10 * m)
    rng = np.random.default_rng(n)
    u = rng.standard_normal((900, m))
    y = simulate_lti(A, B, C, D, u) + 1e-3 * rng.standard_normal((900, l))
    kw = dict(beta=0.99) if variant == "ff" else dict(beta=0.995, window=250)
    fast, slow = _pair(n, m, l, 5, variant, update_every=4, **kw)
    models = 0
    for t in range(len(u)):
        new = fast.update(u[t], y[t])
        assert new == slow.update(u[t], y[t])
        if new:
            models += 1
            for name in "ABCD":
                np.testing.assert_allclose(
                    getattr(fast.model(), name), getattr(slow.model(), name), rtol=1e-9, atol=1e-11
                )
    assert models > 100 and fast.compiled
    np.testing.assert_allclose(np.sort_complex(fast.eigenvalues()), np.sort_complex(np.linalg.eigvals(A)), atol=2e-2)


@needs_numba
def test_compiled_update_accepts_the_same_inputs_as_interpreted():
    """Lists, ints, column vectors and read-only arrays: converted, same result; bad lengths
    raise the same error in both paths."""
    rng = np.random.default_rng(4)
    u = rng.integers(-5, 5, (200, 2))
    y = rng.standard_normal((200, 2))
    fast, slow = _pair(2, 2, 2, 4, "rn4sid", update_every=3)
    for t in range(200):
        ut = [u[t], u[t].tolist(), u[t].reshape(2, 1), u[t].astype(float)][t % 4]
        yt = y[t].copy()
        if t % 5 == 0:
            yt.flags.writeable = False
        assert fast.update(ut, yt) == slow.update(u[t], y[t])
    np.testing.assert_array_equal(fast._S, fast._S.T)
    assert rel_err(fast.Xi, slow.Xi) < 1e-12
    for rec in (fast, slow):
        with pytest.raises(ValueError, match=r"u_t must have shape \(2,\), got an array of shape \(3,\)"):
            rec.update(np.zeros(3), np.zeros(2))
    assert fast.n_samples_ == slow.n_samples_ == 200


def test_pickled_identifier_continues_in_another_process():
    """Process pools ship identifiers by pickle: no kernel objects travel, the receiving
    process compiles/loads its own and continues exactly like the sender."""
    import pickle

    rng = np.random.default_rng(9)
    u, y = rng.standard_normal((400, 2)), rng.standard_normal((400, 2))
    rec = RecursiveN4SID(2, 2, 2, 6, "cffsir", beta=0.99, window=100, update_every=5)
    for t in range(300):
        rec.update(u[t], y[t])
    blob = pickle.dumps((rec, u[300:], y[300:]))
    assert b"numba" not in blob
    for t in range(300, 400):
        rec.update(u[t], y[t])
    code = (
        "import pickle, sys\n"
        "rec, u, y = pickle.loads(sys.stdin.buffer.read())\n"
        "for a, b in zip(u, y):\n"
        "    rec.update(a, b)\n"
        "sys.stdout.buffer.write(pickle.dumps((rec._S, rec.model().A, rec.compiled)))\n"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    res = subprocess.run([sys.executable, "-c", code], input=blob, capture_output=True, env=env, timeout=120, cwd=ROOT)
    assert res.returncode == 0, res.stderr.decode()
    S, A, compiled = pickle.loads(res.stdout)
    assert compiled == rec.compiled
    np.testing.assert_array_equal(S, rec._S)
    np.testing.assert_array_equal(A, rec.model().A)


@needs_numba
@pytest.mark.parametrize("method", ["csir", "aff", "rls", "riv"])
def test_online_identifier_compiled_equals_interpreted(method):
    """One kernel call per sample (prefilter, scales, identifier): the same numbers
    interpreted, for the subspace and the regression identifiers, across a break."""
    from estimators.pipeline import make_identifier

    u, y = _noisy_edwm(1500, seed=31)
    kw = {"window": 300} if method in ("csir", "aff") else {}
    fast, slow = (make_identifier(method, 1e-3, prefilter=20.0, scales=(100, 600, 50, 40), **kw) for _ in range(2))
    slow.rec._kern = _jit.interpreted()
    for t in range(len(u)):
        if t == 700:
            fast.break_sequence(at_rest=False)
            slow.break_sequence(at_rest=False)
        a = fast.update(float(u[t, 0]), float(u[t, 1]), float(y[t, 0]), float(y[t, 1]))
        b = slow.update(float(u[t, 0]), float(u[t, 1]), float(y[t, 0]), float(y[t, 1]))
        assert a == b
    assert fast.rec.compiled and not slow.rec.compiled
    for name in "AB":
        np.testing.assert_array_equal(getattr(fast.model_physical(), name), getattr(slow.model_physical(), name))
