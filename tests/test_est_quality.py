"""Identification quality of an identified EDWM against a reference model, and its display."""

import numpy as np
import pytest
from est_helpers import simulate_edwm_scalar

from estimators.edwm import EDWMParams, discretize
from estimators.quality import identification_quality
from testbench.report.figures import method_label
from testbench.report.tables import identification_quality_table

P = EDWMParams()
TS = 1e-3


def _data(N=2000, seed=0):
    rng = np.random.default_rng(seed)
    U = 100.0 + 20.0 * np.sign(rng.standard_normal(N))
    F = 500.0 + 100.0 * rng.standard_normal(N)
    y = simulate_edwm_scalar(P, TS, U, F)
    return U, F, y[:, 0], y[:, 1]


def test_the_reference_itself_is_exact():
    d = discretize(P, TS)
    q = identification_quality(d.Ad, np.hstack([d.Bd, d.Dd]), (d.Ad, d.Bd, d.Dd), _data())
    assert q["eigenvalue_distance"] == 0.0 and q["force_ratio"] == [1.0, 1.0]
    assert max(q["prediction_rmse"]) < 1e-9 and q["prediction_rmse"] == q["reference_prediction_rmse"]
    assert q["prediction_samples"] == 1999


def test_a_wrong_force_column_and_eigenvalue_are_measured():
    """Force column scaled by 0.8: ratios 0.8; A with one eigenvalue moved by 1e-3 (same
    eigenvectors): distance 1e-3; the prediction error is the force term's share, exactly."""
    d = discretize(P, TS)
    lam, V = np.linalg.eig(d.Ad)
    A = (V * (lam + np.array([1e-3, 0.0]))) @ np.linalg.inv(V)
    A = A.real
    B = np.hstack([d.Bd, 0.8 * d.Dd])
    U, F, i, w = _data()
    q = identification_quality(d.Ad, B, (d.Ad, d.Bd, d.Dd), (U, F, i, w))
    np.testing.assert_allclose(q["force_ratio"], [0.8, 0.8], rtol=1e-12)
    expect = np.sqrt(np.mean((0.2 * np.outer(F[:-1], d.Dd[:, 0])) ** 2, axis=0))
    np.testing.assert_allclose(q["prediction_rmse"], expect, rtol=1e-9)
    q2 = identification_quality(A, np.hstack([d.Bd, d.Dd]), (d.Ad, d.Bd, d.Dd))
    assert q2["eigenvalue_distance"] == pytest.approx(1e-3, rel=1e-9)
    assert "prediction_rmse" not in q2
    # the pairing: eigenvalues reported in the reference's order
    np.testing.assert_allclose(np.sort(q2["eigenvalues_re"]), np.sort((lam + [1e-3, 0]).real))


def test_no_prediction_across_a_run_start():
    d = discretize(P, TS)
    U, F, i, w = _data(1000)
    i2, w2 = i.copy(), w.copy()
    i2[500:] += 50.0  # a jump between two runs
    seg = np.r_[np.zeros(500), np.ones(500)]
    q = identification_quality(d.Ad, np.hstack([d.Bd, d.Dd]), (d.Ad, d.Bd, d.Dd), (U, F, i2, w2), segments=seg)
    assert q["prediction_samples"] == 998  # 499 pairs in each run, none across the start
    # the second run's current carries a constant offset of 50 A, which the model predicts as
    # (I - Ad) [50, 0]: RMS over the 998 predictions
    err = (np.eye(2) - d.Ad) @ np.array([50.0, 0.0])
    np.testing.assert_allclose(q["prediction_rmse"], np.abs(err) * np.sqrt(499 / 998), rtol=1e-6)


def test_report_table_of_the_quality_record():
    d = discretize(P, TS)
    q = identification_quality(d.Ad, np.hstack([d.Bd, d.Dd]), (d.Ad, d.Bd, d.Dd), _data())
    q["reference_R"] = {"mean": 0.27, "min": 0.25, "max": 0.3}
    chosen = {
        "clean": {
            "csir": {"chosen": {"window": 1000}, "score": 1.0, "quality": q},
            "pio_model": {"chosen": {"kp_scale": 0.05}, "score": 2.0},
        }
    }
    html = identification_quality_table(chosen)
    assert 'id="ident-quality"' in html and method_label("csir") in html
    assert html.count("<tr>") == 2  # header and the one identified method
    assert "1.000" in html and "R = 0.2700" in html
    assert identification_quality_table({"clean": {"pio_model": {"chosen": {}}}}) == ""
    assert identification_quality_table(None) == ""
