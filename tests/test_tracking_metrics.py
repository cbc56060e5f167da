"""Tracking metrics against theory and against an independent computation from the traces
(testbench/sim/tracking_metrics.py, testbench/campaign/tracking.py)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
import scipy.linalg

from estimators.edwm import EDWMParams
from estimators.pipeline import identify
from testbench.campaign.tracking import mechanical_parameters, true_eigenvalues
from testbench.sim.metrics import MetricsError
from testbench.sim.tracking_metrics import (
    BAND,
    CENSORED,
    track_delay,
    track_delay_censored,
    track_spread,
    tracked_eigenvalue,
    tracking_metrics,
)

TS = 1e-3


def _zoh(p: EDWMParams):
    """Exact ZOH model of the linear EDWM, x = [i, w], u = [U, Fx] (scipy expm of the
    augmented matrix, independent of estimators.edwm)."""
    A = np.array([[-p.R / p.L, -p.Ka / p.L], [p.Kt / p.J, -p.b / p.J]])
    B = np.array([[1.0 / p.L, 0.0], [0.0, -p.r / p.J]])
    M = np.zeros((4, 4))
    M[:2, :2], M[:2, 2:] = A, B
    E = scipy.linalg.expm(M * TS)
    return E[:2, :2], E[:2, 2:]


def _simulate(params_of_k, n: int, seed: int = 0, U0: float = 60.0, F0: float = 150.0):
    """Noise-free discrete EDWM driven by a voltage PRBS around 60 V and a random force around
    150 N (both held over each sample, as the ZOH model assumes); ``params_of_k(k)`` are the
    plant's parameters at sample k."""
    rng = np.random.default_rng(seed)
    U = U0 + 20.0 * np.sign(rng.standard_normal(n))
    F = F0 + 60.0 * rng.standard_normal(n)
    x = np.array([40.0, 50.0])
    X = np.empty((n, 2))
    cache = {}
    for k in range(n):
        X[k] = x
        p = params_of_k(k)
        if p not in cache:
            cache[p] = _zoh(p)
        Ad, Bd = cache[p]
        x = Ad @ x + Bd @ np.array([U[k], F[k]])
    return U, F, X[:, 0], X[:, 1]


def _true_track(params_of_k, n: int) -> np.ndarray:
    out = np.empty((n, 2), dtype=complex)
    for k in range(n):
        ev = np.linalg.eigvals(_zoh(params_of_k(k))[0])
        out[k] = ev[np.argsort(-ev.real)]  # mechanical (slow) first
    return out


def _paired(est: np.ndarray, true: np.ndarray) -> np.ndarray:
    direct = np.abs(est - true).sum(axis=1)
    swapped = np.abs(est[:, ::-1] - true).sum(axis=1)
    return np.where((swapped < direct)[:, None], est[:, ::-1], est)


def test_noise_free_time_invariant_run_gives_eig_err_at_rounding_level():
    p = EDWMParams()
    n = 3000
    U, F, i, w = _simulate(lambda k: p, n)
    true = _true_track(lambda k: p, n)
    for method, kw in (("rls", {}), ("csir", {"window": 1000})):
        ident = identify(method, U, F, i, w, TS, beta=1.0, update_every=10, **kw)
        est = _paired(ident.eigenvalue_track, true)
        late = slice(2000, None)  # every window full
        err = np.mean(np.abs(est[late] - true[late]))
        assert err < 1e-9, (method, err)
        # and the spread over that stationary stretch is at rounding level too
        t = np.arange(n) * TS
        e, tr = tracked_eigenvalue(est, true, "mechanical")
        assert track_spread(t, e, tr, 2.0, 3.0) < 1e-10


@pytest.mark.parametrize("beta", [0.99, 0.995, 0.998])
def test_forgetting_recursion_delay_matches_its_memory_time_constant(beta):
    """A step of R (0.25 -> 0.275 Ohm) at 3 s: with forgetting factor beta the data before the
    step keep the weight beta^n after n samples, so the identified electrical eigenvalue is
    within 10 % of the step once beta^n = 0.1, after tau ln 10 with tau = Ts / (1 - beta).
    The theory holds for regressors whose statistics the step leaves alone: zero-mean inputs
    and a small step (a larger one changes the current's variance, which weights the data after
    the step differently: +40 % R with inputs around 60 V and 150 N gave 1.55 tau ln 10 at
    beta = 0.99)."""
    n, k_step = 7000, 3000
    p0, p1 = EDWMParams(R=0.25), EDWMParams(R=0.275)
    law = lambda k: p0 if k < k_step else p1  # noqa: E731
    U, F, i, w = _simulate(law, n, seed=3, U0=0.0, F0=0.0)
    true = _true_track(law, n)
    ident = identify("rls", U, F, i, w, TS, beta=beta, update_every=1)
    est = _paired(ident.eigenvalue_track, true)
    t = np.arange(n) * TS
    e, tr = tracked_eigenvalue(est, true, "electrical")
    delay = track_delay(t, e, tr, k_step * TS)
    tau = TS / (1.0 - beta)
    assert delay == pytest.approx(tau * math.log(1.0 / BAND), rel=0.2), (delay, tau)


def test_forgetting_recursion_cut_before_it_settles_is_censored_at_the_stretch():
    """The same planted R step with beta = 0.998 (settles after tau ln 10 = 1.15 s), the run cut
    0.5 s after the step: the delay is right-censored, its value the 0.5 s stretch; the uncut
    run settles, with a delay longer than that stretch (the censored value is a lower bound)."""
    beta, n, k_step = 0.998, 7000, 3000
    p0, p1 = EDWMParams(R=0.25), EDWMParams(R=0.275)
    law = lambda k: p0 if k < k_step else p1  # noqa: E731
    U, F, i, w = _simulate(law, n, seed=3, U0=0.0, F0=0.0)
    true = _true_track(law, n)
    est = _paired(identify("rls", U, F, i, w, TS, beta=beta, update_every=1).eigenvalue_track, true)
    t = np.arange(n) * TS
    e, tr = tracked_eigenvalue(est, true, "electrical")
    cut = k_step + 501  # samples up to 0.5 s after the step
    delay, censored = track_delay_censored(t[:cut], e[:cut], tr[:cut], k_step * TS)
    assert censored and delay == pytest.approx(0.5, abs=1e-9)
    full, full_censored = track_delay_censored(t, e, tr, k_step * TS)
    assert not full_censored and full > delay
    assert full == pytest.approx(TS / (1.0 - beta) * math.log(1.0 / BAND), rel=0.2)


def _brute_delay(t, est, true, t_step, band):
    """track_delay by its definition, scanning forward: the first time after the step from
    which every later estimate is inside the band."""
    k0 = next(k for k in range(len(t)) if t[k] >= t_step)
    step = abs(true[k0] - true[k0 - 1])
    for k in range(k0, len(t)):
        if all(abs(est[j] - true[j]) <= band * step for j in range(k, len(t))):
            return t[k] - t_step
    return math.nan


def test_metrics_from_tracks_equal_an_independent_computation():
    """tracking_metrics on a tracks table equals the definitions evaluated directly."""
    rng = np.random.default_rng(7)
    t = np.round(np.arange(0.01, 6.0, 0.01), 10)
    mech = np.where(t < 3.0, 0.9978, 0.9989) + 0j
    elec = 0.78 - 0.01 * t / 6 + 0j
    # an estimate that relaxes to the step with time constant 0.3 s plus jitter
    lag = np.where(t < 3.0, 0.0, (0.9978 - 0.9989) * np.exp(-(t - 3.0) / 0.3))
    est_mech = mech + lag + 2e-6 * rng.standard_normal(t.size)
    est_elec = elec + 1e-3 * rng.standard_normal(t.size)
    est = np.stack([est_elec, est_mech], axis=1)  # columns swapped: pairing by the truth's order
    tr_pair = np.stack([elec, mech], axis=1)
    rows = []
    for k in range(2):
        rows.append(
            pd.DataFrame(
                {
                    "t": t,
                    "method": "rls",
                    "wheel": "FL",
                    "k": k,
                    "eig_re": est[:, k].real,
                    "eig_im": est[:, k].imag,
                    "true_re": tr_pair[:, k].real,
                    "true_im": tr_pair[:, k].imag,
                    "scored": True,
                }
            )
        )
    tracks = pd.concat(rows, ignore_index=True)
    spec = {"eigenvalue": "mechanical", "step_time": 3.0, "stationary": (1.0, 3.0)}
    m = tracking_metrics(tracks, "track_step", "clean", spec).set_index(["wheel", "metric"])["value"]
    expected_delay = _brute_delay(t, est_mech, mech, 3.0, BAND)
    sel = (t >= 1.0) & (t <= 3.0)
    d = est_mech[sel] - mech[sel]
    expected_spread = math.sqrt(sum(abs(x - d.mean()) ** 2 for x in d) / d.size)
    assert m[("FL", "track_delay")] == pytest.approx(expected_delay, abs=1e-12)
    assert m[("mean", "track_delay")] == m[("FL", "track_delay")]
    assert m[("FL", "track_spread")] == pytest.approx(expected_spread, rel=1e-12)
    assert m[("FL", CENSORED)] == 0.0 and m[("mean", CENSORED)] == 0.0  # it settles
    # the same tracks cut 0.5 s after the step (before the relaxation enters the band):
    # censored at the stretch, the last recorded time after the step minus the step time
    cut = tracks[tracks["t"] <= 3.5]
    mc = tracking_metrics(cut, "track_step", "clean", spec).set_index(["wheel", "metric"])["value"]
    assert mc[("FL", CENSORED)] == 1.0
    assert mc[("FL", "track_delay")] == pytest.approx(t[t <= 3.5][-1] - 3.0, abs=1e-12)
    assert math.isnan(_brute_delay(t[t <= 3.5], est_mech[t <= 3.5], mech[t <= 3.5], 3.0, BAND))
    # the exponential relaxation enters 10 % of the step after about 0.3 ln 10 s
    assert expected_delay == pytest.approx(0.3 * math.log(10), abs=0.05)


def test_delay_is_censored_when_the_estimate_never_settles_and_nan_for_a_zero_step():
    t = np.arange(10) * 0.1
    true = np.where(t < 0.5, 1.0, 2.0) + 0j
    est = np.full(10, 1.0 + 0j)  # frozen: never reaches the new value
    # the delay is longer than the post-step stretch 0.5 .. 0.9 s: that stretch, flagged
    assert track_delay_censored(t, est, true, 0.5) == (pytest.approx(0.4, abs=1e-12), True)
    assert track_delay(t, est, true, 0.5) == pytest.approx(0.4, abs=1e-12)
    assert math.isnan(track_delay(t, true, np.ones(10, complex), 0.5))  # no step
    assert track_delay_censored(t, true, true, 0.5) == (0.0, False)
    assert track_delay(t, true, true, 0.5) == 0.0  # on the truth from the first sample on
    with pytest.raises(MetricsError, match="before and after the step"):
        track_delay(t, est, true, 5.0)


def test_true_eigenvalues_with_time_varying_drag_and_inertia_equal_expm():
    """The truth of the tracking runs against the eigenvalues of expm(A(t) Ts) (scipy)."""
    p = EDWMParams()
    values = {
        "stepTime": 0.5,
        "wheelBStep": 5.0,
        "wheelJStep": 2.0,
        "wheelJSineAmp": 0.3,
        "wheelBSineAmp": 0.5,
        "wheelSinePeriod": 0.7,
    }
    t = np.linspace(0.0, 1.0, 23)
    R = 0.25 + 0.1 * t
    got = true_eigenvalues(p, TS, t, R, values)
    b, J = mechanical_parameters(t, p.b, p.J, values)
    for k in range(t.size):
        s = math.sin(2 * math.pi * t[k] / 0.7)
        on = t[k] >= 0.5
        assert b[k] == pytest.approx(p.b * (5.0 if on else 1.0) * (1 + 0.5 * s), rel=1e-14)
        assert J[k] == pytest.approx(p.J * (2.0 if on else 1.0) * (1 + 0.3 * s), rel=1e-14)
        ev = np.linalg.eigvals(_zoh(EDWMParams(R=R[k], b=b[k], J=J[k]))[0])
        np.testing.assert_allclose(np.sort_complex(got[k]), np.sort_complex(ev), rtol=1e-12)
    # a plant without the parameters: constant b and J
    b0, J0 = mechanical_parameters(t, p.b, p.J, {})
    assert np.all(b0 == p.b) and np.all(J0 == p.J)
