"""Metrics against closed forms."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from testbench.sim.metrics import (
    MetricsError,
    cell_metrics,
    eigenvalue_error,
    error_metrics,
    identification_metrics,
    pair_eigenvalues,
)


def test_error_metrics_closed_forms():
    truth = np.array([0.0, 100.0, -200.0, 50.0])
    est = truth + np.array([3.0, -3.0, 3.0, -3.0])
    m = error_metrics(est, truth)
    assert m["mae"] == pytest.approx(3.0, rel=1e-15)
    assert m["mse"] == pytest.approx(9.0, rel=1e-15)
    assert m["rmse"] == pytest.approx(3.0, rel=1e-15)
    assert m["max_abs"] == pytest.approx(3.0, rel=1e-15)
    assert m["nrmse_pct"] == pytest.approx(100 * 3.0 / 200.0, rel=1e-15)
    # a sine error of amplitude A: mse = A^2/2 over whole periods
    t = np.arange(1000) / 1000
    m = error_metrics(2.0 * np.sin(2 * np.pi * 5 * t), np.zeros(1000) + 1.0)
    assert m["mse"] == pytest.approx(1.0 + 2.0, rel=1e-12)  # (2 sin - 1)^2 mean = 2 + 1


def test_error_metrics_reject_bad_shapes_and_report_nan():
    with pytest.raises(MetricsError, match="same length"):
        error_metrics(np.zeros(3), np.zeros(4))
    with pytest.raises(MetricsError, match="no scored samples"):
        error_metrics(np.zeros(0), np.zeros(0))
    assert np.isnan(error_metrics(np.array([np.nan, 1.0]), np.array([1.0, 1.0]))["mae"])


def test_pairing_and_eigenvalue_error():
    true = np.array([0.9 + 0.1j, 0.9 - 0.1j])
    est = np.array([0.91 - 0.1j, 0.9 + 0.12j])
    paired = pair_eigenvalues(est, true)
    np.testing.assert_array_equal(paired, [0.9 + 0.12j, 0.91 - 0.1j])
    tracks_true = np.tile(true, (5, 1))
    tracks_est = np.tile(est, (5, 1))
    assert eigenvalue_error(tracks_est, tracks_true) == pytest.approx((0.02 + 0.01) / 2, rel=1e-12)


def test_cell_metrics_mean_row_and_scored_mask():
    n = 10
    df = pd.DataFrame({"scored": np.arange(n) >= 2})
    for k, w in enumerate(["FL", "FR", "RL", "RR"]):
        df[f"fx_true_{w}"] = 100.0
        err = np.full(n, float(k + 1))
        err[:2] = 1e6  # unscored transient must not count
        df[f"fx_m_{w}"] = 100.0 + err
    tab = cell_metrics(df, "jturn", "clean", ["m"], ["FL", "FR", "RL", "RR"])
    get = lambda w, k: tab[(tab.wheel == w) & (tab.metric == k)].value.item()  # noqa: E731
    assert get("RL", "mae") == pytest.approx(3.0)
    assert get("mean", "mae") == pytest.approx(2.5)
    assert get("mean", "mse") == pytest.approx((1 + 4 + 9 + 16) / 4)
    assert list(tab.columns) == ["manoeuvre", "case", "variant", "repeat", "method", "wheel", "metric", "value", "unit"]
    assert set(tab.variant) == {"nominal"} and set(tab.repeat) == {0}
    again = cell_metrics(df, "jturn", "clean", ["m"], ["FL", "FR", "RL", "RR"], variant="deviated", repeat=3)
    assert set(again.variant) == {"deviated"} and set(again.repeat) == {3}
    assert again.value.tolist() == tab.value.tolist()
    assert tab[tab.metric == "mse"].unit.unique().tolist() == ["N^2"]
    with pytest.raises(MetricsError, match="fx_x_FL"):
        cell_metrics(df, "jturn", "clean", ["x"], ["FL"])


def test_identification_metrics_uses_scored_rows():
    rows = []
    for t in (0.0, 1.0):
        for k, (e, tr) in enumerate([(0.5, 0.4), (0.2, 0.2)]):
            off = 10.0 if t == 0.0 else 0.0
            rows.append(
                dict(
                    t=t,
                    method="csir",
                    wheel="FL",
                    k=k,
                    eig_re=e + off,
                    eig_im=0.0,
                    true_re=tr,
                    true_im=0.0,
                    scored=t > 0.5,
                )
            )
    tab = identification_metrics(pd.DataFrame(rows), "dyno_ident", "clean", score_from=0.5)
    fl = tab[(tab.wheel == "FL")].value.item()
    assert fl == pytest.approx(0.05, rel=1e-12)
    assert tab[tab.wheel == "mean"].value.item() == pytest.approx(0.05, rel=1e-12)
