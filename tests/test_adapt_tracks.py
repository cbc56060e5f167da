"""The eigenvalue track of a model-based method that adapts online (``pio_adapt``) in the
identification and tracking cells: run over the cell's data (afresh at every segment), not the
frozen start model; its eig_err then measures how well the adapted R follows the plant's."""

import numpy as np
import pandas as pd

from estimators.edwm import EDWMParams, discrete_eigenvalues, discretize
from testbench.campaign.identification import TrackSetup, eigen_tracks

P = EDWMParams()
TS = 1e-3


def _traces(N=6000, segments=2):
    """Dynamometer-like traces of the EDWM with a hot winding (R 0.35 Ohm in the first run, 0.4
    Ohm in the second; the datasheet's 0.25); each segment a run from rest."""
    t = np.arange(N) * TS
    U = 60.0 + 40.0 * np.sin(2 * np.pi * 0.5 * t) + 10.0 * np.sign(np.sin(2 * np.pi * 3.1 * t))
    F = 300.0 + 200.0 * np.sin(2 * np.pi * 0.3 * t)
    seg = np.repeat(np.arange(segments), N // segments)
    R = np.where(seg == 0, 0.35, 0.4)
    x = np.zeros(2)
    y = np.empty((N, 2))
    for k in range(N):
        if k and seg[k] != seg[k - 1]:
            x = np.zeros(2)
        y[k] = x
        d = discretize(P.with_R(float(R[k])), TS)
        x = d.Ad @ x + d.Bd[:, 0] * U[k] + d.Dd[:, 0] * F[k]
    return pd.DataFrame(
        {
            "t": t,
            "U_FL": U,
            "fx_meas_FL": F,
            "i_FL": y[:, 0],
            "w_FL": y[:, 1],
            "segment": seg,
            "scored": True,
            "R_FL": R,
        }
    )


def test_adapting_method_is_run_over_the_data_and_follows_R():
    tr = _traces()
    fits = {
        m: {"identification": None, "est_kw": {"beta": 0.995} if m == "pio_adapt" else {}}
        for m in ("pio_adapt", "pio_model")
    }
    errors: dict[str, str] = {}
    tracks = eigen_tracks(tr, TrackSetup("c", ("pio_adapt", "pio_model"), P, P, {}, TS, 10), fits, {}, errors)
    assert not errors
    frozen = tracks[tracks.method == "pio_model"]
    assert frozen.groupby("k").eig_re.nunique().max() == 1  # the datasheet model, constant
    ad = tracks[tracks.method == "pio_adapt"].sort_values(["t", "k"])
    eig = (ad.eig_re.to_numpy() + 1j * ad.eig_im.to_numpy()).reshape(-1, 2)
    t = ad.t.to_numpy()[::2]
    # the truth computed here: the EDWM with R(t)
    true = discrete_eigenvalues(P, TS, R=tr.R_FL.to_numpy()[np.round(t / TS).astype(int)])
    err = np.abs(np.sort_complex(eig) - np.sort_complex(true)).max(axis=1)
    # 1 s (5 memories) into each run: the eigenvalues of the EDWM with the plant's R, within
    # 3e-3 (R within 1 %: the trapezoidal rule after the input's voltage steps, weighed in a
    # 0.2 s memory; measured 1.8e-3), against 0.07 for the frozen model
    settled = ((t > 1.0) & (t < 3.0)) | (t > 4.0)
    assert err[settled].max() < 3e-3
    assert err[t < 0.01].min() > 0.05  # it started from the datasheet model
    # afresh at the second segment: back at the datasheet model at its first samples
    first = np.flatnonzero(t >= 3.0)[0]
    np.testing.assert_allclose(
        np.sort_complex(eig[first]), np.sort_complex(np.linalg.eigvals(discretize(P, TS).Ad)), atol=2e-3
    )
