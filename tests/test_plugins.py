"""Python estimator plug-ins ([estimators.<id>], testbench.campaign.plugins): a package written
outside the repository, run as methods of a small campaign; scored, reported, compared and
refused for export like the built-in methods; faults fail the method, not the cell; the table is
checked before the first cell."""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import tiny_scenarios
from campaign_toml import campaign_toml, write_campaign_folder

from estimators.edwm import EDWMParams
from testbench.campaign import load_config, run_campaign
from testbench.campaign.config import ConfigError
from testbench.campaign.plugins import (
    PluginError,
    build_plugin,
    check_search_space,
    plugin_context,
    plugin_search_space,
)
from testbench.signals import WHEELS

PACKAGE = '''
import time

class Zero:
    """Estimates no force at all."""
    def __init__(self, Ts, params, **kw):
        self.Ts = Ts
    def update(self, U, i, w):
        return 0.0

class MeanForce:
    """The mean measured force of the identification data it is fitted on."""
    def __init__(self, Ts, params):
        self.level = None
    def fit(self, U, Fx, i, w, segment):
        self.level = float(Fx.mean())
        self.runs = sorted(set(segment.tolist()))
    def update(self, U, i, w):
        return self.level

class NoUpdate:
    def __init__(self, Ts, params):
        pass

class Faulty:
    """Fails once the wheel turns faster than w_above [rad/s]: raises, NaN or hangs."""
    search_space = {"gain": {"low": 0.1, "high": 10.0, "scale": "log", "integer": False}}
    def __init__(self, Ts, params, mode="raise", w_above=1e9, gain=1.0):
        self.mode, self.w_above = mode, w_above
    def update(self, U, i, w):
        if abs(w) > self.w_above:
            if self.mode == "raise":
                raise RuntimeError("boom")
            if self.mode == "nan":
                return float("nan")
            time.sleep(30.0)
        return 1.0
'''

SCENARIOS = {
    "pl_ident": tiny_scenarios.identification("pl_ident"),
    "pl_dyno": tiny_scenarios.dynamometer("pl_dyno", ((0.18, 0.4), (0.12, 0.3))),
    "pl_turn": tiny_scenarios.jturn("pl_turn"),
}


def _config(manoeuvres=("pl_dyno", "pl_turn"), cases=("clean", "noise"), extra: str = "") -> str:
    """The plug-in campaign (the model-based observer beside the plug-ins of ``extra``)."""
    return campaign_toml("plugins", "pl_ident", manoeuvres, methods=["pio_model"], cases=cases, seed=3, extra=extra)


#: the plug-ins of the module's run
ESTIMATORS = """
    [estimators.zero]
    class = "userobs:Zero"
    path = "../plugins"
    [estimators.meanforce]
    class = "userobs:MeanForce"
    path = "../plugins"
    # the dynamometer runs stay below 25 rad/s, the J-turn is at about 50 rad/s
    [estimators.raiser]
    class = "userobs:Faulty"
    path = "../plugins"
    options = { mode = "raise", w_above = 40.0 }
    [estimators.nonfinite]
    class = "userobs:Faulty"
    path = "../plugins"
    options = { mode = "nan", w_above = 40.0 }
    [estimators.sleeper]
    class = "userobs:Faulty"
    path = "../plugins"
    options = { mode = "sleep", w_above = 40.0 }
    timeout_s = 0.3
"""
#: the campaign without plug-ins, and with those of the module's run
BASE = _config()
CONFIG = _config(extra=ESTIMATORS)

FAULTS = {
    "raiser": "RuntimeError: boom",
    "nonfinite": "non-finite Fx estimate",
    "sleeper": "took longer than timeout_s = 0.3 s",
}


def _package(root: Path) -> Path:
    """``root/plugins/userobs.py``: a plug-in module outside the repository."""
    (root / "plugins").mkdir(parents=True, exist_ok=True)
    (root / "plugins" / "userobs.py").write_text(textwrap.dedent(PACKAGE))
    return root / "plugins"


def _campaign(root: Path, text: str) -> Path:
    return write_campaign_folder(root / "campaign", SCENARIOS, "plugins.toml", text)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    root = tmp_path_factory.mktemp("plugin_run")
    assert not str(root).startswith(str(Path(__file__).resolve().parents[1]))
    _package(root)
    cfg = load_config(_campaign(root, CONFIG))
    return run_campaign(cfg, reports_dir=root / "reports", jobs=1, progress=False)


def _metrics(run_dir: Path) -> pd.DataFrame:
    return pd.read_csv(run_dir / "metrics.csv")


def test_a_constant_zero_plugin_scores_the_mean_absolute_force_of_the_scored_samples(run):
    m = _metrics(run)
    for cell, wheels in (("pl_dyno__clean", ("FL",)), ("pl_turn__noise", WHEELS)):
        tr = pd.read_parquet(run / "cells" / cell / "traces.parquet")
        scored = tr["scored"].to_numpy(dtype=bool)
        manoeuvre, case = cell.split("__")
        for w in wheels:
            want = float(np.mean(np.abs(tr[f"fx_true_{w}"].to_numpy()[scored])))
            row = m[
                (m.manoeuvre == manoeuvre)
                & (m.case == case)
                & (m.method == "zero")
                & (m.wheel == w)
                & (m.metric == "mae")
            ]
            assert row.value.item() == want  # exactly: |0 - F| is |F|
            assert np.all(tr[f"fx_zero_{w}"].to_numpy() == 0.0)


def test_fit_receives_the_training_runs_the_identified_methods_get(run):
    ident = pd.read_parquet(run / "cells" / "pl_ident__clean" / "traces.parquet")
    train = ident["segment"].to_numpy() < ident["segment"].max()
    level = float(ident["fx_meas_FL"].to_numpy()[train].mean())
    tr = pd.read_parquet(run / "cells" / "pl_turn__clean" / "traces.parquet")
    for w in WHEELS:
        np.testing.assert_allclose(tr[f"fx_meanforce_{w}"].to_numpy(), level, rtol=1e-12)
    held = ~train
    np.testing.assert_allclose(ident["fx_meanforce_FL"].to_numpy()[held], level, rtol=1e-12)


def test_a_plugin_that_raises_returns_nan_or_hangs_fails_that_method_not_the_cell(run):
    import json

    for case in ("clean", "noise"):
        st = json.loads((run / "cells" / f"pl_turn__{case}" / "status.json").read_text())
        assert st["state"] == "done", st
        failures = st["method_failures"]
        for ident, words in FAULTS.items():
            for w in WHEELS:
                assert words in failures[f"{ident}/{w}"], failures
                assert "at t = " in failures[f"{ident}/{w}"]
        assert not any(k.startswith(("zero/", "pio_model/", "meanforce/")) for k in failures)
    m = _metrics(run)
    mae = m[m.metric == "mae"].set_index(["manoeuvre", "case", "method", "wheel"]).value
    for ident in FAULTS:
        assert np.isnan(mae[("pl_turn", "clean", ident, "mean")])
        assert np.isfinite(mae[("pl_dyno", "clean", ident, "mean")])  # below w_above: fine
    assert np.isfinite(mae[("pl_turn", "clean", "pio_model", "mean")])


def test_a_hanging_plugin_is_stopped_in_a_worker_process_too(tmp_path):
    import json

    _package(tmp_path)
    text = _config(
        manoeuvres=["pl_turn"],
        cases=["clean"],
        extra="""
        [estimators.sleeper]
        class = "userobs:Faulty"
        path = "../plugins"
        options = { mode = "sleep", w_above = 40.0 }
        timeout_s = 0.3
    """,
    )
    run_dir = run_campaign(
        load_config(_campaign(tmp_path, text)), reports_dir=tmp_path / "reports", jobs=2, progress=False
    )
    st = json.loads((run_dir / "cells" / "pl_turn__clean" / "status.json").read_text())
    assert st["state"] == "done"
    for w in WHEELS:
        assert "took longer than timeout_s = 0.3 s" in st["method_failures"][f"sleeper/{w}"]


def test_plugin_rows_in_the_metrics_the_report_and_compare(run):
    from testbench.compare import finish_comparison
    from testbench.report import finish_run

    m = _metrics(run)
    assert {"zero", "meanforce", "raiser", "nonfinite", "sleeper", "pio_model"} <= set(m.method)
    html = finish_run(run).index_html.read_text(encoding="utf-8")
    for ident in ("zero", "meanforce", "sleeper"):
        assert f'data-method="{ident}"' in html or f">{ident}<" in html, ident
    comparison = finish_comparison(run, run)
    cmp = pd.read_csv(run / "compare" / "compare.csv")
    assert {"zero", "meanforce"} <= set(cmp.method)
    assert comparison is not None


def test_export_estimator_refuses_a_plugin_with_a_clear_message(run):
    from testbench.estimator_fmu.record import SelectionError, select_model

    with pytest.raises(SelectionError, match="Python plug-in \\(userobs:Zero\\)"):
        select_model(run, "zero", case="clean", wheel="FL")


def test_the_run_records_each_plugin_and_its_options_as_its_tuning_point(run):
    import json

    from testbench.tomlfile import read_toml

    cfg = read_toml(run / "config.toml", ValueError, "config")
    assert cfg["estimators"]["raiser"]["class"] == "userobs:Faulty"
    assert cfg["estimators"]["raiser"]["options"] == {"mode": "raise", "w_above": 40.0}
    import hashlib

    meta = json.loads((run / "metadata.json").read_text())
    module = run.parents[1] / "plugins" / "userobs.py"
    assert meta["estimators"]["zero"]["module_sha256"] == hashlib.sha256(module.read_bytes()).hexdigest()
    assert meta["estimators"]["raiser"]["options"] == {"mode": "raise", "w_above": 40.0}
    assert "zero" in meta["methods"]
    again = load_config(run / "config.toml")  # what --resume reads
    assert again.plugins["raiser"] == load_config(run.parents[1] / "campaign" / "plugins.toml").plugins["raiser"]
    assert again.methods == ("pio_model", "zero", "meanforce", "raiser", "nonfinite", "sleeper")
    tuning = json.loads((run / "cells" / "pl_ident__clean" / "tuning.json").read_text())
    (point,) = tuning["raiser"]["points"]  # budget 1: one point, its options and the knob
    assert {k: point[k] for k in ("mode", "w_above")} == {"mode": "raise", "w_above": 40.0}
    assert set(point) == {"mode", "w_above", "gain"} and 0.1 <= point["gain"] <= 10.0
    assert "gain" in tuning["raiser"]["space"]
    assert tuning["zero"]["chosen"] == {}


# ------------------------------------------------------------------------ the table
def _problems(tmp_path: Path, table: str) -> str:
    _package(tmp_path)
    path = _campaign(tmp_path, BASE + textwrap.dedent(table))
    with pytest.raises(ConfigError) as err:
        load_config(path)
    return str(err.value)


@pytest.mark.parametrize(
    "table, words",
    [
        ('[estimators.a]\nclass = "nosuchmodule:X"\npath = "../plugins"\n', "cannot import module 'nosuchmodule'"),
        ('[estimators.a]\nclass = "userobs:Zer"\npath = "../plugins"\n', "has no attribute 'Zer'"),
        ('[estimators.a]\nclass = "userobs"\npath = "../plugins"\n', "must be 'module:attribute'"),
        ('[estimators.a]\nclass = "userobs:PACKAGE_NOT"\npath = "../nowhere"\n', "does not exist"),
        (
            '[estimators.a]\nclass = "userobs:MeanForce"\npath = "../plugins"\noptions = { gain = 1.0 }\n',
            "must accept the keywords Ts, params and the options ['gain']",
        ),
        (
            '[estimators.a]\nclass = "userobs:Zero"\npath = "../plugins"\noptions = { Ts = 1.0 }\n',
            "are given by the testbench",
        ),
        ('[estimators.a]\nclass = "userobs:time"\npath = "../plugins"\n', "is not a class"),
        ('[estimators.a]\nclass = "userobs:NoUpdate"\npath = "../plugins"\n', "has no method update"),
        (
            '[estimators.pio_model]\nclass = "userobs:Zero"\npath = "../plugins"\n',
            "[estimators.pio_model]: the id 'pio_model' is a built-in method; choose another name",
        ),
        (
            '[estimators.ref]\nclass = "userobs:Zero"\npath = "../plugins"\n',
            "[estimators.ref]: the id 'ref' is reserved ('true', 'meas', 'ref'); choose another name",
        ),
        (
            '[estimators.a]\nclass = "userobs:Zero"\npath = "../plugins"\n'
            '[estimator_fmus.a]\nfmu = "../plugins/userobs.py"\n',
            "[estimators.a]: the id 'a' is an estimator FMU's too ([estimator_fmus.a])",
        ),
        (
            '[estimators.a]\nklass = "userobs:Zero"\n',
            "unknown key 'klass'; valid keys: ['class', 'entry_point', 'options', 'path', 'timeout_s'] "
            "(did you mean 'class'?)",
        ),
        ('[estimators.a]\nclass = "userobs:Zero"\npath = "../plugins"\ntimeout_s = 0\n', "timeout_s"),
        ('[estimators.a]\nentry_point = "no-such-entry"\n', "no entry point 'no-such-entry'"),
    ],
)
def test_the_table_is_checked_before_any_cell_naming_the_plugin(tmp_path, table, words):
    msg = _problems(tmp_path, table)
    assert "[estimators." in msg and words in msg, msg


def test_a_bad_search_space_is_named_with_its_plugin_and_knob(tmp_path):
    (tmp_path / "plugins").mkdir()
    (tmp_path / "plugins" / "spaced.py").write_text(
        textwrap.dedent("""
        class Obs:
            search_space = {"gain": {"low": 0.0, "high": 1.0, "scale": "log"}}
            def __init__(self, Ts, params, gain=1.0): pass
            def update(self, U, i, w): return 0.0
    """)
    )
    path = _campaign(
        tmp_path,
        BASE + '[estimators.spaced]\nclass = "spaced:Obs"\npath = "../plugins"\n',
    )
    with pytest.raises(
        ConfigError,
        match=r"\[estimators.spaced\] search_space: knob 'gain': a log "
        r"scale needs low > 0",
    ):
        load_config(path)


def test_every_problem_of_the_table_at_once_each_on_its_line(tmp_path):
    msg = _problems(
        tmp_path,
        """
        [estimators.a]
        class = 3
        timeout_s = -1
        [estimators.b]
        class = "x:y"
        entry_point = "e"
        [estimators.c]
        class = "m:X"
        options = { Ts = 1.0 }
        [estimators.d]
        klass = "m:X"
        """,
    )
    assert [line.split(".toml ", 1)[1] for line in msg.splitlines()[1:]] == [
        '[estimators.a].class: expected str, got 3 ("module:attribute" of the class)',
        "[estimators.a].timeout_s: expected a number > 0 s, got -1 (seconds one call may take)",
        "[estimators.b]: give exactly one of 'class' (\"module:attribute\" of the class) and 'entry_point' "
        "(a name of the entry point group 'fxbench.estimators')",
        "[estimators.c]: options: ['Ts'] are given by the testbench, not by options",
        "[estimators.d]: unknown key 'klass'; valid keys: ['class', 'entry_point', 'options', 'path', "
        "'timeout_s'] (did you mean 'class'?)",
    ]  # (an entry's consistency is checked once its keys and types are right)


@pytest.mark.parametrize(
    "space, words",
    [
        ({"k": {"low": 1.0, "high": 1.0}}, "knob 'k': low = 1.0 must be below high = 1.0"),
        (
            {"k": {"low": 1.0, "high": 2.0, "scale": "cubic"}},
            "knob 'k'.scale: expected one of ['linear', 'log'], got 'cubic'",
        ),
        ({"k": {"low": 1.0, "high": 2.0, "step": 1}}, "knob 'k': unknown key 'step'"),
        ({"k": {"low": 1.2, "high": 1.8, "integer": True}}, "no integer between"),
        ({"k": {"low": "a", "high": 2.0}}, "knob 'k'.low: expected float, got 'a'"),
        ({"k": {"high": 2.0}}, "knob 'k': missing 'low'"),
        ({"k k": {"low": 1.0, "high": 2.0}}, "a knob must be a keyword name"),
        ([1, 2], "expected a mapping"),
    ],
)
def test_search_space_checks(space, words):
    with pytest.raises(PluginError) as err:
        check_search_space(space, "plug-in 'p'")
    assert words in str(err.value) and "plug-in 'p'" in str(err.value)


def test_the_search_space_is_exposed_for_the_tuner(tmp_path):
    _package(tmp_path)
    cfg = load_config(_campaign(tmp_path, CONFIG))
    assert plugin_search_space("raiser", cfg.plugins) == {
        "gain": {"low": 0.1, "high": 10.0, "scale": "log", "integer": False}
    }
    assert plugin_search_space("zero", cfg.plugins) == {}
    with pytest.raises(PluginError, match="not a plug-in"):
        plugin_search_space("pio_model", cfg.plugins)
    assert cfg.methods == ("pio_model", "zero", "meanforce", "raiser", "nonfinite", "sleeper")
    assert cfg.tuning_spec("sleeper") == {
        "space": {"gain": {"low": 0.1, "high": 10.0, "scale": "log", "integer": False}},
        "fixed": {"mode": "sleep", "w_above": 40.0},
    }
    assert cfg.tuning_spec("zero") == {"space": {}, "fixed": {}}
    fixed_gain = load_config(
        _campaign(
            tmp_path,
            CONFIG.replace(
                'options = { mode = "sleep", w_above = 40.0 }',
                'options = { mode = "sleep", w_above = 40.0, gain = 2.0 }',
            ),
        )
    )
    assert fixed_gain.tuning_spec("sleeper") == {  # an option fixes a knob: not searched
        "space": {},
        "fixed": {"mode": "sleep", "w_above": 40.0, "gain": 2.0},
    }


LEVEL = '''
class Level:
    """A constant force estimate: the knob ``level`` [N] itself."""
    search_space = {"level": {"low": -2000.0, "high": 2000.0, "scale": "linear", "integer": False}}
    def __init__(self, Ts, params, level=0.0):
        self.level = level
    def update(self, U, i, w):
        return self.level
'''


def test_the_tuner_searches_a_plugins_space_with_the_campaigns_budget(tmp_path):
    """A constant estimate scored by RMSE on the held-out run is best at the mean measured
    force of its scored samples: the tuner must find it inside the declared range, with the
    same number of evaluations as the campaign gives every method."""
    import json

    (tmp_path / "plugins").mkdir()
    (tmp_path / "plugins" / "level.py").write_text(textwrap.dedent(LEVEL))
    text = (
        BASE.replace("budget = 1", "budget = 24")
        .replace('manoeuvres = ["pl_dyno", "pl_turn"]', 'manoeuvres = ["pl_dyno"]')
        .replace('cases = ["clean", "noise"]', 'cases = ["clean"]')
        + '[estimators.level]\nclass = "level:Level"\npath = "../plugins"\n'
    )
    cfg = load_config(_campaign(tmp_path, text))
    run_dir = run_campaign(cfg, reports_dir=tmp_path / "reports", jobs=1, progress=False)
    tuning = json.loads((run_dir / "cells" / "pl_ident__clean" / "tuning.json").read_text())
    rec = tuning["level"]
    assert rec["evaluations"] == 24 and len(rec["trials"]) == 24
    tr = pd.read_parquet(run_dir / "cells" / "pl_ident__clean" / "traces.parquet")
    held = tr["segment"].to_numpy() == tr["segment"].max()
    scored = tr["scored"].to_numpy(dtype=bool) & held
    optimum = float(tr["fx_meas_FL"].to_numpy()[scored].mean())
    assert -2000.0 < optimum < 2000.0
    assert abs(rec["chosen"]["level"] - optimum) < 0.03 * 4000.0, (rec["chosen"], optimum)
    assert rec["at_edge"] == {"level": False}


def test_an_installed_package_is_found_by_its_entry_point(tmp_path, monkeypatch):
    site = tmp_path / "site"
    (site / "userobs_pkg").mkdir(parents=True)
    (site / "userobs_pkg" / "__init__.py").write_text(textwrap.dedent(PACKAGE))
    info = site / "userobs_pkg-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: userobs-pkg\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text("[fxbench.estimators]\nzero_ep = userobs_pkg:Zero\n")
    monkeypatch.syspath_prepend(str(site))
    path = _campaign(tmp_path, BASE + '[estimators.ep]\nentry_point = "zero_ep"\n')
    cfg = load_config(path)
    spec = cfg.plugins["ep"]
    assert spec.target == "userobs_pkg:Zero" and spec.entry_point == "zero_ep"
    assert "class" not in spec.resolved() and spec.resolved()["entry_point"] == "zero_ep"
    with plugin_context(cfg.plugins, None):
        est = build_plugin("ep", 1e-3, EDWMParams(), {})
        assert est.update(10.0, 1.0, 2.0) == 0.0 and est.eigenvalues() is None


def _docs_example() -> tuple[str, str]:
    """The Python module and the TOML table of docs/runs.md's worked example."""
    text = (Path(__file__).resolve().parents[1] / "docs" / "runs.md").read_text(encoding="utf-8")
    section = text.split("### Worked example: the wheel's torque balance")[1].split("\n## ")[0]
    code = section.split("```python\n")[1].split("```")[0]
    table = section.split("```toml\n")[1].split("```")[0]
    return code, table


def test_the_worked_example_of_docs_runs_md_runs(tmp_path):
    from scipy.signal import lfilter

    from testbench.campaign.methods import nominal_params
    from testbench.campaign.runner import _resolve_fmus

    code, table = _docs_example()
    path = _campaign(tmp_path, BASE)
    (path.parent / "plugins").mkdir()
    (path.parent / "plugins" / "wheel_inverse.py").write_text(code)
    path.write_text(path.read_text() + table)
    cfg = load_config(path)
    assert cfg.tuning_spec("wheel_inverse") == {"space": {}, "fixed": {"cutoff_hz": 20.0}}
    run_dir = run_campaign(cfg, reports_dir=tmp_path / "reports", jobs=1, progress=False)
    tr = pd.read_parquet(run_dir / "cells" / "pl_turn__clean" / "traces.parquet")
    scen = cfg.scenario("pl_turn")
    p = nominal_params(_resolve_fmus(cfg)[scen.plant]["path"], scen.plant_parameters)
    Ts = scen.dt
    alpha = 1.0 - np.exp(-2.0 * np.pi * 20.0 * Ts)
    for w in WHEELS:  # the same estimator, vectorised: difference quotient, then the low-pass
        i, om = tr[f"i_{w}"].to_numpy(), tr[f"w_{w}"].to_numpy()
        dw = np.r_[0.0, np.diff(om)] / Ts
        raw = (p.Kt * i - p.b * om - p.J * dw) / p.r
        want = lfilter([alpha], [1.0, alpha - 1.0], raw)
        np.testing.assert_allclose(tr[f"fx_wheel_inverse_{w}"].to_numpy(), want, rtol=1e-9, atol=1e-6)
    m = _metrics(run_dir)
    assert np.isfinite(m[(m.method == "wheel_inverse")].value).all()


def test_fxbench_run_refuses_a_bad_plugin_table_before_the_first_cell(tmp_path, capsys):
    from testbench.cli import main as fxbench

    _package(tmp_path)
    path = _campaign(tmp_path, BASE + '[estimators.a]\nclass = "userobs:Zer"\npath = "../plugins"\n')
    code = fxbench(["run", str(path), "--reports-dir", str(tmp_path / "reports"), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and "[estimators.a]" in err and "has no attribute 'Zer'" in err
    assert not (tmp_path / "reports").exists() or not any((tmp_path / "reports").iterdir())


def test_a_plugins_eigenvalues_are_taken_when_it_gives_two(tmp_path):
    (tmp_path / "plugins").mkdir()
    (tmp_path / "plugins" / "eig.py").write_text(
        textwrap.dedent("""
        class Two:
            def __init__(self, Ts, params, n=2): self.n = n
            def update(self, U, i, w): return 0.0
            def eigenvalues(self): return [0.9, 0.5][: self.n]
        class Broken(Two):
            def eigenvalues(self): raise RuntimeError("no model")
    """)
    )
    path = _campaign(
        tmp_path,
        BASE
        + textwrap.dedent("""
        [estimators.two]
        class = "eig:Two"
        path = "../plugins"
        [estimators.one]
        class = "eig:Two"
        path = "../plugins"
        options = { n = 1 }
        [estimators.broken]
        class = "eig:Broken"
        path = "../plugins"
    """),
    )
    cfg = load_config(path)
    with plugin_context(cfg.plugins, None):
        np.testing.assert_array_equal(build_plugin("two", 1e-3, EDWMParams(), {}).eigenvalues(), [0.9, 0.5])
        assert build_plugin("one", 1e-3, EDWMParams(), {"n": 1}).eigenvalues() is None
        assert build_plugin("broken", 1e-3, EDWMParams(), {}).eigenvalues() is None
    run_dir = run_campaign(cfg, reports_dir=tmp_path / "reports", jobs=1, progress=False)
    tracks = pd.read_parquet(run_dir / "identification.parquet")
    two = tracks[tracks.method == "two"]
    assert len(two) and np.allclose(np.sort(two.eig_re.unique()), [0.5, 0.9])
    assert not {"one", "broken"} & set(tracks.method)
