"""Campaigns: files and metrics of a run, reproducibility, failures, resume, Dask == local,
configuration errors, and the model-based observer on the clean dynamometer (observer theory)."""

from __future__ import annotations

import copy
import dataclasses
import json
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import tomli_w
from campaign_toml import write_dyno_signal_map
from cell_crashes import fail_validation_cell
from tiny_campaign import TINY_CELLS, write_tiny_campaign

from testbench.campaign import CampaignInterrupted, ConfigError, load_config, run_campaign
from testbench.campaign import cells as cells_mod
from testbench.campaign.search_space import check_space
from testbench.scenarios import load_scenario
from testbench.signals import WHEELS
from testbench.sim.disturbances import DisturbanceCase
from testbench.sim.loop import simulate
from testbench.sim.sensors import SensorSpec


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    base = tmp_path_factory.mktemp("tiny")
    cfg = load_config(write_tiny_campaign(base))
    run_dir = run_campaign(cfg, reports_dir=base / "reports", jobs=1, progress=False)
    return cfg, run_dir


def _independent_metrics(run_dir: Path, cell: str, methods, wheels) -> dict:
    tr = pd.read_parquet(run_dir / "cells" / cell / "traces.parquet")
    sc = tr["scored"].to_numpy()
    out = {}
    for m in methods:
        per = []
        for w in wheels:
            e = tr[f"fx_{m}_{w}"].to_numpy()[sc] - tr[f"fx_true_{w}"].to_numpy()[sc]
            per.append(np.mean(np.abs(e)))
            out[(m, w, "mae")] = per[-1]
            out[(m, w, "rmse")] = np.sqrt(np.mean(e**2))
            out[(m, w, "nrmse_pct")] = 100 * np.sqrt(np.mean(e**2)) / np.max(np.abs(tr[f"fx_true_{w}"].to_numpy()[sc]))
        out[(m, "mean", "mae")] = np.mean(per)
    return out


def test_run_directory_has_every_cell_file_and_metric(tiny_run):
    cfg, run_dir = tiny_run
    import re

    assert re.fullmatch(r"\d{8}-\d{6}-tiny", run_dir.name)
    assert not list(run_dir.rglob("*.tmp"))  # atomic writes leave no temporary files
    assert load_config(run_dir / "config.toml").methods == cfg.methods  # the resolved config reloads
    for f in ("config.toml", "metadata.json", "metrics.csv", "metrics.parquet", "identification.parquet"):
        assert (run_dir / f).is_file(), f
    for cell in TINY_CELLS:
        st = json.loads((run_dir / "cells" / cell / "status.json").read_text())
        assert st["state"] == "done", st
        assert st["kind"] == ("identification" if cell.startswith("tiny_ident") else "validation")
        assert (run_dir / "cells" / cell / "traces.parquet").is_file()
    tr = pd.read_parquet(run_dir / "cells" / "tiny_turn__noise" / "traces.parquet")
    for w in WHEELS:
        for c in (f"fx_true_{w}", f"U_{w}", f"i_{w}", f"w_{w}", *(f"fx_{m}_{w}" for m in cfg.methods)):
            assert c in tr, c
    assert {"t", "vx", "vy", "yaw_rate", "delta"} <= set(tr.columns)
    assert len(tr) == 400 and np.allclose(np.diff(tr.t), 1e-3)
    m = pd.read_csv(run_dir / "metrics.csv")
    assert list(m.columns) == ["manoeuvre", "case", "variant", "repeat", "method", "wheel", "metric", "value", "unit"]
    assert set(m.variant) == {"nominal"} and set(m.repeat) == {0}  # one variant, one repeat
    for man, wheels in (("tiny_dyno", ["FL"]), ("tiny_turn", list(WHEELS))):
        for case in ("clean", "noise"):
            for meth in cfg.methods:
                for w in wheels + ["mean"]:
                    got = set(m[(m.manoeuvre == man) & (m.case == case) & (m.method == meth) & (m.wheel == w)].metric)
                    assert got == {"mae", "mse", "rmse", "max_abs", "nrmse_pct"}, (man, case, meth, w)
    eig = m[m.metric == "eig_err"]
    assert set(eig.manoeuvre) == {"tiny_ident"} and set(eig.case) == {"clean", "noise"}
    assert np.all(np.isfinite(eig.value)) and np.all(eig.value >= 0)
    ident = pd.read_parquet(run_dir / "identification.parquet")
    assert {"cell_id", "t", "method", "wheel", "k", "eig_re", "eig_im", "true_re", "true_im"} <= set(ident.columns)
    meta = json.loads((run_dir / "metadata.json").read_text())
    assert meta["state"] == "done" and meta["versions"]["numpy"] == np.__version__
    assert set(meta["fmus"]) == {"ChassisDynamometer", "Vehicle4WIDEV"}
    assert all(len(f["fmu_sha256"]) == 64 for f in meta["fmus"].values())
    assert "commit" in meta["git"] and meta["seeds"]["campaign"] == 7
    chosen = meta["tuning"]["chosen"]["clean"]
    assert set(chosen) == set(cfg.methods) and all(len(v["scores"]) == 2 for v in chosen.values())
    assert "held-out" in meta["tuning"]["procedure"] or "hold-out" in meta["tuning"]["procedure"]


def test_the_tuning_record_holds_the_space_every_trial_the_choice_and_its_edges(tiny_run):
    cfg, run_dir = tiny_run
    meta = json.loads((run_dir / "metadata.json").read_text())
    assert meta["tuning"]["budget"] == 2 and meta["tuning"]["space"]["csir"] == cfg.spaces["csir"]
    for key in ("clean", "noise"):
        tun = json.loads((run_dir / "cells" / f"tiny_ident__{key}" / "tuning.json").read_text())
        for m in cfg.methods:
            rec, summary = tun[m], meta["tuning"]["chosen"][key][m]
            assert set(rec["space"]) == set(cfg.spaces[m]) == set(rec["at_edge"]) == set(rec["chosen_knobs"])
            assert rec["evaluations"] == len(rec["trials"]) == len(rec["points"]) == 2  # the budget
            scores = [t["score"] for t in rec["trials"]]
            assert scores == rec["scores"] and summary["score"] == min(scores)
            best = rec["trials"][rec["chosen_index"]]
            assert best["knobs"] == rec["chosen_knobs"] and best["score"] == min(scores)
            knobs = check_space(
                m, {k: {kk: v[kk] for kk in ("low", "high", "scale", "integer")} for k, v in rec["space"].items()}
            )
            for knob, edge in rec["at_edge"].items():  # within 1 % of the range of an end
                u = knobs[knob].unit(rec["chosen_knobs"][knob])
                assert edge == ("low" if u <= 0.01 else "high" if u >= 0.99 else False), (m, knob)
            for k in ("space", "trials", "at_edge", "chosen_knobs", "seed", "evaluations"):
                assert summary[k] == rec[k], k
        # the knobs became the estimators' hyperparameters
        assert tun["pio_model"]["chosen"]["poles"][0] == -tun["pio_model"]["chosen_knobs"]["pole_bandwidth"]
        assert tun["csir"]["chosen"]["window"] == tun["csir"]["chosen_knobs"]["window"]


def test_saved_metrics_equal_metrics_recomputed_from_traces(tiny_run):
    cfg, run_dir = tiny_run
    m = pd.read_parquet(run_dir / "metrics.parquet")
    for cell, man, case, wheels in (
        ("tiny_turn__noise", "tiny_turn", "noise", WHEELS),
        ("tiny_dyno__clean", "tiny_dyno", "clean", ["FL"]),
    ):
        ref = _independent_metrics(run_dir, cell, cfg.methods, wheels)
        for (meth, w, k), v in ref.items():
            got = m[(m.manoeuvre == man) & (m.case == case) & (m.method == meth) & (m.wheel == w) & (m.metric == k)]
            assert got.value.item() == pytest.approx(v, rel=1e-12, abs=1e-12), (cell, meth, w, k)
    # CSV carries the same values as Parquet (full precision)
    csv = pd.read_csv(run_dir / "metrics.csv")
    np.testing.assert_allclose(csv.value.to_numpy(), m.value.to_numpy(), rtol=1e-15)


def test_no_estimator_sees_fx_on_validation_and_truth_is_clean(tiny_run):
    _, run_dir = tiny_run
    tr = pd.read_parquet(run_dir / "cells" / "tiny_dyno__noise" / "traces.parquet")
    assert "fx_meas_FL" not in tr  # only identification runs measure the force
    # the disturbance acts on measurements only: true signals equal the clean cell's
    clean = pd.read_parquet(run_dir / "cells" / "tiny_dyno__clean" / "traces.parquet")
    np.testing.assert_array_equal(tr.fx_true_FL.to_numpy(), clean.fx_true_FL.to_numpy())
    np.testing.assert_array_equal(tr.i_true_FL.to_numpy(), clean.i_true_FL.to_numpy())
    assert not np.array_equal(tr.i_FL.to_numpy(), clean.i_FL.to_numpy())
    err = np.std(tr.i_FL - tr.i_true_FL)
    assert err == pytest.approx(0.05 * 40.0, rel=0.1)  # 5 % of the reference, plus quantisation


def test_same_seed_identical_traces_other_seed_other_noise(tiny_run, tmp_path):
    cfg, run_dir = tiny_run
    again = run_campaign(
        load_config(write_tiny_campaign(tmp_path / "a")), reports_dir=tmp_path / "r1", jobs=1, progress=False
    )
    other = run_campaign(
        load_config(write_tiny_campaign(tmp_path / "b", seed=8)), reports_dir=tmp_path / "r2", jobs=1, progress=False
    )
    for cell in TINY_CELLS:
        a = pd.read_parquet(run_dir / "cells" / cell / "traces.parquet")
        b = pd.read_parquet(again / "cells" / cell / "traces.parquet")
        pd.testing.assert_frame_equal(a, b, check_exact=True)
    a = pd.read_parquet(run_dir / "cells" / "tiny_turn__noise" / "traces.parquet")
    c = pd.read_parquet(other / "cells" / "tiny_turn__noise" / "traces.parquet")
    na, nc = a.w_FL - a.w_true_FL, c.w_FL - c.w_true_FL
    assert abs(np.corrcoef(na, nc)[0, 1]) < 0.2  # independent noise realisations


def test_failing_cell_is_recorded_and_the_others_finish(tmp_path, monkeypatch):
    fail_validation_cell(monkeypatch, "tiny_turn__clean", RuntimeError("injected plant failure at t = 0.2 s"))
    run_dir = run_campaign(
        load_config(write_tiny_campaign(tmp_path)), reports_dir=tmp_path / "r", jobs=1, progress=False
    )
    st = json.loads((run_dir / "cells" / "tiny_turn__clean" / "status.json").read_text())
    assert st["state"] == "failed" and "injected plant failure" in st["error"]
    assert "RuntimeError" in (run_dir / "cells" / "tiny_turn__clean" / "error.txt").read_text()
    for cell in set(TINY_CELLS) - {"tiny_turn__clean"}:
        assert json.loads((run_dir / "cells" / cell / "status.json").read_text())["state"] == "done"
    meta = json.loads((run_dir / "metadata.json").read_text())
    assert meta["state"] == "failed" and meta["cells"]["tiny_turn__clean"] == "failed"
    m = pd.read_csv(run_dir / "metrics.csv")
    assert not ((m.manoeuvre == "tiny_turn") & (m.case == "clean")).any()
    assert ((m.manoeuvre == "tiny_turn") & (m.case == "noise")).any()


def test_a_diverging_method_is_recorded_without_stopping_the_others(tmp_path, monkeypatch):
    from testbench.campaign import methods as methods_mod

    real = methods_mod.build_estimator

    class Diverging:
        def __init__(self, est):
            self.est, self.n = est, 0

        def update(self, U, i, w):
            self.n += 1
            return float("nan") if self.n > 50 else self.est.update(U, i, w)

        def eigenvalues(self):
            return self.est.eigenvalues()

    def build(method, *a, **k):
        est = real(method, *a, **k)
        return Diverging(est) if method == "kalman" else est

    monkeypatch.setattr(cells_mod, "build_estimator", build)
    run_dir = run_campaign(
        load_config(write_tiny_campaign(tmp_path)), reports_dir=tmp_path / "r", jobs=1, progress=False
    )
    st = json.loads((run_dir / "cells" / "tiny_dyno__clean" / "status.json").read_text())
    assert st["state"] == "done"
    assert "non-finite Fx estimate" in st["method_failures"]["kalman/FL"]
    m = pd.read_csv(run_dir / "metrics.csv")
    sel = m[(m.manoeuvre == "tiny_dyno") & (m.case == "clean")]
    assert sel[sel.method == "kalman"].value.isna().all()  # the results say so
    assert np.isfinite(sel[sel.method == "pio_model"].value).all()


def test_interrupted_run_keeps_finished_cells_and_resume_completes_it(tiny_run, tmp_path, monkeypatch):
    _, reference = tiny_run
    real = cells_mod.execute_cell
    calls = []

    def interrupt_third(task):
        calls.append(task.cell_id)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(task)

    from testbench.campaign import scheduler as scheduler_mod

    monkeypatch.setattr(scheduler_mod, "execute_cell", interrupt_third)
    cfg = load_config(write_tiny_campaign(tmp_path))
    with pytest.raises(CampaignInterrupted) as exc:
        run_campaign(cfg, reports_dir=tmp_path / "r", jobs=1, progress=False)
    run_dir = exc.value.run_dir
    done_before = {
        c: (run_dir / "cells" / c / "traces.parquet").stat().st_mtime_ns
        for c in TINY_CELLS
        if (run_dir / "cells" / c / "status.json").exists()
    }
    assert len(done_before) == 2
    assert json.loads((run_dir / "metadata.json").read_text())["state"] == "interrupted"
    monkeypatch.setattr(scheduler_mod, "execute_cell", real)
    assert run_campaign(None, resume=run_dir, jobs=1, progress=False) == run_dir
    for c, mtime in done_before.items():  # kept, not recomputed
        assert (run_dir / "cells" / c / "traces.parquet").stat().st_mtime_ns == mtime
    for cell in TINY_CELLS:  # and the resumed run equals an uninterrupted one
        a = pd.read_parquet(reference / "cells" / cell / "traces.parquet")
        b = pd.read_parquet(run_dir / "cells" / cell / "traces.parquet")
        pd.testing.assert_frame_equal(a, b, check_exact=True)
    pd.testing.assert_frame_equal(
        pd.read_parquet(reference / "metrics.parquet"), pd.read_parquet(run_dir / "metrics.parquet"), check_exact=True
    )
    meta = json.loads((run_dir / "metadata.json").read_text())
    assert meta["state"] == "done" and [r["state"] for r in meta["runs"]] == ["interrupted", "done"]


def test_validation_cells_use_the_identification_cells_fits_without_fitting_again(tiny_run, tmp_path, monkeypatch):
    """The identification cell hands its winning fits to the validation cells (ident_spec
    "fits"); they fit nothing themselves, and their results equal those of a resumed run, whose
    validation cells refit the winners from the saved training runs (the resume test above)."""
    _, reference = tiny_run

    def no_refit(*a, **k):
        raise AssertionError("a validation cell fitted an identification again")

    monkeypatch.setattr(cells_mod, "fit_identification", no_refit)
    cfg = load_config(write_tiny_campaign(tmp_path))
    run_dir = run_campaign(cfg, reports_dir=tmp_path / "r", jobs=1, progress=False)
    for cell in TINY_CELLS:
        st = json.loads((run_dir / "cells" / cell / "status.json").read_text())
        assert st["state"] == "done" and not st["method_failures"], (cell, st)
    pd.testing.assert_frame_equal(
        pd.read_parquet(reference / "metrics.parquet"), pd.read_parquet(run_dir / "metrics.parquet"), check_exact=True
    )


def crash_in_one_cell(task):
    """Stands in for execute_cell in spawned workers: the worker process dies on one cell."""
    import os

    if task.cell_id == "tiny_dyno__clean":
        os._exit(70)  # like a segfault in native code (an FMU)
    return cells_mod.execute_cell(task)


@pytest.mark.slow
def test_a_worker_crash_fails_only_its_cell(tiny_run, tmp_path, monkeypatch):
    from testbench.campaign import scheduler as scheduler_mod

    _, reference = tiny_run
    monkeypatch.setattr(scheduler_mod, "execute_cell", crash_in_one_cell)
    run_dir = run_campaign(
        load_config(write_tiny_campaign(tmp_path)), reports_dir=tmp_path / "r", jobs=2, progress=False
    )
    st = json.loads((run_dir / "cells" / "tiny_dyno__clean" / "status.json").read_text())
    assert st["state"] == "failed" and "worker process died while running this cell alone" in st["error"]
    for cell in set(TINY_CELLS) - {"tiny_dyno__clean"}:
        assert json.loads((run_dir / "cells" / cell / "status.json").read_text())["state"] == "done"
        pd.testing.assert_frame_equal(
            pd.read_parquet(reference / "cells" / cell / "traces.parquet"),
            pd.read_parquet(run_dir / "cells" / cell / "traces.parquet"),
            check_exact=True,
        )


@pytest.mark.slow
def test_dask_local_cluster_and_process_pool_equal_inline(tiny_run, tmp_path):
    from distributed import LocalCluster

    _, reference = tiny_run
    cfg = load_config(write_tiny_campaign(tmp_path))
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        dask_dir = run_campaign(
            cfg, reports_dir=tmp_path / "dask", scheduler=cluster.scheduler_address, progress=True
        )  # progress through a distributed.Queue
    pool_dir = run_campaign(cfg, reports_dir=tmp_path / "pool", jobs=2, progress=True)  # bars too
    for other in (dask_dir, pool_dir):
        for cell in TINY_CELLS:
            pd.testing.assert_frame_equal(
                pd.read_parquet(reference / "cells" / cell / "traces.parquet"),
                pd.read_parquet(other / "cells" / cell / "traces.parquet"),
                check_exact=True,
            )
        pd.testing.assert_frame_equal(
            pd.read_parquet(reference / "metrics.parquet"), pd.read_parquet(other / "metrics.parquet"), check_exact=True
        )
    assert json.loads((dask_dir / "metadata.json").read_text())["executor"]["kind"] == "dask"


def test_model_based_observer_on_clean_dyno_follows_observer_theory():
    """Exact parameters, constant R, ideal sensors: the PI observers have integral action, so a
    constant Fx is tracked with zero error, and a slowly varying Fx (the roller spinning up) with
    the ramp lag of a type-1 loop: e = -(1/|p1| + 1/|p2|) dFx/dt for the classic observer
    (poles p1, p2 of the force pair); the improved PIO removes most of that lag."""
    from estimators.observer import DEFAULT_POLES
    from testbench.campaign.methods import build_estimator, nominal_params
    from testbench.exporter import ensure_fmu
    from testbench.plant import Plant

    s = load_scenario("dyno_valid")
    pp = dict(s.plant_parameters, thermalModel=0.0)
    s = dataclasses.replace(
        s,
        plant_parameters=pp,
        segments=s.segments[:1],
        sensors=SensorSpec(
            voltage_lsb=0.0, current_lsb=0.0, force_lsb=0.0, speed_teeth=100000, speed_timer_tick=0.0, speed_edges=1
        ),
    )
    fmu = ensure_fmu("ChassisDynamometer")
    p = nominal_params(fmu, pp)
    tr = simulate(
        s,
        DisturbanceCase("clean"),
        1,
        lambda: Plant.from_fmu(fmu, parameters=pp),
        lambda w: {m: build_estimator(m, s.dt, p, None, {}) for m in ("pi_classic", "pio_model")},
        ("pi_classic", "pio_model"),
    )
    late = tr.t.to_numpy() >= 1.0  # past the observers' start-up transient
    dfx = np.gradient(tr.fx_true_FL.to_numpy(), s.dt)[late]
    tau = 1 / abs(DEFAULT_POLES[0]) + 1 / abs(DEFAULT_POLES[1])
    e_pi = (tr.fx_pi_classic_FL - tr.fx_true_FL).to_numpy()[late]
    e_pio = (tr.fx_pio_model_FL - tr.fx_true_FL).to_numpy()[late]
    np.testing.assert_allclose(e_pi, -tau * dfx, rtol=0.15, atol=0.05)
    assert np.all(np.abs(e_pio) <= 0.05 * tau * np.abs(dfx) + 0.05)
    # near steady state (|dFx/dt| < 30 N/s, against Fx of about 400 N) the improved PIO is within 0.1 N
    steady = np.abs(dfx) < 30.0
    assert steady.sum() > 100 and np.max(np.abs(e_pio[steady])) < 0.1


def _cfg_file(tmp_path, text):
    p = tmp_path / "c.toml"
    p.write_text(textwrap.dedent(text))
    return p


@pytest.mark.parametrize(
    "text, match",
    [
        (
            '[campaign]\nidentification = "dyno_ident"\nmanoeuvres = ["jturnn"]\n',
            r"unknown scenario 'jturnn'; valid scenarios: \[.*'jturn'.*\]",
        ),
        (
            '[campaign]\nidentification = "dyno_ident"\nmanoeuvres = ["jturn"]\nmethods = ["cff"]\n',
            r"unknown method 'cff'; valid methods: "
            r"\['cffsir', 'csir', 'aff', 'rls', 'riv', 'pio_model', 'pio_adapt', 'pi_classic', 'kalman'\]",
        ),
        (
            '[campaign]\nidentification = "dyno_ident"\nmanoeuvres = ["jturn"]\nseeds = 3\n',
            r"unknown key 'seeds'; valid keys: \[.*'seed'.*\]",
        ),
        (
            '[campaign]\nidentification = "dyno_ident"\nmanoeuvres = ["jturn"]\ncases = ["rain"]\n',
            r"unknown case 'rain'; valid cases: \['clean', 'noise', 'interference'\]",
        ),
        ('[campaign]\nidentification = "jturn"\nmanoeuvres = ["jturn"]\n', r"must be an identification run"),
        ('[campaign]\nidentification = "dyno_ident"\nmanoeuvres = ["dyno_ident"]\n', r"manoeuvres must be validation"),
        (
            '[campaign]\nidentification = "dyno_ident"\nmanoeuvres = ["jturn"]\nmethods = ["csir", "kalman"]\n'
            "[tuning]\nbudget = 2\n[tuning.grid.csir]\nwindow = [100, 200]\n",
            r"\[tuning.grid\]: grids are no longer read; give each tuned hyperparameter's range "
            r"instead, \[tuning.space.<method>\] knob = \{ low = ",
        ),
        (
            '[campaign]\nidentification = "dyno_ident"\nmanoeuvres = ["jturn"]\nmethods = ["kalman"]\n'
            "[tuning.space.kalman]\nfx_rate_std = { low = 10.0, high = 1.0 }\n",
            r"\[tuning.space.kalman\]: method 'kalman', knob 'fx_rate_std': low = 10.0 must be below high = 1.0",
        ),
        (
            '[campaign]\nidentification = "dyno_ident"\nmanoeuvres = ["jturn"]\nmethods = ["kalman"]\n'
            '[tuning.space.kalman]\nfx_rate_std = { low = 0.0, high = 1.0, scale = "log" }\n',
            r"knob 'fx_rate_std': a log scale needs low > 0",
        ),
        (
            '[campaign]\nidentification = "dyno_ident"\nmanoeuvres = ["jturn"]\nmethods = ["kalman"]\n'
            "[tuning.space.kalman]\nmy_knob = { high = 1.0 }\n",
            r"knob 'my_knob': missing 'low' \(only the shared knobs",
        ),
        (
            '[campaign]\nidentification = "dyno_ident"\nmanoeuvres = ["jturn"]\nmethods = ["pio_model"]\n'
            "[tuning.space.pio_model]\npole_bandwidth = {}\n[tuning.fixed.pio_model]\npoles = [-1.0, -1.0, -4.0]\n",
            r"\[tuning.pio_model\]: \['poles'\] both searched",
        ),
        (
            '[campaign]\nidentification = "dyno_ident"\nmanoeuvres = ["jturn"]\n'
            '[plants.Vehicle4WIDEV]\nfmu = "nope.fmu"\n',
            r"FMU file '.*nope.fmu' does not exist",
        ),
        ("[campaign]\nmanoeuvres = []\n", r"\[campaign\].manoeuvres: needs at least one scenario"),
        ("[campain]\n", r"unknown table \[campain\]"),
        (
            'plants = 3\n[campaign]\nidentification = "dyno_ident"\nmanoeuvres = ["jturn"]\n',
            r"\[plants\]: must be a table of plants",
        ),
        (
            'tuning = 3\n[campaign]\nidentification = "dyno_ident"\nmanoeuvres = ["jturn"]\n',
            r"\[tuning\]: must be a table",
        ),
        (
            '[campaign]\nidentification = "dyno_ident"\nmanoeuvres = ["jturn"]\nmethods = ["csir", "kalman", "csir"]\n',
            r"\[campaign\]\.methods: method 'csir' is listed twice",
        ),
        (
            '[campaign]\nidentification = "dyno_ident"\nmanoeuvres = ["jturn", "sine_steer", "jturn"]\n',
            r"\[campaign\]\.manoeuvres: scenario 'jturn' is listed twice",
        ),
    ],
    ids=[
        "scenario",
        "method",
        "key",
        "case",
        "ident-kind",
        "manoeuvre-kind",
        "grid-refused",
        "space-order",
        "space-log",
        "space-missing",
        "searched-and-fixed",
        "missing-fmu",
        "no-manoeuvre",
        "table",
        "plants-not-table",
        "tuning-not-table",
        "method-twice",
        "manoeuvre-twice",
    ],
)
def test_config_errors_name_the_key_and_the_valid_values(tmp_path, text, match):
    with pytest.raises(ConfigError, match=match):
        load_config(_cfg_file(tmp_path, text))


def test_an_unknown_method_is_named_once_not_also_as_a_grid_budget_problem(tmp_path):
    with pytest.raises(ConfigError) as err:
        load_config(_cfg_file(tmp_path, '[campaign]\nmethods = ["nosuch", "pio_model"]\n'))
    lines = str(err.value).splitlines()[1:]
    assert len(lines) == 1 and "unknown method 'nosuch'" in lines[0], lines


def _without(raw: dict, campaign_keys=()) -> dict:
    out = copy.deepcopy(raw)
    for k in campaign_keys:
        out["campaign"].pop(k, None)
    return out


def test_minimal_config_is_the_default_except_the_keys_it_sets(tmp_path):
    p = tmp_path / "mine.toml"
    p.write_text('[campaign]\nmethods = ["pio_model", "kalman"]\nseed = 7\n')
    mine, default = load_config(p), load_config(None)
    assert mine.methods == ("pio_model", "kalman") and mine.seed == 7
    assert mine.name == "mine" and mine.description == ""  # name and description are not inherited
    assert mine.identification.name == default.identification.name == "dyno_ident"
    assert [s.name for s in mine.manoeuvres] == [s.name for s in default.manoeuvres]
    assert mine.cases == default.cases
    assert (mine.tuning_budget, mine.tuning_metric) == (default.tuning_budget, default.tuning_metric)
    assert mine.spaces == default.spaces and mine.fixed == default.fixed
    assert mine.solver == default.solver and mine.plants == default.plants == {}
    # nor are the tracking runs and the extra pairs (docs/runs.md, "Tracking runs")
    assert mine.tracking == () and default.tracking and "compare" not in mine.raw["campaign"]
    changed = ("methods", "seed", "name", "description", "tracking", "compare")
    assert _without(mine.raw, changed) == _without(default.raw, changed)
    assert mine.raw["campaign"]["seed"] == 7 and mine.raw["campaign"]["name"] == "mine"


def test_user_tables_replace_per_key_per_method_and_lists_whole(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text(
        textwrap.dedent("""
        [campaign]
        manoeuvres = ["jturn"]
        [disturbance.interference]
        spike_rate = 3.0
        [tuning.space.cffsir]
        window = { low = 500, high = 1000, integer = true }
        memory_time = {}
        [tuning.space.kalman]
        fx_rate_std = { low = 100.0, high = 12800.0, scale = "log" }
    """)
    )
    cfg, default = load_config(p), load_config(None)
    assert [s.name for s in cfg.manoeuvres] == ["jturn"]  # a list is replaced, not merged
    intf, dint = cfg.cases[2].interference, default.cases[2].interference
    assert intf.spike_rate == 3.0 and intf.burst_rate == dint.burst_rate and intf.offset_max == dint.offset_max
    # a method the user tunes: its default space AND fixed tables are replaced (no stale 'window' fixed)
    assert cfg.spaces["cffsir"] == {
        "window": {"low": 500.0, "high": 1000.0, "scale": "log", "integer": True},  # shared scale
        "memory_time": {"low": 0.1, "high": 100.0, "scale": "log", "integer": False},
    }  # shared range
    assert "cffsir" not in cfg.fixed
    assert cfg.spaces["kalman"] == {"fx_rate_std": {"low": 100.0, "high": 12800.0, "scale": "log", "integer": False}}
    assert "kalman" not in cfg.fixed  # no default meas_std
    for m in ("csir", "aff", "pio_model", "pi_classic"):  # the others keep the default's
        assert cfg.spaces[m] == default.spaces[m] and cfg.fixed.get(m) == default.fixed.get(m)
    assert cfg.tuning_budget == default.tuning_budget == 48


def test_unknown_key_in_a_minimal_config_names_the_file_and_the_key(tmp_path):
    p = tmp_path / "mine.toml"
    p.write_text("[tuning]\nbudjet = 8\n")
    with pytest.raises(ConfigError, match=r"mine\.toml \[tuning\]: unknown key 'budjet'; valid keys: \["):
        load_config(p)
    p.write_text("[disturbance.interference]\nspike_rat = 1.0\n")
    with pytest.raises(ConfigError, match=r"mine\.toml \[disturbance\.interference\].*spike_rat"):
        load_config(p)


def test_a_user_budget_applies_to_every_method_alike(tmp_path):
    cfg = load_config(_cfg_file(tmp_path, "[tuning]\nbudget = 4\n"))
    assert cfg.tuning_budget == 4 and cfg.spaces == load_config(None).spaces
    with pytest.raises(ConfigError, match=r"\[tuning\].budget: expected an integer >= 1"):
        load_config(_cfg_file(tmp_path, "[tuning]\nbudget = 0\n"))


@pytest.mark.parametrize("quick", [False, True])
def test_resolved_config_round_trips_through_load_config(tmp_path, quick):
    p = tmp_path / "mine.toml"
    p.write_text(
        '[campaign]\nmethods = ["csir"]\nseed = 11\n[[criteria]]\nmetric = "mae"\nmethod = "csir"\nmax = 1000.0\n'
    )
    cfg = load_config(p, quick=quick)
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.toml").write_text(tomli_w.dumps(cfg.raw))
    again = load_config(run / "config.toml")
    assert again.raw == cfg.raw
    assert (again.name, again.methods, again.seed, again.quick) == ("mine", ("csir",), 11, quick)
    assert again.spaces == cfg.spaces and again.fixed == cfg.fixed and again.cases == cfg.cases
    assert again.identification == cfg.identification and again.manoeuvres == cfg.manoeuvres


def test_default_and_quick_configs():
    full, quick = load_config(None), load_config(None, quick=True)
    assert [s.name for s in full.manoeuvres] == ["dyno_valid", "jturn", "sine_steer", "heat_launches"]
    assert [c.name for c in full.cases] == ["clean", "noise", "interference"]
    assert set(full.methods) == {
        "cffsir",
        "csir",
        "aff",
        "rls",
        "riv",
        "pio_model",
        "pio_adapt",
        "pi_classic",
        "kalman",
    }
    # one budget for all; every observer-based method searches the same pole bandwidth and kp_scale
    assert full.tuning_budget == 48
    observers = [m for m in full.methods if m not in ("kalman",)]
    assert all(
        full.spaces[m]["pole_bandwidth"] == {"low": 2.0, "high": 2000.0, "scale": "log", "integer": False}
        for m in observers
    )
    assert all(
        full.spaces[m]["kp_scale"]["low"] == 0.0 and full.spaces[m]["kp_scale"]["high"] == 1.0
        for m in observers
        if m != "pi_classic"
    )
    # the prefilter is not searched by default (searching it dilutes the shared budget, see
    # docs/findings.md): 10 Hz for every identified method, each with the row split (its
    # current equation from a raw-data fit of the same method: the same reach for all)
    identified = ("cffsir", "csir", "aff", "rls", "riv")
    assert not any("prefilter" in full.spaces[m] for m in identified)
    assert all(full.fixed[m]["prefilter"] == 10.0 for m in identified)
    assert all(full.fixed[m]["electrical_row"] == "compensated" for m in identified)
    assert quick.identification.duration < full.identification.duration
    assert all(q.duration < f.duration for q, f in zip(quick.manoeuvres, full.manoeuvres))
    with pytest.raises(ConfigError, match="does not exist"):
        load_config("/nonexistent/campaign.toml")


def test_dyno_fmu_without_t_load_input_names_the_signal_and_the_scenario_key(tmp_path):
    """A dynamometer FMU mapped without ``T_load`` runs the scenario's runs without absorber
    excitation and refuses, with a message naming the signal and ``load_excitation``, a run
    that commands it."""
    from testbench.exporter import ensure_fmu
    from testbench.plant import Plant
    from testbench.sim.loop import CellError

    fmu = ensure_fmu("ChassisDynamometer")
    mapping = write_dyno_signal_map(tmp_path / "dyno_without_t_load.toml", without="T_load", declare_plant=True)
    s = load_scenario("dyno_ident")
    assert s.driver.load_excitation == 100.0 and s.segments[-1].load_excitation == 0.0
    held_out = dataclasses.replace(s.segments[-1], duration=0.05)
    excited = dataclasses.replace(s.segments[0], duration=0.05)

    def factory():
        return Plant.from_fmu(fmu, signals=mapping, parameters=s.plant_parameters)

    quiet = simulate(dataclasses.replace(s, segments=(held_out,)), DisturbanceCase("clean"), 1, factory)
    assert len(quiet) == 50 and np.all(np.isfinite(quiet.fx_true_FL))
    with pytest.raises(
        CellError,
        match=r"scenario 'dyno_ident' \(.*dyno_ident\.toml\), run 2: the plant "
        r"has no input signal 'T_load' .*inputs: U\), but the scenario's "
        r"'load_excitation' is 100 N m > 0; set load_excitation = 0",
    ):
        simulate(dataclasses.replace(s, segments=(held_out, excited)), DisturbanceCase("clean"), 1, factory)


def test_plant_without_a_recorded_output_names_the_signal(tmp_path):
    """An identification run records the dynamometer's force sensor: a map without
    ``Fx_sensor`` is refused before the run starts, naming the signal."""
    from testbench.exporter import ensure_fmu
    from testbench.plant import Plant
    from testbench.sim.loop import CellError

    fmu = ensure_fmu("ChassisDynamometer")
    mapping = write_dyno_signal_map(tmp_path / "dyno_without_fx_sensor.toml", without="Fx_sensor")
    s = load_scenario("dyno_ident")
    s = dataclasses.replace(s, segments=(dataclasses.replace(s.segments[0], duration=0.05),))
    with pytest.raises(
        CellError,
        match=r"run 1: the plant has no output signal\(s\) 'Fx_sensor' that the loop "
        r"records on identification runs of ChassisDynamometer \(outputs: "
        r"i, w, Fx, w_roller, R\)",
    ):
        simulate(
            s, DisturbanceCase("clean"), 1, lambda: Plant.from_fmu(fmu, signals=mapping, parameters=s.plant_parameters)
        )


def test_ready_cells_go_identification_first_then_longest_first(tmp_path, monkeypatch):
    """One worker: the identification cells first (each unlocks its case's validation cells),
    then the validation cells by decreasing work (the 4-wheel J-turn before the 1-wheel dyno)."""
    from testbench.campaign import scheduler as scheduler_mod

    order = []
    real = scheduler_mod.execute_cell

    def spy(task):
        order.append(task.cell_id)
        return real(task)

    monkeypatch.setattr(scheduler_mod, "execute_cell", spy)
    run_campaign(load_config(write_tiny_campaign(tmp_path)), reports_dir=tmp_path / "r", jobs=1, progress=False)
    assert order == [
        "tiny_ident__clean",
        "tiny_ident__noise",
        "tiny_turn__clean",
        "tiny_turn__noise",
        "tiny_dyno__clean",
        "tiny_dyno__noise",
    ]
