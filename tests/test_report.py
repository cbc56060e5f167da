"""The HTML report built from synthetic run directories (tests/report_fixtures.py): structure
checked with an HTML parser, every inline SVG parsed as XML, table cells against the planted
metrics and the published values, escaping of user data, determinism, the CLI's exit codes."""

from __future__ import annotations

import argparse
import json
import re
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from html_structure import parse
from report_fixtures import MARKUP, FixtureSpec, write_run

from testbench.cli import report as report_cli
from testbench.report import RunDirError, finish_run
from testbench.report.figures import fmt_value
from testbench.report.reference import PUBLISHED, published_table_for
from testbench.rundir import write_csv


@pytest.fixture(scope="module")
def fixture_run(tmp_path_factory):
    """A fixture run with one cell where C-SIR wins, one failed cell and criteria."""
    spec = FixtureSpec(
        cell_errors={("jturn", "noise"): {"cffsir": (3.0, 5.0)}},
        failed=[("sine_steering", "interference")],
        criteria_toml='[[criteria]]\nname = "CFF-SIR beats C-SIR <i>everywhere</i>"\n'
        'metric = "mae"\nmethod = "cffsir"\nbetter_than = "csir"\n',
    )
    run = write_run(tmp_path_factory.mktemp("report"), spec)
    outcome = finish_run(run)
    html_text = outcome.index_html.read_text(encoding="utf-8")
    return run, outcome, html_text, parse(html_text)


def metric(run: Path, man: str, case: str, method: str, name: str, wheel: str = "mean"):
    m = pd.read_csv(run / "metrics.csv")
    row = m[(m.manoeuvre == man) & (m.case == case) & (m.method == method) & (m.wheel == wheel) & (m.metric == name)]
    assert len(row) == 1
    return float(row.value.iloc[0])


def test_html_is_well_formed_and_self_contained(fixture_run):
    _, _, html_text, s = fixture_run
    assert html_text.startswith("<!DOCTYPE html>")
    assert s.errors == [] and s.stack == []
    assert len(s.ids) == len(set(s.ids)), "duplicate element ids"
    # nothing that could fetch: no external scripts, stylesheets, images, frames or urls
    for tag, key, value in s.attrs:
        # links within the page, or to the per-cell pages beside it (relative, in pages/)
        local = value.startswith("#") or re.fullmatch(r"pages/[A-Za-z0-9_.-]+\.html", value)
        assert not (key in ("src", "href") and not local), (tag, key, value)
        assert not key.startswith("on"), f"inline event handler {key} on <{tag}>"
    assert "http://" not in html_text.replace('xmlns="http://www.w3.org/2000/svg"', "")
    assert "url(http" not in html_text and "@import" not in html_text
    assert s.count.get("script", 0) == 0 and s.count.get("style") == 1  # no script at all
    assert "Content-Security-Policy" in html_text and "default-src 'none'" in html_text


def test_every_svg_is_well_formed_xml_with_paths(fixture_run):
    _, _, html_text, s = fixture_run
    chunks = html_text.split("<svg ")[1:]
    assert len(chunks) == s.count["svg"] > 0
    for chunk in chunks:
        svg = "<svg " + chunk.split("</svg>")[0] + "</svg>"
        root = ET.fromstring(svg)
        if "forest" in root.get("class", ""):  # the summary chart: a dot per method and cell
            assert len(root.findall(".//{http://www.w3.org/2000/svg}circle")) > 0
            continue
        paths = root.findall(".//{http://www.w3.org/2000/svg}path")
        assert paths, "a figure without any plotted line"
        assert all(len(p.get("d")) > 10 for p in paths)


def test_sections_in_reading_order(fixture_run):
    _, _, html_text, _ = fixture_run
    pos = [html_text.index(f'<section id="{sid}">') for sid in ("summary", "traces", "identification", "facts")]
    assert pos == sorted(pos)
    assert html_text.index('id="at-a-glance"') < html_text.index('id="summary-jturn"')


def test_summary_table_cells_match_metrics_and_published(fixture_run):
    run, _, _, s = fixture_run
    rows = s.tables["summary-jturn"]
    assert rows[0][:3] == ["working condition", "method", "this run (mean over wheels)"]
    assert "published reference values Wang et al. 2025, Algorithms 18(7):409, Table 1" in rows[0][3]
    assert rows[1] == [
        "mean error [N]",
        "MSE [N²]",
        "RMSE [N]",
        "NRMSE [%]",
        "mean error [unit not stated]",
        "MSE [unit not stated]",
    ]
    clean = rows[2:6]
    assert clean[0][:2] == ["without noise or interference", "CFF-SIR"]
    assert clean[0][2:6] == [
        fmt_value(metric(run, "jturn", "clean", "cffsir", k)) for k in ("mae", "mse", "rmse", "nrmse_pct")
    ]
    assert clean[0][6:] == ["0.9337", "0.4377"]
    assert clean[1][0] == "C-SIR" and clean[1][5:] == ["1.8566", "0.9604"]
    assert clean[2][0] == "model-based PIO" and clean[2][5:] == ["", ""]
    ratio = clean[3]
    assert ratio[0] == "CFF-SIR / C-SIR"
    ours = metric(run, "jturn", "clean", "cffsir", "mae") / metric(run, "jturn", "clean", "csir", "mae")
    assert ratio[1] == fmt_value(ours)
    assert ratio[5] == fmt_value(0.9337 / 1.8566) == "0.5029"


def test_single_seed_run_gives_no_verdict_from_one_number(fixture_run):
    # every cell ran once: a ratio is shown, but neither the glance nor the colours call a
    # winner from it
    run, _, html_text, s = fixture_run
    text = " ".join(" ".join(s.text).split())
    assert "No verdict on CFF-SIR against C-SIR" in text
    assert "every cell ran once, with one seed, and a single ratio cannot tell" in text
    assert "beats" not in text.replace("CFF-SIR beats C-SIR <i>everywhere</i>", "")
    noise_rows = s.tables["summary-jturn"][6:10]
    assert noise_rows[3][0] == "CFF-SIR / C-SIR"
    ours = metric(run, "jturn", "noise", "cffsir", "mae") / metric(run, "jturn", "noise", "csir", "mae")
    assert noise_rows[3][1] == fmt_value(ours) and ours > 1
    assert 'class="num ratio single"' in html_text
    assert 'class="num ratio bad"' not in html_text and "ratio good" not in html_text


def test_failed_cell_and_criteria_shown(fixture_run):
    _, outcome, html_text, s = fixture_run
    assert outcome.failed_cells == ["sine_steering__interference"]
    assert "1 of 12 cells FAILED" in html_text
    rows = s.tables["summary-sine_steering"]
    failed = [r for r in rows if r and r[0] == "with interference"]
    assert failed and failed[0][1].startswith("cell sine_steering__interference failed: FMU error in Vehicle4WIDEV")
    crit = s.tables["criteria-table"]
    verdicts = {(r[3], r[4]): r[0] for r in crit[1:]}
    assert verdicts[("jturn", "noise")] == "FAIL"
    assert verdicts[("jturn", "clean")] == "PASS"
    assert verdicts[("sine_steering", "interference")] == "ERROR"
    assert outcome.failed == 2


def test_identification_and_facts(fixture_run):
    _, _, html_text, s = fixture_run
    eig = s.tables["eig-error-table"]
    assert eig[0] == ["manoeuvre", "case", "method", "FL [-]", "mean [-]"]
    assert ["dyno_ident", "clean", "CFF-SIR", fmt_value(0.0005 * np.sqrt(2)), fmt_value(0.0005 * np.sqrt(2))] in eig
    assert 'id="eig-dyno_ident__clean-FL"' in html_text
    facts = {r[0]: r[1] for r in s.tables["facts-table"] if len(r) == 2}
    assert facts["Git"] == "commit = 0123456789abcdef0123456789abcdef01234567; dirty = false"
    assert facts["Wall time [s]"] == "30"
    assert "ab" * 32 in facts["FMUs (names and hashes)"]
    assert "grid search on identification data only" in facts["How hyperparameters were chosen"]
    hyper = s.tables["hyper-table"]
    assert hyper[0] == ["case", "method", "chosen hyperparameters", "score", "points tried"]
    assert hyper[1] == ["clean", "CFF-SIR", "window = 500; beta = 0.995", "1.500", "2"]
    assert len(hyper) == 1 + 3 * 3
    cells = s.tables["cells-table"]
    assert len(cells) == 1 + 12


def test_markup_in_user_data_is_escaped(tmp_path):
    evil = 'evil<svg onload="alert(1)">'
    spec = FixtureSpec(
        validation=("jturn",),
        identification=(),
        cases=("clean",),
        errors={"cffsir": (1.0, 1.0), evil: (0.0, 1.0)},
        n=400,
        criteria_toml=f'[[criteria]]\nname = "{MARKUP.replace(chr(34), "")}"\n'
        'metric = "mae"\nmethod = "cffsir"\nmax = 100.0\n',
    )
    outcome = finish_run(write_run(tmp_path, spec))
    text = outcome.index_html.read_text(encoding="utf-8")
    s = parse(text)
    assert MARKUP not in text and evil not in text
    assert (
        "&lt;script&gt;alert(&quot;x&quot;)&lt;/script&gt;&lt;b&gt;bold&lt;/b&gt;&amp;amp;" in text
    )  # model name in metadata and config
    assert "evil&lt;svg onload=&quot;alert(1)&quot;&gt;" in text  # method id in SVG legend
    assert s.count.get("script", 0) == 0 and s.count.get("b", 0) == 0
    assert not [a for a in s.attrs if a[1].startswith("on")]
    assert s.errors == []
    for chunk in text.split("<svg ")[1:]:
        ET.fromstring("<svg " + chunk.split("</svg>")[0] + "</svg>")


def test_rebuilding_gives_identical_files(fixture_run, tmp_path):
    run, outcome, _, _ = fixture_run
    copy = tmp_path / run.name
    shutil.copytree(run, copy)
    before = {n: (run / n).read_bytes() for n in ("index.html", "junit.xml", "criteria.json")}
    again = finish_run(copy)
    assert again.failed == outcome.failed
    for name, data in before.items():
        assert (copy / name).read_bytes() == data, name


def test_file_size_and_decimation_note(fixture_run):
    _, outcome, html_text, _ = fixture_run
    # 11 cells x 3000 samples x up to 4 wheels x 4 series: decimation keeps it to a few MB
    assert outcome.index_html.stat().st_size < 6_000_000
    assert "decimated for plotting (minimum and maximum per pixel column" in html_text


def test_published_table_mapping():
    assert published_table_for("jturn").number == 1
    assert published_table_for("sine_steer").number == 2
    assert published_table_for("dyno_valid").number == 3
    assert published_table_for("dyno_ident", kind="identification") is None
    assert published_table_for("lane_change") is None
    # the paper's printed figures (Wang et al. 2025, Tables 1-3; docs/report.md), spot checks
    assert PUBLISHED["dynamometer"].get("noise", "csir").mean_square_error == 3.9512
    assert PUBLISHED["sine"].get("interference", "cffsir").mean_error == 1.3417


# --- CLI ---------------------------------------------------------------------------------


def run_cli(run_dir) -> int:
    parser = argparse.ArgumentParser()
    report_cli.configure_parser(parser)
    return report_cli.main(parser.parse_args([str(run_dir)]))


@pytest.mark.parametrize("bound, code", [(1e6, 0), (1e-6, 1)], ids=["pass", "fail"])
def test_cli_exit_code_follows_criteria(tmp_path, capsys, bound, code):
    spec = FixtureSpec(
        validation=("jturn",),
        identification=(),
        cases=("clean",),
        n=300,
        criteria_toml=f'[[criteria]]\nmetric = "rmse"\nmethod = "cffsir"\n'
        f'manoeuvre = "jturn"\ncase = "clean"\nmax = {bound}\n',
    )
    run = write_run(tmp_path, spec)
    assert run_cli(run) == code
    out = capsys.readouterr().out.strip().splitlines()
    assert out[-1] == str(run / "index.html")
    root = ET.parse(run / "junit.xml").getroot()
    assert root.get("failures") == str(code)
    case = root.find("testsuite/testcase")
    rmse = metric(run, "jturn", "clean", "cffsir", "rmse")
    if code:
        assert f"rmse of cffsir on jturn/clean (wheel mean) = {rmse:.6g} N: > max 1e-06 N" == case.find("failure").get(
            "message"
        )
        assert any(line.startswith("criterion FAILED: ") for line in out)
    else:
        assert case.find("failure") is None
    doc = json.loads((run / "criteria.json").read_text())
    assert doc["failed"] == code and doc["checks"][0]["value"] == pytest.approx(rmse, rel=1e-12)


def test_cli_failed_cell_exit_1(tmp_path, capsys):
    spec = FixtureSpec(
        validation=("jturn",), identification=(), cases=("clean", "noise"), n=300, failed=[("jturn", "noise")]
    )
    assert run_cli(write_run(tmp_path, spec)) == 1
    assert "cell FAILED: jturn__noise" in capsys.readouterr().out


def test_cli_usage_errors_exit_2_without_traceback(tmp_path, capsys):
    assert run_cli(tmp_path / "nope") == 2
    err = capsys.readouterr().err
    assert "fxbench report: error: run directory" in err and "does not exist" in err
    assert "Traceback" not in err
    run = write_run(
        tmp_path,
        FixtureSpec(
            validation=("jturn",),
            identification=(),
            cases=("clean",),
            n=300,
            criteria_toml='[[criteria]]\nmetric = "nrmse"\nmethod = "cffsir"\nmax = 1\n',
        ),
    )
    assert run_cli(run) == 2
    err = capsys.readouterr().err
    assert "config.toml: criteria[0].metric: unknown metric" in err


def test_malformed_run_files_named(tmp_path):
    run = write_run(tmp_path, FixtureSpec(validation=("jturn",), identification=(), cases=("clean",), n=300))
    (run / "cells" / "jturn__clean" / "status.json").write_text('{"cell_id": "x"}')
    pd.DataFrame({"a": [1]}).to_csv(run / "metrics.csv", index=False)
    (run / "metrics.parquet").unlink()
    with pytest.raises(RunDirError) as info:
        finish_run(run)
    msg = str(info.value)
    assert "status.json: missing key(s) ['manoeuvre', 'case', 'kind', 'state']" in msg
    assert "metrics.csv: missing column(s) ['manoeuvre'," in msg


def test_non_finite_metrics_are_stated(tmp_path):
    run = write_run(tmp_path, FixtureSpec(validation=("jturn",), identification=(), cases=("clean", "noise"), n=300))
    m = pd.read_parquet(run / "metrics.parquet")
    diverged = (m.method == "cffsir") & (m.case == "noise")
    m.loc[diverged, "value"] = np.nan
    m.to_parquet(run / "metrics.parquet", index=False)
    write_csv(run / "metrics.csv", m)  # a run writes both tables
    html_text = finish_run(run).index_html.read_text(encoding="utf-8")
    s = parse(html_text)
    text = " ".join(" ".join(s.text).split())
    assert (
        "Non-finite metrics (NaN or inf in at least one repeat: the estimate diverged or "
        "broke down) for CFF-SIR on jturn / with noise." in text
    )
    noise = [r for r in s.tables["summary-jturn"] if r and r[0] == "with noise"][0]
    assert noise[1:6] == ["CFF-SIR", "NaN", "NaN", "NaN", "NaN"]


def test_ids_stay_unique_for_names_that_sanitise_alike(tmp_path):
    spec = FixtureSpec(validation=("j turn", "j-turn", "j<turn>"), identification=(), cases=("clean",), n=300)
    text = finish_run(write_run(tmp_path, spec)).index_html.read_text(encoding="utf-8")
    s = parse(text)
    assert s.errors == []
    assert len(s.ids) == len(set(s.ids))
    summaries = [i for i in s.ids if i.startswith("summary-")]
    assert len(summaries) == 3 and "summary-j-turn" in summaries


def test_ratio_overview(fixture_run):
    run, _, _, s = fixture_run
    rows = s.tables["ratio-overview"]
    assert rows[0] == ["manoeuvre", "without noise or interference", "with noise", "with interference"]
    by_man = {r[0]: r[1:] for r in rows[1:]}
    assert list(by_man) == ["jturn", "sine_steering", "dyno_validation"]  # paper table order
    ours = metric(run, "jturn", "noise", "cffsir", "mae") / metric(run, "jturn", "noise", "csir", "mae")
    assert by_man["jturn"][1] == f"{fmt_value(ours)} (published {0.9886 / 2.2607:.3f})"
    assert by_man["sine_steering"][2] == "\u2013 (published 0.449)"  # the failed cell


def test_ratio_of_a_non_finite_value_is_nan(tmp_path):
    run = write_run(tmp_path, FixtureSpec(validation=("jturn",), identification=(), cases=("clean",), n=300))
    m = pd.read_parquet(run / "metrics.parquet")
    m.loc[m.method == "csir", "value"] = np.inf
    m.to_parquet(run / "metrics.parquet", index=False)
    write_csv(run / "metrics.csv", m)  # a run writes both tables
    s = parse(finish_run(run).index_html.read_text(encoding="utf-8"))
    assert s.tables["ratio-overview"][1][1] == "NaN (published 0.503)"
    ratio_row = [r for r in s.tables["summary-jturn"] if r and r[0] == "CFF-SIR / C-SIR"][0]
    assert ratio_row[1:5] == ["NaN"] * 4
    csir = [r for r in s.tables["summary-jturn"] if r and r[0] == "C-SIR"][0]
    assert csir[1:5] == ["inf"] * 4


def test_every_method_id_has_a_display_name():
    from estimators.registry import METHODS
    from testbench.campaign.methods import METHOD_LABELS

    assert set(METHODS) <= set(METHOD_LABELS), sorted(set(METHODS) - set(METHOD_LABELS))


def _record_failures(run: Path, cell: str, failures: dict) -> None:
    path = run / "cells" / cell / "status.json"
    status = json.loads(path.read_text(encoding="utf-8"))
    path.write_text(json.dumps({**status, "method_failures": failures}), encoding="utf-8")


def test_method_failures_are_listed_marked_and_printed(tmp_path, capsys):
    """A method that failed inside a finished cell (status.json method_failures) is named with
    its cell, wheels and one-line reason (table, at a glance, console), marked "failed" where
    its values would be, and never left out: not in the summary when it has no metrics, not in
    the eigenvalue table when it failed in identification."""
    run = write_run(tmp_path, FixtureSpec(validation=("jturn",), cases=("clean", "noise"), n=300))
    m = pd.read_parquet(run / "metrics.parquet")
    crashed = (m.method == "csir") & (m.case == "noise") & m.wheel.isin(["FR", "RR", "mean"])
    m.loc[crashed, "value"] = np.nan  # what a run records from the crash on
    m = m[~((m.method == "pio_model") & (m.case == "clean"))]  # a failed method without rows
    m.to_parquet(run / "metrics.parquet", index=False)
    write_csv(run / "metrics.csv", m)
    crash = "the estimator FMU crashed the process running it\n  (SIGSEGV) at t = 0.100 s"
    _record_failures(run, "jturn__noise", {"csir/RR": crash, "csir/FR": crash})
    _record_failures(
        run, "jturn__clean", {f"pio_model/{w}": "no identification/tuning result" for w in ("FL", "FR", "RL", "RR")}
    )
    _record_failures(run, "dyno_ident__clean", {"pio_model/FL": "tuning: every point failed"})
    outcome = finish_run(run)
    s = parse(outcome.index_html.read_text(encoding="utf-8"))
    one_line = "the estimator FMU crashed the process running it (SIGSEGV) at t = 0.100 s"
    assert s.tables["method-failures-table"] == [
        ["cell", "method", "wheels", "reason"],
        ["dyno_ident__clean", "model-based PIO", "FL", "tuning: every point failed"],
        ["jturn__clean", "model-based PIO", "FL, FR, RL, RR", "no identification/tuning result"],
        ["jturn__noise", "C-SIR", "FR, RR", one_line],
    ]
    text = " ".join(" ".join(s.text).split())
    assert "3 method failures (a method that stopped inside a finished cell" in text
    assert "C-SIR in cell jturn__noise, wheels FR, RR" in text
    assert "Non-finite metrics" not in text  # the NaN is explained as a failure, not a divergence
    ours = {}  # (case, method cell) -> our four values
    case = None
    for r in s.tables["summary-jturn"][2:]:
        if r[0] in ("without noise or interference", "with noise"):
            case, r = r[0], r[1:]
        ours[(case, r[0])] = r[1:5]
    assert ours[("with noise", "C-SIR failed")] == ["NaN"] * 4
    assert ours[("without noise or interference", "model-based PIO failed")] == ["\u2013"] * 4
    assert ours[("with noise", "model-based PIO")] != ["\u2013"] * 4  # failed in clean only
    assert [
        "dyno_ident",
        "clean",
        "model-based PIO failed",
        "cell dyno_ident__clean, wheel FL: tuning: every point failed",
    ] in s.tables["eig-error-table"]
    assert [(f.cell_id, f.method, f.wheels) for f in outcome.method_failures] == [
        ("dyno_ident__clean", "pio_model", ("FL",)),
        ("jturn__clean", "pio_model", ("FL", "FR", "RL", "RR")),
        ("jturn__noise", "csir", ("FR", "RR")),
    ]
    capsys.readouterr()
    assert run_cli(run) == 1  # a failed method fails the run (unless [campaign].optional)
    out = capsys.readouterr().out
    assert f"method FAILED: csir in cell jturn__noise, wheels FR, RR: {one_line}\n" in out
    assert "method FAILED: pio_model in cell dyno_ident__clean, wheel FL: tuning: every point failed\n" in out
    noise = [line.split() for line in out.splitlines() if line.split()[:2] == ["jturn", "noise"]]
    assert noise and noise[0][4:6] == ["csir", "failed"], out  # its mean error: not "n/a"


def test_methods_with_identical_eigenvalue_tracks_are_drawn_once_and_named_together():
    from testbench.report.figures import eigen_figure, identical_tracks, method_label

    t = np.repeat(np.arange(4) * 0.1, 2)
    k = np.tile([0, 1], 4)
    frozen = {"eig_re": np.tile([0.99, 0.8], 4), "eig_im": np.zeros(8)}
    rows = []
    for m, vals in (
        ("pio_model", frozen),
        ("kalman", frozen),
        ("csir", {"eig_re": np.tile([0.98, 0.7], 4), "eig_im": np.zeros(8)}),
    ):
        rows.append(
            pd.DataFrame({"t": t, "method": m, "k": k, "true_re": np.tile([0.99, 0.75], 4), "true_im": 0.0, **vals})
        )
    track = pd.concat(rows, ignore_index=True)
    firsts, label = identical_tracks(track)
    assert len(firsts) == 2 and "csir" in firsts
    frozen_first = next(m for m in firsts if m != "csir")
    assert set(label[frozen_first].split(" = ")) == {method_label(m) for m in ("pio_model", "kalman")}
    svg = eigen_figure(track, "e", "eig")
    assert svg.count(label[frozen_first]) >= 1 and label["csir"] in svg


def test_the_report_shows_the_methods_as_the_run_records_them(tmp_path):
    """Labels and order come from metadata.json (method_labels, method_order), not from the
    estimators package; a run from before those keys shows its ids in the order of methods."""
    run = write_run(tmp_path / "a", FixtureSpec())
    meta = json.loads((run / "metadata.json").read_text())
    assert meta["method_labels"]["cffsir"] == "CFF-SIR"  # as the campaign records them
    meta["method_labels"] = {**meta["method_labels"], "csir": "the C-SIR of this run"}
    meta["method_order"] = ["csir", "cffsir"] + [m for m in meta["method_order"] if m not in ("csir", "cffsir")]
    (run / "metadata.json").write_text(json.dumps(meta))
    s = parse(finish_run(run).index_html.read_text(encoding="utf-8"))
    names = [r[0] for r in s.tables["ratio-to-best"][2:]]  # one row per method, in display order
    assert names[:2] == ["the C-SIR of this run", "CFF-SIR"] and "model-based PIO" in names
    old = write_run(tmp_path / "b", FixtureSpec())
    meta = json.loads((old / "metadata.json").read_text())
    for key in ("method_order", "method_labels", "identified_methods"):
        del meta[key]
    meta["methods"] = meta["methods"][::-1]  # not the estimators' order: the run's is shown
    (old / "metadata.json").write_text(json.dumps(meta))
    s = parse(finish_run(old).index_html.read_text(encoding="utf-8"))
    shown = [r[0] for r in s.tables["ratio-to-best"][2:]]
    assert shown == meta["methods"] and set(shown) == {"cffsir", "csir", "pio_model"}
