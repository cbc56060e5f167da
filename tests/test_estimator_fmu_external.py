"""[estimator_fmus.<id>]: estimator FMUs as methods of a campaign. An exported estimator given
back scores the same metrics as the built-in method; a crashing, hanging, failing or exiting
FMU fails that method on that wheel only; the table is checked before the first cell."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
import tomli_w
from estimator_fmu_run import FIXED, write_campaign, write_one_cell
from third_party_fmus import RPM, without_start, write_estimator_signal_map

from testbench.campaign import ConfigError, load_config, run_campaign
from testbench.cli import main as fxbench
from testbench.signals import WHEELS


def _status(run_dir: Path, cell: str) -> dict:
    return json.loads((run_dir / "cells" / cell / "status.json").read_text())


def _linear(traces: pd.DataFrame, w: str) -> np.ndarray:
    """What the test FMU bad_est computes: U + 2 i - 3 rpm (its default coefficients)."""
    return traces[f"U_{w}"].to_numpy() + 2.0 * traces[f"i_{w}"].to_numpy() - 3.0 * (traces[f"w_{w}"].to_numpy() / RPM)


@pytest.fixture(scope="module")
def given_back(est_run, tmp_path_factory):
    """The clean case again, with every exported fixed-model estimator of est_run as an
    external method (FMI 3.0; kalman also as FMI 2.0)."""
    folder = tmp_path_factory.mktemp("given_back")
    exported = {}
    for m in FIXED:
        out = folder / f"{m}.fmu"
        assert fxbench(["export-estimator", str(est_run.run_dir), "--method", m, "--out", str(out)]) == 0
        exported[f"fmu_{m}"] = (m, out)
    out = folder / "kalman2.fmu"
    assert (
        fxbench(
            ["export-estimator", str(est_run.run_dir), "--method", "kalman", "--fmi-version", "2.0", "--out", str(out)]
        )
        == 0
    )
    exported["fmu2_kalman"] = ("kalman", out)
    extra = '[campaign]\ncases = ["clean"]\nvariants = ["nominal"]\n' + "".join(
        f'[estimator_fmus.{ident}]\nfmu = "{path}"\n' for ident, (_, path) in exported.items()
    )
    cfg_path = write_campaign(folder, extra)
    cfg = load_config(cfg_path)
    run_dir = run_campaign(cfg, reports_dir=folder / "reports", jobs=1, progress=False)
    return run_dir, exported


def test_an_exported_estimator_given_back_scores_the_same_metrics(given_back):
    run_dir, exported = given_back
    metrics = pd.read_csv(run_dir / "metrics.csv")
    assert set(exported) <= set(metrics.method)
    metrics = metrics[metrics.manoeuvre != "est_ident"]  # eigenvalue errors: built-in only
    key = ["manoeuvre", "case", "wheel", "metric"]
    for ident, (method, _) in exported.items():
        ours = metrics[metrics.method == method].set_index(key).value.sort_index()
        theirs = metrics[metrics.method == ident].set_index(key).value.sort_index()
        assert len(ours) == len(theirs) > 0 and ours.index.equals(theirs.index)
        assert np.all(np.isfinite(theirs.to_numpy())), ident
        np.testing.assert_allclose(theirs.to_numpy(), ours.to_numpy(), rtol=1e-12, atol=0, err_msg=ident)
    for cell in ("est_dyno__clean", "est_turn__clean"):
        st = _status(run_dir, cell)
        assert st["state"] == "done" and not st["method_failures"], st
        tr = pd.read_parquet(run_dir / "cells" / cell / "traces.parquet")
        for ident, (method, _) in exported.items():
            for w in ["FL"] if cell.startswith("est_dyno") else WHEELS:
                assert np.array_equal(tr[f"fx_{ident}_{w}"], tr[f"fx_{method}_{w}"]), (cell, ident, w)
    meta = json.loads((run_dir / "metadata.json").read_text())
    assert set(exported) <= set(meta["methods"])
    assert all(len(v["fmu_sha256"]) == 64 for v in meta["estimator_fmus"].values())
    resolved = load_config(run_dir / "config.toml")  # --resume reads it back
    assert set(resolved.estimator_fmus) == set(exported)


# ------------------------------------------------------------------------ containment
#: id -> (wheel it fails on, time of the fault [s], words of the message)
FAULTS = {
    "segfault": ("FR", 0.1, "crashed the process running it (SIGSEGV) at t = 0.100 s (run 1)"),
    "hangs": ("FL", 0.2, "made no progress for 1 s (stopped) at t = 0.200 s (run 1)"),
    "errors": ("RL", 0.05, "fmi2DoStep returned 3 (Error)"),
    "nans": ("RR", 0.3, "non-finite Fx estimate (nan) at t = 0.300 s (run 1)"),
    "exits": ("FL", 0.15, "exited with status 7"),
}
#: id -> fault_mode of the test FMU bad_est (1 segfault, 2 fmi2DoStep error, 3 NaN, 4 hangs, 5 exit)
FAULT_MODES = {"segfault": 1, "hangs": 4, "errors": 2, "nans": 3, "exits": 5}


def _bad_estimators_toml(fmu: Path) -> str:
    """The campaign (est_turn, clean, pio_model) with bad_est as ``linear`` (no fault) and once per
    :data:`FAULTS` entry, failing in its mode on its wheel (1..4: FL, FR, RL, RR) from its time;
    ``hangs`` with a 1 s progress timeout."""
    tables: dict[str, dict] = {"linear": {"fmu": str(fmu), "signals": "map.toml"}}
    for ident, (wheel, t_fault, _) in FAULTS.items():
        fault = {"fault_mode": FAULT_MODES[ident], "fault_after": t_fault, "fault_wheel": WHEELS.index(wheel) + 1}
        tables[ident] = {"fmu": str(fmu), "signals": "map.toml", "parameters": fault}
    tables["hangs"]["timeout_s"] = 1.0
    campaign = {"manoeuvres": ["est_turn"], "cases": ["clean"], "variants": ["nominal"], "methods": ["pio_model"]}
    return tomli_w.dumps({"campaign": campaign, "estimator_fmus": tables})


@pytest.fixture(scope="module")
def bad_run(tmp_path_factory, fmus):
    folder = tmp_path_factory.mktemp("bad_estimators")
    write_estimator_signal_map(folder)
    bad = fmus["bad_est"]
    cfg = load_config(write_campaign(folder, _bad_estimators_toml(bad)))
    return run_campaign(cfg, reports_dir=folder / "reports", jobs=1, progress=False)


def test_a_crashing_or_hanging_estimator_fmu_fails_that_method_on_that_wheel_only(bad_run):
    st = _status(bad_run, "est_turn__clean")
    assert st["state"] == "done", st
    failures = st["method_failures"]
    assert set(failures) == {f"{ident}/{w}" for ident, (w, _, _) in FAULTS.items()}, failures
    tr = pd.read_parquet(bad_run / "cells" / "est_turn__clean" / "traces.parquet")
    t = tr["t"].to_numpy()
    for ident, (wheel, t_fault, words) in FAULTS.items():
        assert words in failures[f"{ident}/{wheel}"], failures[f"{ident}/{wheel}"]
        for w in WHEELS:
            got, ref = tr[f"fx_{ident}_{w}"].to_numpy(), _linear(tr, w)
            before = t < t_fault - 1e-9
            np.testing.assert_allclose(got[before], ref[before], rtol=1e-12, atol=1e-9)
            if w == wheel:  # from the fault on: nothing
                assert np.all(np.isnan(got[~before])), (ident, w)
            else:  # the other wheels ran to the end, also those after a crash
                np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-9, err_msg=f"{ident} {w}")
    metrics = pd.read_csv(bad_run / "metrics.csv")
    mae = metrics[(metrics.metric == "mae")].set_index(["method", "wheel"]).value
    assert np.isfinite(mae[("pio_model", "mean")]) and np.isfinite(mae[("linear", "mean")])
    assert np.isnan(mae[("segfault", "FR")]) and np.isfinite(mae[("segfault", "RL")])


def test_the_report_names_each_failed_estimator_fmu_with_its_cell_wheel_and_reason(bad_run, capsys):
    from testbench.cli.report import print_outcome
    from testbench.report import finish_run

    outcome = finish_run(bad_run)
    got = {(f.cell_id, f.method, f.wheels): f.reason for f in outcome.method_failures}
    assert set(got) == {("est_turn__clean", ident, (wheel,)) for ident, (wheel, _, _) in FAULTS.items()}
    html_text = outcome.index_html.read_text(encoding="utf-8")
    print_outcome(outcome)
    out = capsys.readouterr().out
    for ident, (wheel, _, words) in FAULTS.items():
        reason = got[("est_turn__clean", ident, (wheel,))]
        assert words in reason and "\n" not in reason
        assert f"method FAILED: {ident} in cell est_turn__clean, wheel {wheel}: {reason}\n" in out
        assert (
            f'<tr class="failed" data-method="{ident}"><td>est_turn__clean</td><td>{ident}</td><td>{wheel}</td>'
        ) in html_text
    assert out.index("method FAILED") < out.index(str(outcome.index_html))  # path stays last


def _dyno_run_with(tmp_path: Path, ident: str, fmu: Path, **entry: Any) -> Path:
    """The run directory of one clean, nominal ``est_dyno`` cell (pi_classic) with the estimator
    FMU ``fmu`` as ``[estimator_fmus.<ident>]``, ``entry`` the table's further keys."""
    cfg = write_one_cell(tmp_path, "est_dyno", "pi_classic", {ident: {"fmu": fmu, **entry}})
    return run_campaign(load_config(cfg), reports_dir=tmp_path / "reports", jobs=1, progress=False)


def test_a_failing_run_ends_that_run_and_the_next_run_starts_afresh(tmp_path, fmus):
    """Two runs of the dynamometer: the FMU fails 0.05 s into each, fresh instance each time."""
    run_dir = _dyno_run_with(tmp_path, "errors", fmus["bad_est"], parameters={"fault_mode": 2, "fault_after": 0.05})
    tr = pd.read_parquet(run_dir / "cells" / "est_dyno__clean" / "traces.parquet")
    got, ref = tr["fx_errors_FL"].to_numpy(), _linear(tr, "FL")
    seg, t = tr["segment"].to_numpy(), tr["t"].to_numpy()
    for s in (0, 1):
        rows = np.flatnonzero(seg == s)
        local = t[rows] - t[rows[0]]
        ok = local < 0.05 - 1e-9
        np.testing.assert_allclose(got[rows][ok], ref[rows][ok], rtol=1e-12, atol=1e-9)
        assert np.all(np.isnan(got[rows][~ok]))
    msg = _status(run_dir, "est_dyno__clean")["method_failures"]["errors/FL"]
    assert "failing on purpose" in msg and "(run 1)" in msg


def test_a_short_timeout_does_not_count_the_child_start_up(tmp_path, fmus, monkeypatch):
    """The child's start-up (Python, its imports, the FMU's extraction) is made to last at least
    2 s (a sitecustomize that sleeps), longer than timeout_s 1 s; before a job's first sample
    the supervisor allows STARTUP_S, so a healthy FMU runs to the end (before, it was stopped
    at t = 0). The timeout is not shorter: after the first sample it bounds the time between
    samples, which on a loaded machine exceeded 0.15 s."""
    slow = tmp_path / "slow_start"
    slow.mkdir()
    (slow / "sitecustomize.py").write_text("import time\n\ntime.sleep(2.0)\n")
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [str(slow), os.environ.get("PYTHONPATH")])))
    run_dir = _dyno_run_with(tmp_path, "quick", fmus["bad_est"], timeout_s=1.0, parameters={"fault_mode": 0})
    assert _status(run_dir, "est_dyno__clean")["method_failures"] == {}
    tr = pd.read_parquet(run_dir / "cells" / "est_dyno__clean" / "traces.parquet")
    np.testing.assert_allclose(tr["fx_quick_FL"].to_numpy(), _linear(tr, "FL"), rtol=1e-12, atol=1e-9)


def test_a_model_exchange_estimator_fmu_is_integrated_like_a_plant(tmp_path, fmus):
    """The child's stepping of an ME FMU (CVODE, fresh instance per run) equals stepping it
    in this process with the plant runtime."""
    from testbench.estimator_fmu.external import EstimatorFmuSpec, run_estimator_fmus, signal_map
    from testbench.plant import Plant
    from testbench.plant.fmu_file import read_fmu_description

    (tmp_path / "me.toml").write_text('[inputs]\nU = "drive.u"\n[outputs]\nFx_hat = "sensor.y"\n')
    spec = EstimatorFmuSpec(
        "stiff", str(fmus["stiff_me"]), str(tmp_path / "me.toml"), interface="ModelExchange", solver="cvode"
    )
    n = 60
    k = np.arange(2 * n)
    traces = pd.DataFrame(
        {
            "t": np.r_[k[:n], k[:n]] * 1e-3,
            "segment": np.repeat([0, 1], n),
            "U_FL": np.sin(0.2 * k) + 1.0,
            "i_FL": 0.0,
            "w_FL": 0.0,
        }
    )
    assert run_estimator_fmus({"stiff": spec}, traces, ("FL",), 1e-3) == {}
    smap = signal_map(spec.signals, read_fmu_description(spec.fmu))
    ref = []
    with Plant.from_fmu(spec.fmu, signals=smap, interface="me") as plant:
        for s in (0, 1):
            plant.reset(0.0)
            for u in traces["U_FL"].to_numpy()[s * n : (s + 1) * n]:
                plant.set_inputs({"U": u})
                plant.advance(1e-3)
                ref.append(plant.outputs()["Fx_hat"])
    assert np.array_equal(traces["fx_stiff_FL"].to_numpy(), np.array(ref))


# ------------------------------------------------------------------------- validation
def _problems(tmp_path: Path, table: str, fmus) -> str:
    write_estimator_signal_map(tmp_path)
    (tmp_path / "plant_map.toml").write_text('[fmu]\nplant = "ElectricDriveWheel"\n[inputs]\nU = "volt"\n')
    (tmp_path / "fz_map.toml").write_text('[inputs]\nU = "volt"\n[outputs]\nFz = "force"\n')
    (tmp_path / "noforce_map.toml").write_text('[inputs]\nU = "volt"\n')
    (tmp_path / "not_an.fmu").write_text("hello")
    text = table.format(bad=fmus["bad_est"], lag=fmus["lag_cs"])
    with pytest.raises(ConfigError) as info:
        load_config(write_campaign(tmp_path, text))
    return str(info.value)


@pytest.mark.parametrize(
    "table, needle",
    [
        ('[estimator_fmus.x1]\nfmu = "missing.fmu"', "[estimator_fmus.x1].fmu: FMU file"),
        ('[estimator_fmus.x1]\nfmu = "not_an.fmu"', "not an FMU: not a zip archive"),
        ('[estimator_fmus.x1]\nfmu = "{bad}"', "no variable 'Fx_hat'; give signals"),
        (
            '[estimator_fmus.x1]\nfmu = "{bad}"\nsignals = "plant_map.toml"',
            "plant_map.toml [fmu].plant: an estimator FMU's map names no plant, got 'ElectricDriveWheel'",
        ),
        (
            '[estimator_fmus.x1]\nfmu = "{bad}"\nsignals = "fz_map.toml"',
            "fz_map.toml [outputs].Fz: not an output signal of an estimator FMU. No close match.",
        ),
        (
            '[estimator_fmus.x1]\nfmu = "{bad}"\nsignals = "noforce_map.toml"',
            'noforce_map.toml: an estimator FMU\'s map binds its force: [outputs] Fx_hat = "..."',
        ),
        ('[estimator_fmus.x1]\nfmu = "{bad}"\nsignals = "nomap.toml"', "[estimator_fmus.x1].signals: mapping file"),
        ('[estimator_fmus.kalman]\nfmu = "{bad}"\nsignals = "map.toml"', "'kalman' is a built-in method"),
        (
            '[estimator_fmus.true]\nfmu = "{bad}"\nsignals = "map.toml"',
            "[estimator_fmus.true]: the id 'true' is reserved ('true', 'meas', 'ref'); choose another name",
        ),
        (
            '[estimator_fmus.Bad-Id]\nfmu = "{bad}"\nsignals = "map.toml"',
            "[estimator_fmus.Bad-Id]: expected an id of lower case letters, digits and _, starting with a letter, "
            "got 'Bad-Id'",
        ),
        (  # the plug-ins' reserved ids are the estimator FMUs': one check of a further method's id
            '[estimator_fmus.ref]\nfmu = "{bad}"\nsignals = "map.toml"',
            "[estimator_fmus.ref]: the id 'ref' is reserved ('true', 'meas', 'ref'); choose another name",
        ),
        ('[estimator_fmus.x1]\nfmu = "{bad}"\nsignals = "map.toml"\ncolour = 1', "unknown key 'colour'; valid keys: ["),
        (
            '[estimator_fmus.x1]\nfmu = "{bad}"\nsignals = "map.toml"\ninterface = "me"',
            "has no ModelExchange interface",
        ),
        ('[estimator_fmus.x1]\nfmu = "{bad}"\nsignals = "map.toml"\ntimeout_s = 0', "timeout_s: expected a number"),
        ('[estimator_fmus.x1]\nfmu = "{bad}"\nsignals = "map.toml"\nparameters = {{ gain = 2 }}', "gain"),
        ('[estimator_fmus.x1]\nfmu = "{lag}"\n', "no variable 'Fx_hat'"),
        ("[estimator_fmus]\nx1 = 3", "[estimator_fmus.x1]: must be a table, got 3"),
    ],
)
def test_the_table_is_checked_before_any_cell_with_one_line_per_problem(tmp_path, fmus, table, needle):
    msg = _problems(tmp_path, table, fmus)
    lines = msg.splitlines()[1:]
    assert len(lines) == 1 and needle in lines[0], msg
    assert "estimator_fmus" in lines[0]


def test_an_unfed_fmu_input_is_named(tmp_path, fmus):
    (tmp_path / "two.toml").write_text('[inputs]\nU = "volt"\ni = "amp"\n[outputs]\nFx_hat = "force"\n')
    bare = without_start(fmus["bad_est"], tmp_path / "bare.fmu", "speed")  # with a start: kept
    msg = _problems(tmp_path, f'[estimator_fmus.x1]\nfmu = "{bare}"\nsignals = "two.toml"', fmus)
    assert "FMU input(s) speed are fed by nothing" in msg


def test_fxbench_run_refuses_a_bad_table_before_the_first_cell(tmp_path, fmus, capsys):
    cfg = write_campaign(tmp_path, f'[estimator_fmus.kalman]\nfmu = "{fmus["bad_est"]}"\n')
    code = fxbench(["run", str(cfg), "--reports-dir", str(tmp_path / "reports"), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and "[estimator_fmus.kalman]" in err and "built-in method" in err
    assert not (tmp_path / "reports").exists() or not any((tmp_path / "reports").iterdir())


def test_a_config_without_the_table_has_no_external_methods():
    cfg = load_config(None)
    assert cfg.estimator_fmus == {} and cfg.all_methods == cfg.methods
    assert shutil.which("gcc")  # the test FMUs and exports are compiled with it
