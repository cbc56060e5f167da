"""Plant variants (issue 12.3): the deviated plant really runs with the deviated parameters, the
model-based methods are given the nominal ones, the identification sees the deviated
dynamometer, and the true eigenvalues are the deviated plant's."""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from tiny_campaign import write_tiny_campaign

from estimators.edwm import EDWMParams, discrete_eigenvalues
from testbench.campaign import CampaignError, ConfigError, load_config, run_campaign
from testbench.campaign import scheduler as scheduler_mod

#: the default deviation (issue 12.3) and the plants' nominal values (modelica/FxBench)
FACTORS = {
    "rWheel": 0.97,
    "motorKt": 0.94,
    "motorKa": 0.94,
    "wheelJ": 1.08,
    "wheelB": 3.0,
    "motorL": 1.15,
    "motorR20": 1.10,
}
NOMINAL = {
    "rWheel": 0.3,
    "motorKt": 0.8,
    "motorKa": 0.8,
    "wheelJ": 1.2,
    "wheelB": 0.05,
    "motorL": 1e-3,
    "motorR20": 0.25,
}
EDWM = {"r": "rWheel", "Kt": "motorKt", "Ka": "motorKa", "J": "wheelJ", "b": "wheelB", "L": "motorL", "R": "motorR20"}


def _edwm(values: dict[str, float]) -> EDWMParams:
    return EDWMParams(**{f: values[n] for f, n in EDWM.items()})


@pytest.fixture(scope="module")
def two_variants(tmp_path_factory):
    """The tiny campaign on both plant variants, in this process, recording what every cell
    was given."""
    base = tmp_path_factory.mktemp("variants")
    cfg = load_config(write_tiny_campaign(base, variants=("nominal", "deviated")))
    given: dict[str, object] = {}
    real = scheduler_mod.execute_cell

    def spy(task):
        given[task.cell_id] = task
        return real(task)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(scheduler_mod, "execute_cell", spy)
        run_dir = run_campaign(cfg, reports_dir=base / "reports", jobs=1, progress=False)
    return cfg, run_dir, given


def _traces(run_dir: Path, cell: str) -> pd.DataFrame:
    return pd.read_parquet(run_dir / "cells" / cell / "traces.parquet")


def _fit_wheel(tr: pd.DataFrame, w: str) -> dict[str, float]:
    """The electric drive wheel's parameters from its true signals by least squares, independent
    of the testbench: L di/dt + Ka w = U - R i and (J/Kt) dw/dt + (b/Kt) w + (r/Kt) Fx = i over
    each sample (trapezoidal means, U held)."""
    dt = float(tr.t.iloc[1] - tr.t.iloc[0])
    same = np.diff(tr.segment.to_numpy()) == 0
    U, i, om = (tr[f"{c}_{w}"].to_numpy() for c in ("U_true", "i_true", "w_true"))
    R, F = tr[f"R_{w}"].to_numpy(), tr[f"fx_true_{w}"].to_numpy()

    def mid(x):
        return 0.5 * (x[1:] + x[:-1])

    L, Ka = np.linalg.lstsq(np.c_[np.diff(i) / dt, mid(om)][same], (U[:-1] - mid(R) * mid(i))[same], rcond=None)[0]
    J, b, r = np.linalg.lstsq(np.c_[np.diff(om) / dt, mid(om), mid(F)][same], mid(i)[same], rcond=None)[0]
    return {"L": L, "Ka": Ka, "J/Kt": J, "b/Kt": b, "r/Kt": r}


def _expected(values: dict[str, float]) -> dict[str, float]:
    kt = values["motorKt"]
    return {
        "L": values["motorL"],
        "Ka": values["motorKa"],
        "J/Kt": values["wheelJ"] / kt,
        "b/Kt": values["wheelB"] / kt,
        "r/Kt": values["rWheel"] / kt,
    }


TOL = {"L": 0.02, "Ka": 0.005, "J/Kt": 0.015, "b/Kt": 0.05, "r/Kt": 0.01}


def test_the_default_campaign_runs_both_variants_with_the_documented_deviation():
    cfg = load_config(None)
    assert cfg.variants == ("nominal", "deviated")
    assert cfg.variant_factors == {"nominal": {}, "deviated": FACTORS}


@pytest.mark.parametrize(
    "cell, wheels", [("tiny_dyno__clean", ["FL"]), ("tiny_ident__noise", ["FL"]), ("tiny_turn__clean", ["FL", "RR"])]
)
def test_a_deviated_cell_runs_the_fmu_with_the_deviated_parameters(two_variants, cell, wheels):
    _, run_dir, _ = two_variants
    deviated = {k: NOMINAL[k] * f for k, f in FACTORS.items()}
    for variant, values in (("nominal", NOMINAL), ("deviated", deviated)):
        cid = f"{cell}__{variant}"
        st = json.loads((run_dir / "cells" / cid / "status.json").read_text())
        assert (st["variant"], st["repeat"]) == (variant, 0)
        for k in FACTORS:  # recorded ...
            assert st["plant_parameters"].get(k, NOMINAL[k]) == pytest.approx(values[k], rel=1e-12)
        tr = _traces(run_dir, cid)
        for w in wheels:  # ... and what the plant did: its parameters recovered from its signals
            got, want = _fit_wheel(tr, w), _expected(values)
            for k, tol in TOL.items():
                assert got[k] == pytest.approx(want[k], rel=tol), (cid, w, k, got[k], want[k])


def test_both_variants_of_a_cell_share_seed_trajectory_command_and_disturbance(two_variants):
    _, run_dir, given = two_variants
    a, b = given["tiny_turn__noise__nominal"], given["tiny_turn__noise__deviated"]
    assert a.seed == b.seed and a.scenario == b.scenario
    ta, tb = _traces(run_dir, a.cell_id), _traces(run_dir, b.cell_id)
    np.testing.assert_array_equal(ta.delta, tb.delta)  # the same steering
    assert not np.allclose(ta.i_true_FL, tb.i_true_FL)  # another plant


def test_the_model_based_methods_are_given_the_nominal_parameters(two_variants):
    cfg, run_dir, given = two_variants
    nominal = _edwm(NOMINAL)
    for cid, task in given.items():
        assert task.params == nominal, cid  # what the methods are built from, in every variant
    for cell in ("tiny_dyno__clean", "tiny_turn__noise"):
        rec = {
            v: json.loads((run_dir / "cells" / f"{cell}__{v}" / "estimators.json").read_text())["methods"]
            for v in ("nominal", "deviated")
        }
        for m in ("pio_model", "kalman"):  # the same model and gains on both plants
            assert rec["nominal"][m]["FL"]["values"] == rec["deviated"][m]["FL"]["values"], (cell, m)


def test_the_identification_data_come_from_the_deviated_dynamometer(two_variants):
    _, run_dir, given = two_variants
    for case in ("clean", "noise"):
        train = {}
        for v in ("nominal", "deviated"):
            tr = _traces(run_dir, f"tiny_ident__{case}__{v}")
            train[v] = tr.i_FL.to_numpy()[tr.segment.to_numpy() < tr.segment.max()]
        assert not np.allclose(train["nominal"], train["deviated"])
        for man in ("tiny_dyno", "tiny_turn"):
            for v in ("nominal", "deviated"):
                spec = given[f"{man}__{case}__{v}"].ident_spec
                np.testing.assert_array_equal(spec["data"]["i"], train[v])
    # and the identified models differ with the plant (csir: tuning.json, the winning model)
    models = {
        v: json.loads((run_dir / "cells" / f"tiny_ident__clean__{v}" / "tuning.json").read_text())["csir"]["model"]["A"]
        for v in ("nominal", "deviated")
    }
    assert not np.allclose(models["nominal"], models["deviated"])


def test_the_true_eigenvalue_tracks_are_the_variants_own(two_variants):
    _, run_dir, _ = two_variants
    ident = pd.read_parquet(run_dir / "identification.parquet")
    deviated = _edwm({k: NOMINAL[k] * f for k, f in FACTORS.items()})
    for v, params, other in (("nominal", _edwm(NOMINAL), deviated), ("deviated", deviated, _edwm(NOMINAL))):
        cid = f"tiny_ident__clean__{v}"
        tracks = ident[(ident.cell_id == cid) & (ident.method == "pio_model")].sort_values(["t", "k"])
        assert set(tracks.variant) == {v} and set(tracks.repeat) == {0}
        tr = _traces(run_dir, cid).set_index("t")
        R = tr.R_FL.reindex(tracks.t[tracks.k == 0].to_numpy(), method="nearest").to_numpy()
        got = (tracks.true_re + 1j * tracks.true_im).to_numpy().reshape(-1, 2)
        np.testing.assert_allclose(got, discrete_eigenvalues(params, 1e-3, R=R), rtol=1e-12, atol=1e-15)
        wrong = discrete_eigenvalues(other, 1e-3, R=R)  # the other plant's are measurably apart
        assert np.max(np.abs(got - wrong)) > 1e-4


def test_metrics_carry_the_variant_and_the_cell_ids_name_it(two_variants):
    _, run_dir, _ = two_variants
    m = pd.read_csv(run_dir / "metrics.csv")
    assert set(m.variant) == {"nominal", "deviated"} and set(m.repeat) == {0}
    assert not m.duplicated(["manoeuvre", "case", "variant", "repeat", "method", "wheel", "metric"]).any()
    for v in ("nominal", "deviated"):
        assert set(m[m.variant == v].manoeuvre) == {"tiny_ident", "tiny_dyno", "tiny_turn"}
    meta = json.loads((run_dir / "metadata.json").read_text())
    assert set(meta["tuning"]["chosen"]) == {f"{c}__{v}" for c in ("clean", "noise") for v in ("nominal", "deviated")}
    dev = meta["variants"]["deviated"]["Vehicle4WIDEV"]["tiny_turn"]
    assert dev["fmu_parameters"]["motorKt"] == pytest.approx(0.752) and dev["edwm"]["Kt"] == pytest.approx(0.752)


def _cfg(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "c.toml"
    p.write_text(textwrap.dedent(text))
    return p


def test_a_user_changes_one_factor_and_keeps_the_others(tmp_path):
    cfg = load_config(_cfg(tmp_path, "[variants.deviated]\nmotorKt = 0.9\n"))
    assert cfg.variant_factors["deviated"] == dict(FACTORS, motorKt=0.9)
    cfg = load_config(_cfg(tmp_path, '[campaign]\nvariants = ["nominal"]\n'))
    assert cfg.variants == ("nominal",) and cfg.variant_factors == {"nominal": {}}
    again = load_config(_cfg(tmp_path, '[campaign]\nvariants = ["deviated"]\n'))
    assert again.variants == ("deviated",)


@pytest.mark.parametrize(
    "text, match",
    [
        ('[campaign]\nvariants = ["hot"]\n', r"unknown plant variant 'hot'; valid variants: \['nominal', 'deviated'\]"),
        ("[campaign]\nvariants = []\n", r"needs at least one plant variant"),
        (
            "[variants.deviated]\nmotorKt = 0.0\n",
            r"\[variants.deviated\].motorKt: expected a number > 0, got 0.0 \(a factor on the nominal value\)",
        ),
        (
            "[variants.deviated]\nmotorKt = true\n",
            r"\[variants.deviated\].motorKt: expected float, got True \(a factor on the nominal value\)",
        ),
        ("[variants.nominal]\nmotorKt = 0.9\n", r"the nominal variant is the plant as given"),
        ("[variants.cold]\nmotorKt = 0.9\n", r"\[variants.cold\]: unknown plant variant"),
    ],
)
def test_variant_errors_name_the_key(tmp_path, text, match):
    with pytest.raises(ConfigError, match=match):
        load_config(_cfg(tmp_path, text))


def test_a_parameter_no_plant_has_is_refused_before_any_cell(tmp_path):
    cfg = load_config(
        write_tiny_campaign(tmp_path, variants=("nominal", "deviated"), extra="[variants.deviated]\nmotorKT = 0.9\n")
    )
    with pytest.raises(
        CampaignError,
        match=r"\[variants.deviated\].motorKT: no plant of this campaign "
        r"has a parameter 'motorKT'; did you mean \['motorKt'",
    ):
        run_campaign(cfg, reports_dir=tmp_path / "r", jobs=1, progress=False)
    assert not list((tmp_path / "r").glob("*/cells/*/status.json"))
