"""Fault injection, estimator API: arguments that are not what they claim, numbers out of range.

Every case asserts the exception class and its message (which names the argument): an array
where one sample belongs, a string, None, a bool, a complex number; finite inputs so large
that the state overflows (a clear ``DivergenceError`` instead of inf then NaN); sizes no
machine can hold (a ``ValueError`` naming the argument and the memory it would need instead of
a ``MemoryError`` asking for terabytes).
"""

from fractions import Fraction

import numpy as np
import pytest
from est_helpers import TS, edwm_io

from estimators import validation
from estimators.edwm import EDWMParams, discretize
from estimators.errors import DivergenceError
from estimators.kalman import FxKalmanFilter
from estimators.observer import PIObserver
from estimators.online_identifier import OnlineIdentifier
from estimators.pipeline import identify, make_estimator
from estimators.recursive import RecursiveN4SID
from estimators.registry import IDENTIFIED_METHODS, METHODS
from estimators.subspace import n4sid

P = EDWMParams()


@pytest.fixture(scope="module")
def identified():
    u, y, _ = edwm_io(2000, seed=3)
    return {m: identify(m, u[:, 0], u[:, 1], y[:, 0], y[:, 1], TS) for m in IDENTIFIED_METHODS}


def _estimator(method, identified):
    if method in IDENTIFIED_METHODS:
        return make_estimator(method, TS, identification=identified[method])
    return make_estimator(method, TS, params=P)


NOT_A_SAMPLE = [
    (
        np.array([100.0, 5.0, 7.0]),
        r"a single real number {unit} \(one sample per call\), got an "
        r"array of shape \(3,\)",
    ),
    (
        np.array([100.0]),
        r"a single real number {unit} \(one sample per call\), got an array of "
        r"shape \(1,\)",
    ),
    (np.ones((1, 1)), r"a single real number {unit} .*, got an array of shape \(1, 1\)"),
    ([100.0], r"a single real number {unit} \(one sample per call\), got a list of length 1"),
    ((1.0, 2.0), r"a single real number {unit} .*, got a tuple of length 2"),
    ("100", r"a real number {unit}, got '100' \(str\)"),
    (None, r"a real number {unit}, got None"),
    (True, r"a real number {unit}, got True \(bool\)"),
    (np.bool_(False), r"a real number {unit}, got .*False"),
    (1 + 2j, r"a real number {unit}, got \(1\+2j\) \(complex\)"),
    (np.complex128(3.0), r"a real number {unit}, got .*complex"),
    (object(), r"a real number {unit}, got <object object"),
]
UNITS = {"U": r"\[V\]", "i": r"\[A\]", "w": r"\[rad/s\]"}


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("arg", ["U", "i", "w"])
@pytest.mark.parametrize("bad, match", NOT_A_SAMPLE, ids=lambda v: type(v).__name__)
def test_update_refuses_what_is_not_one_real_number(identified, method, arg, bad, match):
    est = _estimator(method, identified)
    est.update(100.0, 10.0, 5.0)
    sample = {"U": 100.0, "i": 10.0, "w": 5.0, arg: bad}
    with pytest.raises(ValueError, match=f"^{arg} must be " + match.format(unit=UNITS[arg])):
        est.update(**sample)
    # nothing was consumed: the next good sample continues as if the bad one was never given
    ref = _estimator(method, identified)
    ref.update(100.0, 10.0, 5.0)
    assert est.update(110.0, 11.0, 5.5) == ref.update(110.0, 11.0, 5.5)


@pytest.mark.parametrize("method", METHODS)
def test_update_accepts_every_real_number_type_alike(identified, method):
    """int, numpy scalars, 0-d arrays and Fractions give exactly what the float gives."""
    kinds = [float, int, np.float32, np.float64, np.int64, np.array, Fraction]
    out = []
    for kind in kinds:
        est = _estimator(method, identified)
        out.append([est.update(kind(100), kind(10), kind(5)), est.update(kind(120), kind(12), kind(6))])
    for got in out[1:]:
        assert got == out[0]


@pytest.mark.parametrize("cls", [PIObserver, FxKalmanFilter])
@pytest.mark.parametrize(
    "u, y, match",
    [
        (np.array([100.0, 5.0]), [1.0, 2.0], r"u_t must be a single real number \[V\]"),
        ("x", [1.0, 2.0], r"u_t must be a real number \[V\], got 'x'"),
        (100.0, [1.0, 2.0, 3.0], r"y_t must have shape \(2,\) \[A, rad/s\], got a list of length 3"),
        (100.0, 1.0, r"y_t must have shape \(2,\) \[A, rad/s\], got 1.0"),
        (100.0, ["a", 1.0], r"y_t must be 2 real number\(s\) \[A, rad/s\], got a list of length 2"),
        (100.0, [1 + 1j, 1.0], r"y_t must be 2 real number\(s\)"),
        (100.0, [None, 1.0], r"y_t\[0\] must be a real number \[A, rad/s\], got None"),
        (100.0, np.array([True, False]), r"y_t must be 2 real number\(s\)"),
        (100.0, [[1.0, 2.0], [3.0, 4.0]], r"y_t must have shape \(2,\) \[A, rad/s\], got a list of length 2"),
    ],
)
def test_filters_name_the_bad_argument(cls, u, y, match):
    f = cls.from_params(P, TS)
    with pytest.raises(ValueError, match=match):
        f.update(u, y)
    assert f.n_samples_ == 0


def test_filters_accept_rows_and_columns_of_two():
    for cls in (PIObserver, FxKalmanFilter):
        ref, f = cls.from_params(P, TS), cls.from_params(P, TS)
        for y in ([10.0, 5.0], np.array([[10.0, 5.0]]), np.array([[10.0], [5.0]]), (10, 5)):
            assert f.update(100.0, y) == ref.update(100.0, (10.0, 5.0))


def test_identifiers_name_the_bad_argument():
    rec = RecursiveN4SID(2, 2, 2, 4, "rn4sid")
    with pytest.raises(
        ValueError, match=r"u_t must be 2 real number\(s\), got an array of shape \(2,\) \(dtype complex128\)"
    ):
        rec.update(np.array([1 + 1j, 2.0]), [1.0, 2.0])  # was: imaginary part silently dropped
    with pytest.raises(ValueError, match=r"y_t must have shape \(2,\), got a list of length 3"):
        rec.update([1.0, 2.0], [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match=r"u_t must be 2 real number\(s\), got 'ab'"):
        rec.update("ab", [1.0, 2.0])
    assert rec.n_samples_ == 0
    ident = OnlineIdentifier("csir", TS)
    with pytest.raises(ValueError, match=r"^Fx must be a single real number \[N\]"):
        ident.update(100.0, np.array([1.0, 2.0]), 1.0, 2.0)
    with pytest.raises(ValueError, match=r"^w must be a real number \[rad/s\], got None"):
        ident.update(100.0, 500.0, 1.0, None)


# ---------------------------------------------------------------- overflow and divergence
@pytest.mark.parametrize("method", METHODS)
def test_overflowing_inputs_raise_divergence_and_keep_the_state(identified, method):
    est = _estimator(method, identified)
    est.update(100.0, 10.0, 5.0)
    before = est.update(100.0, 10.0, 5.0)
    with pytest.raises(
        DivergenceError,
        match=r"diverged at sample 2: its state overflowed "
        r"float64 \(Inf/NaN\) although the inputs were finite \(u_t=1e\+308",
    ):
        est.update(1e308, 1e308, -1e308)
    # the state before the bad sample is kept: the filter continues as if it was never given
    ref = _estimator(method, identified)
    ref.update(100.0, 10.0, 5.0)
    assert ref.update(100.0, 10.0, 5.0) == before
    assert est.update(100.0, 10.0, 5.0) == ref.update(100.0, 10.0, 5.0)


@pytest.mark.parametrize("cls", [PIObserver, FxKalmanFilter])
def test_unstable_model_diverges_with_a_verdict_not_nan(cls):
    """A filter whose model has an eigenvalue 1.5 (outside the unit circle), running on its
    model alone (measurements missing, ``nonfinite="skip"``): the state grows like 1.5^k and
    overflows near k = 308 / log10(1.5) = 1750 (the Kalman covariance, growing like 1.5^2k,
    near k = 875); the filter says so there instead of returning inf, then NaN."""
    d = discretize(P, TS)
    f = cls(np.diag([0.9, 1.5]), d.Bd, d.Dd, TS, nonfinite="skip")
    f.update(100.0, (1.0, 1.0))
    out = []
    with pytest.raises(DivergenceError, match=r"diverged at sample (\d+)") as err:
        for _ in range(5000):
            out.append(f.update(100.0, (float("nan"), float("nan"))))
    k = int(err.value.args[0].split("sample ")[1].split(":")[0])
    expected = 1750 if cls is PIObserver else 875
    assert abs(k - expected) < 30 and k == len(out) + 1 and np.isfinite(out).all()
    assert np.isfinite(f.z if cls is FxKalmanFilter else f.x_hat).all()


def test_kalman_no_overflow_warning_and_no_nan(recwarn):
    kf = FxKalmanFilter.from_params(P, TS)
    with pytest.raises(DivergenceError, match="FxKalmanFilter diverged at sample 1"):
        for _ in range(3):
            kf.update(1e300, (1e300, 1e300))
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]
    assert np.isfinite(kf.z).all() and np.isfinite(kf.Pz).all()


def test_identify_is_scale_free_up_to_float_range():
    """identify() divides by the RMS computed without squaring (no overflow): data scaled
    by 1e200 give the same discrete eigenvalues (A does not depend on units)."""
    u, y, _ = edwm_io(2000, seed=5)
    base = identify("csir", u[:, 0], u[:, 1], y[:, 0], y[:, 1], TS)
    big = identify("csir", *(1e200 * a for a in (u[:, 0], u[:, 1], y[:, 0], y[:, 1])), TS)
    np.testing.assert_allclose(big.model.A, base.model.A, rtol=1e-9, atol=1e-12)


def test_n4sid_names_overflowing_data():
    u, y, _ = edwm_io(600, seed=6)
    with pytest.raises(
        ValueError,
        match=r"u and y are too large for float64 \(largest \|u\| = "
        r"1\.\d+e\+153, .*Hankel moments overflow; scale the data",
    ):
        n4sid(u * 1e150, y * 1e150, 2, 10, feedthrough=False)
    with pytest.raises(ValueError, match=r"u contains NaN/Inf \(1 values, first at sample 7\)"):
        bad = u.copy()
        bad[7, 1] = np.inf
        n4sid(bad, y, 2, 10)


# ------------------------------------------------------------------ sizes vs the machine
@pytest.mark.parametrize(
    "make, match",
    [
        (
            lambda: RecursiveN4SID(2, 2, 2, 10, "csir", window=10**10),
            r"^block_rows=10, window=10000000000 would need 3\.0 TiB of memory for the identifier's "
            r"moment matrices and column window, more than this machine has \(.* GiB\); choose a "
            r"smaller value$",
        ),
        (lambda: RecursiveN4SID(2, 2, 2, 10**5, "rn4sid"), r"^block_rows=100000 would need 2\.9 TiB of memory"),
        (lambda: RecursiveN4SID(10**6, 2, 2, 10**6, "ff", beta=0.99), r"^block_rows=1000000 would need 291\.0 TiB"),
        (
            lambda: identify("cffsir", *np.ones((4, 50)), TS, window=10**12),
            r"^block_rows=2, window=1000000000000 would need 65\.5 TiB",
        ),
        (
            lambda: make_estimator(
                "cffsir",
                TS,
                identification=identify("cffsir", *edwm_io(1500, seed=7)[0].T, *edwm_io(1500, seed=7)[1].T, TS),
                accept_samples=10**12,
            ),
            r"^accept_samples=1000000000000 would need 43\.7 TiB of memory for the online acceptance "
            r"test's sample buffer",
        ),
        (
            lambda: n4sid(np.zeros((2_000_000, 2)), np.zeros((2_000_000, 2)), 2, 20_000),
            r"^block_rows=20000 with N=2000000 samples would need .* TiB of memory for the block "
            r"Hankel data and its moments",
        ),
    ],
)
def test_sizes_beyond_the_machine_are_refused_before_allocating(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_the_memory_limit_is_this_machines(monkeypatch):
    """The limit is the physical memory (1 MB here); where the OS does not say, no check."""
    monkeypatch.setattr(validation, "_MEMORY", 1_000_000)
    with pytest.raises(
        ValueError,
        match=r"window=5000 would need 1\.6 MiB .* more than this "
        r"machine has \(976\.6 KiB\)",
    ):
        RecursiveN4SID(2, 2, 2, 10, "csir", window=5000)
    monkeypatch.setattr(validation, "_MEMORY", None)
    RecursiveN4SID(2, 2, 2, 10, "csir", window=5000)
    assert validation.machine_memory() is None or validation.machine_memory() > 2**20
