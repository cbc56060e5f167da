"""Tracking cells in a campaign: scenario files, metrics.csv rows computed independently from
identification.parquet, paired verdicts, resume and the report (docs/runs.md, "Tracking runs")."""

from __future__ import annotations

import json
import math
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import tiny_scenarios
from campaign_toml import write_campaign_folder

from testbench.campaign import ConfigError, load_config, run_campaign
from testbench.scenarios import ScenarioError, load_scenario, parse_scenario
from testbench.sim.tracking_metrics import BAND

TRACK = """
    [scenario]
    name = "{name}"
    kind = "tracking"
    plant = "ChassisDynamometer"
    dt = 0.001
    score_from = 0.4
    seed = 44
    eig_every = 10
    [tracking]
    eigenvalue = "mechanical"
    step_time = 1.0
    stationary = [0.6, 1.0]
    [driver]
    u_max = 300.0
    throttle_rate = 2.0
    excitation = 0.03
    excitation_period = 0.001
    load_excitation = 100.0
    [[segments]]
    throttle = 0.2
    duration = 1.6
    [plant_parameters]
    Jroller = 10.0
    stepTime = 1.0
    wheelBStep = 5.0
    wheelJStep = 2.0
    [disturbance_reference]
    U = 60.0
    i = 40.0
    w = 60.0
    Fx = 100.0
"""

CONFIG = """
    [campaign]
    name = "tinytrack"
    identification = "tiny_ident"
    manoeuvres = ["tiny_dyno"]
    tracking = ["tiny_track"]
    cases = ["clean"]
    methods = ["csir", "rls", "pio_model"]
    seed = 5
    repeats = 2
    variants = ["nominal"]
    compare = [["csir", "rls"]]
    traces = "all"   # the tests read every repeat's traces
    scenario_dirs = ["scenarios"]
    [tuning]
    budget = 2
    [tuning.space.csir]
    window = { low = 200, high = 400, integer = true }
    [tuning.fixed.csir]
    block_rows = 2
    update_every = 10
    [tuning.space.rls]
    memory_time = { low = 0.2, high = 1.0, scale = "log" }
    [tuning.fixed.rls]
    update_every = 10
    prefilter = 10.0
    electrical_row = "compensated"
    online = false
    [tuning.space.pio_model]
    pole_bandwidth = { low = 60.0, high = 120.0, scale = "log" }
"""


def _write(folder: Path) -> Path:
    scenarios = {
        "tiny_ident": tiny_scenarios.identification("tiny_ident"),
        "tiny_dyno": tiny_scenarios.dynamometer("tiny_dyno", ((0.18, 0.5),)),
        "tiny_track": TRACK.format(name="tiny_track"),
    }
    return write_campaign_folder(folder, scenarios, "tinytrack.toml", CONFIG)


@pytest.fixture(scope="module")
def track_run(tmp_path_factory):
    base = tmp_path_factory.mktemp("track")
    cfg = load_config(_write(base))
    return cfg, run_campaign(cfg, reports_dir=base / "reports", jobs=1, progress=False)


def test_tracking_cells_write_metrics_equal_to_an_independent_computation(track_run):
    cfg, run_dir = track_run
    m = pd.read_csv(run_dir / "metrics.csv")
    tracks = pd.read_parquet(run_dir / "identification.parquet")
    for r in range(2):
        cell = f"tiny_track__clean__r{r}"
        st = json.loads((run_dir / "cells" / cell / "status.json").read_text())
        assert st["state"] == "done" and st["kind"] == "tracking", st
        assert 200 <= st["hyperparameters"]["csir"]["chosen"]["window"] <= 400  # in its space
        tr = tracks[tracks["cell_id"] == cell]
        assert set(tr["method"]) == {"csir", "rls", "pio_model"}
        for meth in ("csir", "rls", "pio_model"):
            g = tr[tr["method"] == meth].sort_values(["t", "k"])
            t = g["t"].to_numpy()[::2]
            est = (g["eig_re"] + 1j * g["eig_im"]).to_numpy().reshape(-1, 2)
            true = (g["true_re"] + 1j * g["true_im"]).to_numpy().reshape(-1, 2)
            scored = g["scored"].to_numpy().reshape(-1, 2).all(axis=1)
            # eig_err: mean paired distance over the scored times
            want_err = float(np.mean(np.abs(est[scored] - true[scored])))
            # the mechanical eigenvalue: the one whose truth is the larger
            col = np.where(true[:, 0].real >= true[:, 1].real, 0, 1)
            e, tv = est[np.arange(len(t)), col], true[np.arange(len(t)), col]
            after = t >= 1.0
            step = abs(tv[after][0] - tv[~after][-1])
            inside = np.abs(e[after] - tv[after]) <= BAND * step
            if not inside[-1]:  # not settled: censored at the post-step stretch
                want_delay, want_censored = t[after][-1] - 1.0, 1.0
            else:
                want_censored = 0.0
                k = len(inside)
                while k > 0 and inside[k - 1]:
                    k -= 1
                want_delay = t[after][k] - 1.0
            sel = (t >= 0.6) & (t <= 1.0)
            d = e[sel] - tv[sel]
            want_spread = float(np.sqrt(np.mean(np.abs(d - d.mean()) ** 2)))
            got = m[(m.manoeuvre == "tiny_track") & (m.repeat == r) & (m.method == meth) & (m.wheel == "FL")].set_index(
                "metric"
            )["value"]
            assert got["eig_err"] == pytest.approx(want_err, rel=1e-9)
            assert got["track_spread"] == pytest.approx(want_spread, rel=1e-9, abs=1e-15)
            assert got["track_delay"] == pytest.approx(want_delay, abs=1e-9)
            assert got["track_delay_censored"] == want_censored
        # the truth moved at the step: the inertia doubled, the mechanical eigenvalue rose
        pio = tr[(tr["method"] == "pio_model")]
        before = pio[(pio["t"] < 1.0)]["true_re"].max()
        assert pio[(pio["t"] > 1.0)]["true_re"].max() > before + 5e-4
    # the frozen model does not move: it never settles on the new eigenvalue (censored)
    frozen = m[(m.manoeuvre == "tiny_track") & (m.method == "pio_model")].set_index(["repeat", "wheel", "metric"])
    assert (frozen.xs("track_delay_censored", level="metric")["value"] == 1.0).all()
    assert (frozen.xs("track_delay", level="metric")["value"] > 0.5).all()  # the stretch, about 0.6 s
    units = m[m.metric.isin(["track_delay", "track_spread", "track_delay_censored"])].groupby("metric")["unit"].first()
    assert units.to_dict() == {"track_delay": "s", "track_spread": "-", "track_delay_censored": "-"}


def test_tracking_run_resumes_and_reports(track_run):
    from testbench.report import finish_run

    cfg, run_dir = track_run
    before = pd.read_csv(run_dir / "metrics.csv")
    again = run_campaign(
        load_config(run_dir / "config.toml"), reports_dir=run_dir.parent, jobs=1, resume=run_dir, progress=False
    )
    assert again == run_dir
    pd.testing.assert_frame_equal(pd.read_csv(run_dir / "metrics.csv"), before)
    out = finish_run(run_dir)
    assert out.index_html.is_file()
    paired = pd.read_csv(run_dir / "paired.csv")
    rows = paired[(paired.manoeuvre == "tiny_track") & (paired.method == "csir") & (paired.reference == "rls")]
    assert {"eig_err", "track_spread"} <= set(rows["metric"])


def test_tracking_table_errors_name_the_key(tmp_path):
    p = tmp_path / "bad.toml"
    text = textwrap.dedent(TRACK.format(name="bad"))
    for old, new, match in [
        ('eigenvalue = "mechanical"', 'eigenvalue = "slow"', r"\[tracking\]\.eigenvalue: expected one of"),
        ("step_time = 1.0", "step_time = -1.0", r"\[tracking\]\.step_time: expected a number > 0 s"),
        ("stationary = [0.6, 1.0]", "stationary = [1.0, 0.6]", r"\[tracking\]\.stationary: expected \[t0, t1\]"),
        ("step_time = 1.0", "step = 1.0", r"\[tracking\]: unknown key 'step'"),
        (
            'kind = "tracking"',
            'kind = "validation"',
            r'\[tracking\]: a table of tracking scenarios only \(kind = "tracking"\)',
        ),
        ("[tracking]", "[tracking_]", r"unknown table \[tracking_\]"),
    ]:
        assert old in text
        p.write_text(text.replace(old, new))
        with pytest.raises(ScenarioError, match=match):
            parse_scenario(p)


def test_builtin_tracking_scenarios_and_default_campaign():
    for name, eig in (("track_heat", "electrical"), ("track_step", "mechanical"), ("track_periodic", "mechanical")):
        s = load_scenario(name)
        assert s.kind == "tracking" and s.tracking["eigenvalue"] == eig
        assert s.driver.excitation > 0 and s.driver.load_excitation > 0  # identification excitation
    cfg = load_config(None)
    assert [s.name for s in cfg.tracking] == ["track_heat", "track_step", "track_periodic"]
    # a user campaign laid over the default does not inherit them (nor the extra pairs)
    assert load_config(None, quick=True).tracking  # --quick keeps them, shortened


def test_campaign_tracking_key_is_checked(tmp_path):
    cfg = _write(tmp_path)
    cfg.write_text(cfg.read_text().replace('tracking = ["tiny_track"]', 'tracking = ["tiny_dyno"]'))
    with pytest.raises(
        ConfigError,
        match=r"\[campaign\]\.tracking: scenario 'tiny_dyno' is of kind 'validation' on the "
        r"ChassisDynamometer; expected a tracking scenario \(kind = \"tracking\"\)",
    ):
        load_config(cfg)
    cfg.write_text(cfg.read_text().replace('tracking = ["tiny_dyno"]', "tracking = []"))
    assert load_config(cfg).tracking == ()
    cfg.write_text(cfg.read_text().replace("tracking = []\n", ""))
    assert load_config(cfg).tracking == ()  # not inherited from the default campaign


def test_memory_sweep_points_equal_a_fit_of_their_own(track_run):
    """A point of the memory-knob sweep (status.json memory_sweep) equals the identifier run
    anew on the cell's traces with that knob value, its metrics from the definitions."""
    from testbench.campaign.tracking import MEMORY_SWEEP

    cfg, run_dir = track_run
    cell = "tiny_track__clean__r1"
    st = json.loads((run_dir / "cells" / cell / "status.json").read_text())
    sweep = st["memory_sweep"]
    # the memory sweep, and the prefilter lever of rls (its points low-pass the data and split
    # the rows; the lever fits both rows on the raw data)
    assert {(r["method"], r["knob"], r["value"]) for r in sweep} == {
        (m, MEMORY_SWEEP[m][0], v) for m in ("csir", "rls") for v in MEMORY_SWEEP[m][1]
    } | {("rls", "prefilter", None)}
    assert all(r["error"] is None and r["eig_err"] > 0 for r in sweep)
    chosen_beta = st["hyperparameters"]["rls"]["chosen"]["beta"]
    tr = pd.read_parquet(run_dir / "cells" / cell / "traces.parquet")
    for rec, kw in (
        (
            next(r for r in sweep if r["method"] == "rls" and r["value"] == 0.995),
            {"beta": 0.995, "prefilter": 10.0, "electrical_row": "compensated"},
        ),
        (next(r for r in sweep if r["knob"] == "prefilter"), {"beta": chosen_beta}),
    ):
        _check_point(rec, kw, tr, cfg)


def _check_point(rec, kw, tr, cfg):
    from estimators.edwm import EDWMParams
    from estimators.pipeline import identify
    from testbench.campaign.tracking import true_eigenvalues
    from testbench.sim.tracking_metrics import track_delay_censored, track_spread, tracked_eigenvalue

    F = tr["fx_meas_FL"].to_numpy()
    ident = identify(
        "rls", tr["U_FL"].to_numpy(), F, tr["i_FL"].to_numpy(), tr["w_FL"].to_numpy(), 1e-3, update_every=10, **kw
    )
    idx = np.arange(9, len(tr), 10)
    t = tr["t"].to_numpy()[idx]
    scen = cfg.tracking[0]
    # the plant's own EDWM parameters: the FMU's start values (the tiny scenario changes none)
    true = true_eigenvalues(EDWMParams(), 1e-3, t, tr["R_FL"].to_numpy()[idx], scen.plant_parameters)
    est = ident.eigenvalue_track[idx]
    sw = np.abs(est[:, 1] - true[:, 0]) + np.abs(est[:, 0] - true[:, 1]) < np.abs(est[:, 0] - true[:, 0]) + np.abs(
        est[:, 1] - true[:, 1]
    )
    est = np.where(sw[:, None], est[:, ::-1], est)
    e, tv = tracked_eigenvalue(est, true, "mechanical")
    assert rec["track_spread"] == pytest.approx(track_spread(t, e, tv, 0.6, 1.0), rel=1e-9)
    d, censored = track_delay_censored(t, e, tv, 1.0)
    assert rec["track_delay"] == pytest.approx(d, abs=1e-9) and rec["track_delay_censored"] is censored


def test_report_tracking_block_shows_the_statistics_and_the_claim(track_run):
    """The tracking block: the table's values are statistics.csv's, the CFF-SIR / C-SIR
    verdict sentence follows the paired table, the trade-off table and figure are there."""
    import re

    from testbench.report import finish_run
    from testbench.report.figures import fmt_value

    cfg, run_dir = track_run
    html = finish_run(run_dir).index_html.read_text(encoding="utf-8")
    sec = html[html.index('<section id="tracking">') :]
    sec = sec[: sec.index("</section>")]
    st = pd.read_csv(run_dir / "statistics.csv")
    row = st[
        (st.manoeuvre == "tiny_track")
        & (st.case == "clean")
        & (st.method == "rls")
        & (st.wheel == "mean")
        & (st.metric == "eig_err")
    ].iloc[0]
    assert fmt_value(float(row["mean"])) in sec
    assert "<h4>Memory-knob sweep and the prefilter lever, without noise or interference</h4>" in sec
    # the trade-off figure has a point only where the delay settles in every repeat (a
    # censored delay is a lower bound, not a point of the frontier)
    sweep = [
        r
        for c in (0, 1)
        for r in json.loads((run_dir / "cells" / f"tiny_track__clean__r{c}" / "status.json").read_text())[
            "memory_sweep"
        ]
    ]
    points: dict[tuple, list] = {}
    for r in sweep:
        if r["knob"] != "prefilter":
            points.setdefault((r["method"], r["value"]), []).append(r)
    settled = any(all(r["track_delay_censored"] is False and r["track_spread"] for r in rs) for rs in points.values())
    assert ('id="sweep-tiny-track-clean"' in sec) == settled
    assert re.search(r'<figure class="wfig single" id="track-tiny-track--clean--r0">', sec)
    # no CFF-SIR in this campaign: the claim has no comparison to count
    assert "No CFF-SIR / C-SIR comparison on the tracking runs." in sec


def test_a_failing_tracking_criterion_fails_the_run(track_run, tmp_path):
    """[[criteria]] judge the tracking metrics of the tracking cells: the configuration with
    them loads, a bound below the measured track_spread fails (exit 1) and one above passes, each
    judging the mean over the repeats of metrics.csv."""
    import shutil

    import tomli_w

    from testbench.cli import main as cli_main
    from testbench.cli.run import load_campaign
    from testbench.tomlfile import read_toml

    _, run_dir = track_run
    m = pd.read_csv(run_dir / "metrics.csv")
    rows = m[(m.manoeuvre == "tiny_track") & (m.method == "csir") & (m.wheel == "mean")]
    spread = float(rows[rows.metric == "track_spread"]["value"].mean())
    delay = rows[rows.metric == "track_delay"]["value"]
    assert len(rows[rows.metric == "track_spread"]) == 2 and spread > 0
    criteria = [
        {"metric": "track_spread", "method": "csir", "manoeuvre": "tiny_track", "max": 2.0 * spread},
        {"metric": "track_spread", "method": "csir", "manoeuvre": "tiny_track", "max": 0.5 * spread},
    ]
    # a generous max on the delay: passes when csir settled in every repeat, fails on a
    # censored repeat (its value is then only a lower bound)
    censored = rows[rows.metric == "track_delay_censored"]["value"]
    assert len(delay) == 2 and delay.notna().all() and len(censored) == 2
    criteria.append({"metric": "track_delay", "method": "csir", "manoeuvre": "tiny_track", "max": 1e9})
    run = tmp_path / "run"
    shutil.copytree(run_dir, run)
    config = read_toml(run / "config.toml", ValueError)
    config["criteria"] = criteria
    (run / "config.toml").write_text(tomli_w.dumps(config))
    assert load_campaign(run / "config.toml").tracking  # names of tracking scenarios pass the preflight

    assert cli_main(["report", str(run)]) == 1
    doc = json.loads((run / "criteria.json").read_text())
    got = [(c["criterion"], c["manoeuvre"], c["metric"], c["status"]) for c in doc["checks"]]
    want = [(0, "tiny_track", "track_spread", "passed"), (1, "tiny_track", "track_spread", "failed")]
    want += [(2, "tiny_track", "track_delay", "failed" if (censored > 0.5).any() else "passed")]
    assert got == want
    assert math.isclose(doc["checks"][1]["value"], spread, rel_tol=1e-12)
