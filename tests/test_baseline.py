"""``fxbench compare`` on synthetic run directories (tests/report_fixtures.py): identical runs
are unchanged everywhere, a degraded method is worse in exactly its cell (with its interval when
there are repeats), different configurations, plants or seeds are refused naming the difference,
missing cells and methods are named, the page, the CSV and the JUnit agree."""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
from html_structure import parse
from report_fixtures import MARKUP, FixtureSpec, write_run

from testbench.cli import main as fxbench
from testbench.compare import NotComparableError, compare_runs, config_differences, finish_comparison
from testbench.compare.comparison import CHANGE_COLUMNS
from testbench.rundir import load_run

DEGRADED = ("jturn", "noise")


def run_pair(tmp_path: Path, base: FixtureSpec | None = None, **run: Any) -> tuple[Path, Path]:
    """A baseline (``base``; default the fixture named "base") and a run: the fixture named "run"
    with the fields ``run`` (a ``name`` among them replaces it), written under ``tmp_path``."""
    spec = FixtureSpec(**{"name": "run", **run})
    return (write_run(tmp_path / "b", base or FixtureSpec(name="base")), write_run(tmp_path / "r", spec))


def edit_config(run: Path, old: str, new: str) -> None:
    p = run / "config.toml"
    text = p.read_text(encoding="utf-8")
    assert old in text
    p.write_text(text.replace(old, new), encoding="utf-8")


def test_identical_runs_are_unchanged_everywhere(tmp_path, capsys):
    base, run = run_pair(tmp_path)
    assert fxbench(["compare", str(base), str(run)]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert out[-1] == str(run / "compare" / "index.html")
    table = pd.read_csv(run / "compare" / "compare.csv")
    assert list(table.columns) == list(CHANGE_COLUMNS)
    assert len(table) > 100 and set(table.verdict) == {"unchanged"}
    assert (table.change == 0).all() and set(table["mode"]) == {"tolerance"}
    suite = ET.parse(run / "compare" / "junit.xml").getroot().find("testsuite")
    assert suite.get("tests") == str(len(table)) and suite.get("failures") == "0"
    summary = json.loads((run / "compare" / "compare.json").read_text())
    assert summary["counts"] == {"worse": 0, "better": 0, "unchanged": len(table), "not comparable": 0}


def test_degraded_method_is_worse_in_exactly_its_cell_single_seed(tmp_path, capsys):
    base, run = run_pair(tmp_path, cell_errors={DEGRADED: {"cffsir": (3.0, 2.0)}})
    assert fxbench(["compare", str(base), str(run)]) == 1
    out = capsys.readouterr().out
    t = pd.read_csv(run / "compare" / "compare.csv")
    worse = t[t.verdict == "worse"]
    assert set(zip(worse.manoeuvre, worse.case, worse.method)) == {("jturn", "noise", "cffsir")}
    assert set(worse.metric) == {"mae", "mse", "rmse", "max_abs", "nrmse_pct"}
    assert set(t.verdict) == {"worse", "unchanged"}

    # the change is the planted one: mae of N(bias, 2) errors, bias 1 -> 3 (E|X| of a normal)
    def e_abs(mu, s):
        return s * math.sqrt(2 / math.pi) * math.exp(-(mu**2) / (2 * s**2)) + mu * math.erf(mu / (s * math.sqrt(2)))

    mae = worse[worse.metric == "mae"].iloc[0]
    assert mae.change == pytest.approx(e_abs(3, 2) / e_abs(1, 2) - 1, rel=0.03)
    assert math.isnan(mae.ci_low) and mae["mode"] == "tolerance"
    assert "worse: cffsir jturn/noise mae: baseline" in out
    suite = ET.parse(run / "compare" / "junit.xml").getroot().find("testsuite")
    fails = [c for c in suite.iter("testcase") if c.find("failure") is not None]
    assert len(fails) == 5 and all("[cffsir jturn/noise " in c.get("name") for c in fails)


def test_degraded_method_with_repeats_carries_its_interval(tmp_path):
    base, run = run_pair(
        tmp_path, FixtureSpec(name="base", repeats=4), repeats=4, cell_errors={DEGRADED: {"cffsir": (1.3, 2.0)}}
    )
    comp = compare_runs(load_run(base), load_run(run))
    assert comp.mode == "paired"
    worse = comp.worse
    assert {(c.manoeuvre, c.case, c.method) for c in worse} == {("jturn", "noise", "cffsir")}
    mae = next(c for c in worse if c.metric == "mae")
    assert (mae.n_baseline, mae.n_run) == (4, 4)
    assert 0 < mae.ci_low < mae.change < mae.ci_high
    assert all(
        c.verdict == "unchanged" and c.change == 0
        for c in comp.changes
        if c.method != "cffsir" or (c.manoeuvre, c.case) != DEGRADED
    )


def test_unpaired_runs_without_a_change_raise_no_false_alarm(tmp_path):
    # different seeds, 5 repeats each, nothing changed: the family-wise correction keeps the
    # whole comparison free of false verdicts (single 95 % intervals would flag ~2.5 % of them)
    base, run = run_pair(tmp_path, FixtureSpec(name="base", repeats=5), repeats=5, seed=99, campaign_seed=3)
    comp = compare_runs(load_run(base), load_run(run))
    assert comp.mode == "unpaired" and any("different seeds" in n for n in comp.notes)
    assert comp.count("worse") == comp.count("better") == 0
    assert all(not math.isnan(c.ci_low) for c in comp.changes)


def test_different_configuration_is_refused_naming_the_key(tmp_path, capsys):
    base, run = run_pair(tmp_path)
    edit_config(run, "[campaign]\n", "[disturbance]\nlevel = 0.1\n\n[campaign]\n")
    assert fxbench(["compare", str(base), str(run)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "config.toml [disturbance].level: absent in the baseline, 0.1 in the run" in err
    assert "--ignore-config disturbance.level" in err
    assert not (run / "compare").exists()
    assert fxbench(["compare", str(base), str(run), "--ignore-config", "disturbance"]) == 0
    assert "ignored on request" in (run / "compare" / "index.html").read_text()


def test_presentation_and_selection_keys_do_not_refuse(tmp_path):
    base, run = run_pair(
        tmp_path,
        errors={"cffsir": (1.0, 2.0), "csir": (2.0, 4.0)},
        criteria_toml='[[criteria]]\nmetric = "mae"\nmethod = "csir"\nmax = 1e9\n',
    )
    edit_config(run, "[campaign]\n", '[campaign]\ndescription = "another text"\n')
    assert config_differences(load_run(base).config, load_run(run).config) == []
    comp = compare_runs(load_run(base), load_run(run))
    nc = [c for c in comp.changes if c.verdict == "not comparable"]
    assert nc and {c.method for c in nc} == {"pio_model"}
    assert all(c.note == "method pio_model is not in the run" for c in nc)
    assert any("[campaign].methods" in n for n in comp.notes)


def test_different_plant_fmu_is_refused(tmp_path, capsys):
    base, run = run_pair(tmp_path, plant_hash="77" * 32)
    assert fxbench(["compare", str(base), str(run)]) == 2
    err = capsys.readouterr().err
    assert (
        "plant ChassisDynamometer: FMU source hash 9a9a9a9a9a9a... in the baseline, 777777777777... in the run" in err
    )


def test_fmu_file_hash_decides_without_a_source_hash(tmp_path):
    base, run = run_pair(tmp_path)
    for r, fmu_hash in ((base, "ab"), (run, "cd")):
        meta = json.loads((r / "metadata.json").read_text())
        for rec in meta["fmus"].values():
            rec["modelica_sha256"] = None
            rec["fmu_sha256"] = fmu_hash * 32
        (r / "metadata.json").write_text(json.dumps(meta))
    with pytest.raises(
        NotComparableError, match="FMU file hash abababababab... in the baseline, cdcdcdcdcdcd... in the run"
    ):
        compare_runs(load_run(base), load_run(run))


def test_single_seed_runs_with_different_seeds_are_refused(tmp_path):
    base, run = run_pair(tmp_path, campaign_seed=7)
    with pytest.raises(NotComparableError) as exc:
        compare_runs(load_run(base), load_run(run))
    assert "seed campaign: 2025 in the baseline, 7 in the run" in exc.value.differences
    assert exc.value.config_keys == []


def test_failed_cell_and_diverged_value_in_the_run_are_worse(tmp_path):
    base, run = run_pair(tmp_path, failed=[("sine_steering", "noise")])
    m = pd.read_parquet(run / "metrics.parquet")
    hit = (m.manoeuvre == "jturn") & (m.case == "clean") & (m.method == "csir")
    m.loc[hit, "value"] = np.nan
    m.to_parquet(run / "metrics.parquet", index=False)
    comp = compare_runs(load_run(base), load_run(run))
    worse = {(c.manoeuvre, c.case, c.method) for c in comp.worse}
    assert worse == {("jturn", "clean", "csir")} | {
        ("sine_steering", "noise", meth) for meth in ("cffsir", "csir", "pio_model")
    }
    failed = next(c for c in comp.worse if c.manoeuvre == "sine_steering")
    assert failed.note.startswith("failed in the run: cell sine_steering__noise failed: FMU error")
    diverged = next(c for c in comp.worse if c.manoeuvre == "jturn")
    assert "not finite in the run" in diverged.note


def test_cell_only_in_one_run_is_not_comparable(tmp_path):
    base, run = run_pair(tmp_path, validation=("jturn", "sine_steering"))
    comp = compare_runs(load_run(base), load_run(run))
    nc = [c for c in comp.changes if c.verdict == "not comparable"]
    assert {c.manoeuvre for c in nc} == {"dyno_validation"}
    assert all(c.note == "no value in the run's metrics table" for c in nc)
    assert comp.count("worse") == 0


def test_bad_tolerance_and_missing_run_are_user_errors(tmp_path, capsys):
    base = write_run(tmp_path, FixtureSpec(name="base"))
    with pytest.raises(SystemExit) as exc:
        fxbench(["compare", str(base), str(base), "--tolerance", "-1"])
    assert exc.value.code == 2
    assert fxbench(["compare", str(base), str(tmp_path / "nope")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert fxbench(["compare", str(base), str(base), "--tolerance", "5%", "--metrics", "mae,rmse"]) == 0
    t = pd.read_csv(base / "compare" / "compare.csv")
    assert set(t.metric) == {"mae", "rmse"} and set(t.tolerance) == {0.05}


def test_tolerance_decides_single_seed_changes(tmp_path):
    base, run = run_pair(tmp_path, cell_errors={DEGRADED: {"cffsir": (1.1, 2.0)}})
    comp = compare_runs(load_run(base), load_run(run), tolerance=0.0, metrics=["mae"])
    mae = next(c for c in comp.changes if (c.manoeuvre, c.case, c.method) == ("jturn", "noise", "cffsir"))
    assert mae.verdict == "worse" and 0 < mae.change < 0.05
    loose = compare_runs(load_run(base), load_run(run), tolerance=0.05, metrics=["mae"])
    assert loose.count("worse") == 0


def test_comparison_page(tmp_path):
    base, run = run_pair(
        tmp_path,
        cell_errors={DEGRADED: {"cffsir": (3.0, 2.0)}, ("jturn", "clean"): {"csir": (0.5, 1.0)}},
        errors={"cffsir": (1.0, 2.0), "csir": (2.0, 4.0), "pio_model": (0.5, 6.0), MARKUP: (1.0, 1.0)},
    )
    out = finish_comparison(base, run)
    text = out.index_html.read_text(encoding="utf-8")
    s = parse(text)
    assert s.errors == [] and s.stack == [] and len(s.ids) == len(set(s.ids))
    assert "default-src 'none'" in text and MARKUP not in text
    for tag, key, value in s.attrs:
        assert not (key in ("src", "href") and not value.startswith("#")), (tag, key, value)
    # regressions first, then improvements; each table row equals compare.csv
    assert text.index('id="regressions"') < text.index('id="improvements"') < text.index('id="not-comparable"')
    csv = pd.read_csv(out.csv)
    reg = s.tables["regressions-table"][1:]
    assert [r[1] for r in reg] == ["CFF-SIR"] * 5
    worse = csv[csv.verdict == "worse"].sort_values("change", ascending=False)
    assert [r[5] for r in reg] == list(worse.metric)
    assert [r[9] for r in reg] == [f"{100 * c:+.2f} %" for c in worse.change]
    imp = s.tables["improvements-table"][1:]
    assert {r[1] for r in imp} == {"C-SIR"} and {r[2] for r in imp} == {"jturn"}
    nc = s.tables["not-comparable-table"][1:]
    assert {r[1] for r in nc} == {MARKUP}
    # one overlay per regressed or improved cell and wheel (jturn: 4 wheels), on demand
    assert s.count["details"] >= 2 + 1 and s.count["svg"] == 8
    assert text.count("(baseline)</text>") == 8
    # deterministic
    assert finish_comparison(base, run).index_html.read_text(encoding="utf-8") == text


def test_run_with_baseline_end_to_end(tmp_path, capsys):
    # the same commit and seed twice: unchanged everywhere (exit 0); degraded metrics of one
    # method in one cell of the second run: worse in exactly that cell (exit 1); a different
    # configuration: refused before any cell runs (exit 2)
    from tiny_campaign import write_tiny_campaign

    cfg = write_tiny_campaign(tmp_path)
    reports = tmp_path / "reports"
    run = ["run", str(cfg), "--jobs", "1", "--no-progress", "--reports-dir", str(reports)]
    assert fxbench(run) == 0
    baseline = Path(capsys.readouterr().out.strip().splitlines()[-1]).parent
    assert fxbench([*run, "--baseline", str(baseline)]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    second = Path(out[-1]).parents[1]
    assert out[-1] == str(second / "compare" / "index.html") and second != baseline
    t = pd.read_csv(second / "compare" / "compare.csv")
    assert len(t) > 20 and set(t.verdict) == {"unchanged"} and (t.change == 0).all()

    m = pd.read_parquet(second / "metrics.parquet")
    cell = (m.manoeuvre == "tiny_turn") & (m.case == "noise") & (m.method == "csir")
    m.loc[cell, "value"] *= 1.2
    m.to_parquet(second / "metrics.parquet", index=False)
    assert fxbench(["compare", str(baseline), str(second)]) == 1
    t = pd.read_csv(second / "compare" / "compare.csv")
    worse = t[t.verdict == "worse"]
    assert set(zip(worse.manoeuvre, worse.case, worse.method)) == {("tiny_turn", "noise", "csir")}
    assert np.allclose(worse.change, 0.2)

    before = sorted(reports.iterdir())
    cfg.write_text(cfg.read_text() + "\n[disturbance]\nlevel = 0.02\n")
    capsys.readouterr()
    assert fxbench([*run, "--baseline", str(baseline)]) == 2
    err = capsys.readouterr().err
    assert (
        "not comparable: config.toml [disturbance].level: 0.05 in the baseline, 0.02 in the run" in err
        and len(err.strip().splitlines()) == 1
    )
    assert sorted(reports.iterdir()) == before  # refused before the first cell


def test_single_repeat_run_against_a_baseline_with_repeats_compares_repeat_zero(tmp_path):
    # the same seeds: repeat 0 of both saw the same samples, so it is compared with repeat 0
    # (not with the baseline's mean over its repeats), with the tolerance alone
    base, run = run_pair(tmp_path, FixtureSpec(name="base", repeats=3))
    comp = compare_runs(load_run(base), load_run(run))
    assert comp.mode == "tolerance"
    assert all(c.verdict == "unchanged" and c.change == 0 and (c.n_baseline, c.n_run) == (1, 1) for c in comp.changes)
    assert all("repeat(s) 1, 2 on one side only" in c.note for c in comp.changes)


def test_machine_specific_paths_are_not_configuration():
    base = {
        "campaign": {"scenario_dirs": ["/home/a/scen"], "seed": 1},
        "plants": {"Vehicle4WIDEV": {"fmu": "/home/a/v.fmu", "signals": "/home/a/s.toml"}},
        "estimator_fmus": {"mine": {"fmu": "/home/a/est.fmu", "step": 0.001}},
    }
    run = {
        "campaign": {"scenario_dirs": ["/ci/scen"], "seed": 1},
        "plants": {"Vehicle4WIDEV": {"fmu": "/ci/v.fmu", "signals": "/ci/s.toml"}},
        "estimator_fmus": {"mine": {"fmu": "/ci/est.fmu", "step": 0.002}},
    }
    assert config_differences(base, run) == [
        ("estimator_fmus.mine.step", "config.toml [estimator_fmus.mine].step: 0.001 in the baseline, 0.002 in the run")
    ]


def test_comparison_page_and_report_share_one_head(tmp_path):
    """Both pages come from the report's one page builder: the head written out here (the
    comparison page's own head before the fold, literally) is what both carry, the report with
    its wheel selector on ``<body>``, the comparison with its own style rules appended."""
    from testbench import __version__
    from testbench.compare.page import _PAGE_CSS
    from testbench.report import finish_run
    from testbench.report.page import CSP, CSS

    base, run = run_pair(tmp_path, name="run<b>&\"x'")
    page = finish_comparison(base, run).index_html.read_text(encoding="utf-8")
    report = finish_run(run).index_html.read_text(encoding="utf-8")
    name = "run&lt;b&gt;&amp;&quot;x&#x27;"  # the run's name, escaped
    meta = (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f'<meta http-equiv="Content-Security-Policy" content="{CSP}">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f'<meta name="generator" content="fxbench {__version__}">'
    )
    head = (
        f"{meta}<title>fxbench baseline comparison \u00b7 {name}</title>"
        f"<style>{CSS}{_PAGE_CSS}</style></head>\n<body>"
        "<header><h1>MiL regression check against a baseline</h1>"
        f'<div class="sub">run {name} (commit 0123456789ab) against baseline base (commit 0123456789ab)</div>'
        '<div class="verdict-banner pass" id="verdict">'
    )
    assert page.startswith(head)
    assert "</main>\n<footer>Generated by fxbench " in page and page.endswith(".</footer></body></html>\n")
    assert report.startswith(meta + "<title>") and f"<style>{CSS}</style></head>\n<body data-wheel=" in report
    assert _PAGE_CSS not in report


def test_a_value_on_one_side_only_names_the_side_that_lacks_it(tmp_path):
    """Swapping baseline and run turns each one-sided value into its mirror: a cell failed in
    the run is worse, failed in the baseline only not comparable; the mean sits on its side."""
    full, part = run_pair(
        tmp_path,
        FixtureSpec(name="full", errors={"cffsir": (1.0, 2.0), "csir": (2.0, 4.0), "pio_model": (0.5, 6.0)}),
        name="part",
        errors={"cffsir": (1.0, 2.0), "csir": (2.0, 4.0)},
        failed=[("jturn", "noise")],
    )
    fwd, back = compare_runs(load_run(full), load_run(part)), compare_runs(load_run(part), load_run(full))
    for comp, missing_in in ((fwd, "run"), (back, "baseline")):
        one_sided = [c for c in comp.changes if c.mode == ""]
        assert one_sided and all(c.change != c.change and c.ci_low != c.ci_low for c in one_sided)
        failed = [c for c in one_sided if (c.manoeuvre, c.case) == ("jturn", "noise")]
        assert failed and all(
            c.note.startswith(f"failed in the {missing_in}: cell jturn__noise failed") for c in failed
        )
        assert {c.verdict for c in failed} == {"worse" if missing_in == "run" else "not comparable"}
        absent = [c for c in one_sided if c not in failed]
        assert absent and {c.method for c in absent} == {"pio_model"}
        assert all(c.note == f"method pio_model is not in the {missing_in}" for c in absent)
        assert all(c.verdict == "not comparable" for c in absent)
        for c in one_sided:
            n, mean = (c.n_baseline, c.baseline) if missing_in == "run" else (c.n_run, c.run)
            gone_n, gone_mean = (c.n_run, c.run) if missing_in == "run" else (c.n_baseline, c.baseline)
            assert n == 1 and math.isfinite(mean) and mean > 0 and gone_n == 0 and math.isnan(gone_mean)
