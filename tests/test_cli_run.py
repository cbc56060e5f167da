"""``fxbench run`` from the command line: the quick campaign end to end, user errors."""

from __future__ import annotations

import importlib.metadata
import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from cell_crashes import fail_validation_cell
from tiny_campaign import TINY_CELLS, write_tiny_campaign

from testbench.cli import main as cli_main
from testbench.signals import WHEELS


@pytest.mark.slow
def test_quick_campaign_end_to_end(quick_run):
    res, lines = quick_run.proc, quick_run.lines  # `fxbench run --quick` (tests/conftest.py)
    assert res.returncode == 0, res.stderr  # every cell done, no criterion in the default config
    index = Path(lines[-1])
    assert index.name == "index.html" and index.is_file()  # last line: the report
    run_dir = index.parent
    assert any(str(run_dir) in line for line in lines[:-1])  # the run directory is printed
    assert "Traceback" not in res.stderr
    statuses = [json.loads(p.read_text()) for p in sorted((run_dir / "cells").glob("*/status.json"))]
    # the tracking cells (docs/runs.md, "Tracking runs"): every tracking scenario x case x
    # repeat on the first variant, done, with their tracking metrics
    tracking = [st for st in statuses if st["kind"] == "tracking"]
    statuses = [st for st in statuses if st["kind"] != "tracking"]
    assert {(st["manoeuvre"], st["case"]) for st in tracking} == {
        (m, c) for m in ("track_heat", "track_step", "track_periodic") for c in ("clean", "noise", "interference")
    }
    assert all(st["state"] == "done" and st["variant"] == "nominal" for st in tracking)
    cfg_cells = {(st["manoeuvre"], st["case"], st["variant"], st["repeat"]) for st in statuses}
    variants = {v for _, _, v, _ in cfg_cells}
    repeats = {r for _, _, _, r in cfg_cells}
    assert {(m, c) for m, c, _, _ in cfg_cells} == {
        (m, c)
        for m in ("dyno_ident", "dyno_valid", "jturn", "sine_steer", "heat_launches")
        for c in ("clean", "noise", "interference")
    }
    assert len(cfg_cells) == 15 * len(variants) * len(repeats) == len(statuses)
    assert all(st["state"] == "done" for st in statuses), [st["cell_id"] for st in statuses]
    m = pd.read_parquet(run_dir / "metrics.parquet")
    methods = ["cffsir", "csir", "aff", "rls", "riv", "pio_model", "pio_adapt", "pi_classic", "kalman"]
    for st in statuses:
        man, case = st["manoeuvre"], st["case"]
        if man == "dyno_ident":
            continue
        wheels = ["FL"] if man == "dyno_valid" else WHEELS
        d = run_dir / "cells" / st["cell_id"]
        # the default [campaign] traces = "first": the traces of repeat 0, every cell's metrics
        assert st["traces_kept"] == (st["repeat"] == 0) == (d / "traces.parquet").is_file()
        stored = pd.read_parquet(d / "metrics.parquet")
        sel = m[(m.manoeuvre == man) & (m.case == case) & (m.variant == st["variant"]) & (m.repeat == st["repeat"])]
        pd.testing.assert_frame_equal(stored.reset_index(drop=True), sel.reset_index(drop=True), check_exact=True)
        if not st["traces_kept"]:
            continue
        tr = pd.read_parquet(d / "traces.parquet")
        sc = tr.scored.to_numpy()
        for meth in methods:
            sel = m[
                (m.manoeuvre == man)
                & (m.case == case)
                & (m.method == meth)
                & (m.variant == st["variant"])
                & (m.repeat == st["repeat"])
            ]
            assert set(sel.wheel) == set(wheels) | {"mean"}
            assert set(sel.metric) == {"mae", "mse", "rmse", "max_abs", "nrmse_pct"}
            # recomputed from the saved traces (independently of testbench.sim.metrics)
            mse = [
                np.mean((tr[f"fx_{meth}_{w}"].to_numpy()[sc] - tr[f"fx_true_{w}"].to_numpy()[sc]) ** 2) for w in wheels
            ]
            saved = sel[(sel.wheel == "mean") & (sel.metric == "mse")].value.item()
            np.testing.assert_allclose(saved, np.mean(mse), rtol=1e-12, equal_nan=True)
    assert set(m[m.metric == "eig_err"].manoeuvre) == {"dyno_ident", "track_heat", "track_step", "track_periodic"}
    assert set(m[m.metric == "track_delay"].manoeuvre) == {"track_step"}
    assert 'id="tracking"' in index.read_text()
    for f in ("config.toml", "metadata.json", "metrics.csv", "identification.parquet"):
        assert (run_dir / f).is_file()
    # identification quality of every identified method, in tuning.json and in the report; the
    # reference is the plant's own model (a deviated plant's force column: r/J x 0.97/1.08)
    ref_w = {}
    for st in statuses:
        if st["manoeuvre"] != "dyno_ident" or st["case"] != "clean":
            continue
        tun = json.loads((run_dir / "cells" / st["cell_id"] / "tuning.json").read_text())
        for meth in ("cffsir", "csir", "aff", "rls", "riv"):
            q = tun[meth]["quality"]
            # clean: close to 1 (riv too: its wheel-speed equation, which holds the force
            # column, is fitted on the prefiltered data like every other method's; from the raw
            # data --quick's one training run of 1.5 s did not determine it)
            lo, hi = (0.5, 2.0)
            assert lo < q["force_ratio"][1] < hi, (meth, q["force_ratio"])
            assert q["prediction_samples"] > 1000 and all(v > 0 for v in q["prediction_rmse"])
            ref_w[st["variant"]] = q["reference_force_column"][1]
        assert "pio_model" in tun and "quality" not in tun["pio_model"]
    if {"nominal", "deviated"} <= set(ref_w):
        assert ref_w["deviated"] / ref_w["nominal"] == pytest.approx(0.97 / 1.08, rel=0.01)
    assert 'id="ident-quality"' in index.read_text()
    # the testbench's pick (best mean held-out tuning score of the identified methods, per case
    # and variant, from metadata.json) is printed and marked in the console leaderboard
    from testbench.report.tuning import case_picks

    meta = json.loads((run_dir / "metadata.json").read_text())
    chosen = case_picks(meta)
    assert set(chosen) == {"clean", "noise", "interference"}
    assert any(line.startswith("the pick") for line in lines)
    board = lines[next(k for k, line in enumerate(lines) if line.startswith("leaderboard per case")) :]
    for case, per_variant in chosen.items():
        head = next(k for k, line in enumerate(board) if line.strip().startswith(f"case {case} "))
        marked = {
            line.split()[1].rstrip("*")
            for line in board[head + 2 : head + 2 + 8]
            if line.split() and line.split()[1].endswith("*")
        }
        assert marked == set(per_variant.values()), (case, marked, per_variant)


def test_cli_tiny_campaign_prints_run_dir_then_index(tmp_path, capsys):
    cfg = write_tiny_campaign(tmp_path)
    code = cli_main(["run", str(cfg), "--jobs", "1", "--no-progress", "--reports-dir", str(tmp_path / "r")])
    out = capsys.readouterr().out.strip().splitlines()
    assert code == 0
    assert Path(out[-1]).name == "index.html" and Path(out[-1]).is_file()
    run_dir = Path(out[-1]).parent
    assert out[-2] == f"run directory: {run_dir}"
    assert sorted(p.name for p in (run_dir / "cells").iterdir()) == sorted(TINY_CELLS)
    # the console summary: no CFF-SIR / C-SIR pair in this config, so every method's mean
    # absolute error (mean over the wheels) of every validation cell, as in metrics.csv
    head = out.index("mean absolute Fx error [N], mean over wheels:")
    rows = {tuple(line.split()[:2]): line.split()[2:] for line in out[head + 1 : head + 5]}
    m = pd.read_csv(run_dir / "metrics.csv")
    mae = m[(m.metric == "mae") & (m.wheel == "mean")]
    assert set(rows) == {(man, case) for man in ("tiny_dyno", "tiny_turn") for case in ("clean", "noise")}
    for (man, case), words in rows.items():
        printed = dict(zip(words[::2], map(float, words[1::2])))
        assert list(printed) == ["csir", "pio_model", "kalman"], words
        for meth, value in printed.items():
            saved = mae[(mae.manoeuvre == man) & (mae.case == case) & (mae.method == meth)].value.item()
            assert value == pytest.approx(saved, rel=5e-4), (man, case, meth)
    # one version, from the package metadata: --version, the run's metadata, the report
    version = importlib.metadata.version("fxbench")
    with pytest.raises(SystemExit) as exc:
        cli_main(["--version"])
    assert exc.value.code == 0 and capsys.readouterr().out == f"fxbench {version}\n"
    meta = json.loads((run_dir / "metadata.json").read_text())
    assert meta["versions"]["fxbench"] == version
    assert re.search(
        f'<div class="sub">run [^<]* \u00b7 fxbench {re.escape(version)} \u00b7 ',
        Path(out[-1]).read_text(encoding="utf-8"),
    )


@pytest.mark.parametrize(
    "args, match",
    [
        (["nonexistent.toml"], "configuration file 'nonexistent.toml' does not exist"),
        (["--resume", "."], "not a run directory"),
        (["--jobs", "0"], "--jobs must be >= 1"),
    ],
    ids=["missing-config", "bad-resume", "jobs"],
)
def test_cli_user_errors_exit_2_without_traceback(tmp_path, monkeypatch, capsys, args, match):
    monkeypatch.chdir(tmp_path)
    code = cli_main(["run", *args, "--reports-dir", str(tmp_path / "r")])
    err = capsys.readouterr().err
    assert code == 2 and match in err and "Traceback" not in err


def test_cli_malformed_config_names_key(tmp_path, capsys):
    cfg = write_tiny_campaign(tmp_path, extra="\n[disturbance]\nlevl = 0.05\n")
    code = cli_main(["run", str(cfg), "--no-progress", "--reports-dir", str(tmp_path / "r")])
    err = capsys.readouterr().err
    assert code == 2
    assert "unknown key 'levl'; valid keys: ['interference', 'level']" in err


def test_cell_error_line_is_one_line_and_bounded(tmp_path):
    from testbench.cli.run import _cell_error

    cell = tmp_path / "cells" / "c1"
    cell.mkdir(parents=True)
    (cell / "status.json").write_text(json.dumps({"state": "failed", "error": "a\n\n  b\n" + "x" * 500}))
    line = _cell_error(tmp_path, "c1")
    assert "\n" not in line and line.startswith("a | b | xxx") and len(line) == 300 and line.endswith("...")
    assert _cell_error(tmp_path, "c2") == "no status.json (the cell did not finish)"


def test_cli_failed_cell_exit_1(tmp_path, capsys, monkeypatch):
    fail_validation_cell(monkeypatch, "tiny_dyno__noise", RuntimeError("FMU error injected\n  at t = 0.25 s"))
    code = cli_main(
        [
            "run",
            str(write_tiny_campaign(tmp_path)),
            "--jobs",
            "1",
            "--no-progress",
            "--reports-dir",
            str(tmp_path / "r"),
        ]
    )
    cap = capsys.readouterr()
    assert code == 1
    assert "1 cell(s) failed: tiny_dyno__noise" in cap.err
    # each failed cell's error message, from its status.json, on one line
    run_dir = Path(cap.out.strip().splitlines()[-1]).parent
    error = json.loads((run_dir / "cells" / "tiny_dyno__noise" / "status.json").read_text())["error"]
    assert "FMU error injected" in error
    lines = [ln for ln in cap.err.splitlines() if ln.startswith("  tiny_dyno__noise: ")]
    assert len(lines) == 1 and "FMU error injected | at t = 0.25 s" in lines[0], cap.err
    assert Path(cap.out.strip().splitlines()[-1]).name == "index.html"
