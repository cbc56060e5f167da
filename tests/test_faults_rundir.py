"""Fault injection, run-directory damage: unfinished runs, deleted and corrupt files.

``fxbench report`` never reports success for cells that did not run: an unfinished run (killed)
names its missing cells and exits 1; a run directory without its configuration or record is
refused (exit 2). ``fxbench run --resume`` checks every finished cell it keeps and runs again
the ones whose files are damaged.
"""

from __future__ import annotations

import json
import re
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from test_campaign import TINY_CELLS, write_tiny_campaign

from testbench.campaign import load_config, run_campaign
from testbench.cli import main as cli_main
from testbench.report import finish_run

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def finished(tmp_path_factory) -> Path:
    base = tmp_path_factory.mktemp("finished")
    run_dir = run_campaign(load_config(write_tiny_campaign(base)), reports_dir=base / "r", jobs=1,
                           progress=False)
    finish_run(run_dir)
    return run_dir


@pytest.fixture(scope="module")
def killed(tmp_path_factory) -> Path:
    """A tiny run killed with SIGKILL once 3 of its 6 cells had finished (no clean-up ran)."""
    base = tmp_path_factory.mktemp("killed")
    cfg = write_tiny_campaign(base)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "testbench.cli", "run", str(cfg), "--jobs", "1",
                             "--no-progress", "--reports-dir", str(base / "r")], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 300
    while len(list(base.glob("r/*/cells/*/status.json"))) < 3 and time.monotonic() < deadline:
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    (run_dir,) = (base / "r").iterdir()
    assert len(list(run_dir.glob("cells/*/status.json"))) == 3
    return run_dir


def _copy(run_dir: Path, tmp_path: Path) -> Path:
    dst = tmp_path / run_dir.name
    shutil.copytree(run_dir, dst)
    return dst


def _report(run_dir: Path, capsys) -> tuple[int, str, str]:
    code = cli_main(["report", str(run_dir)])
    cap = capsys.readouterr()
    assert "Traceback" not in cap.err
    return code, cap.out, cap.err


def test_report_of_a_killed_run_names_the_missing_cells_and_exits_1(killed, tmp_path, capsys):
    run_dir = _copy(killed, tmp_path)
    code, out, err = _report(run_dir, capsys)
    missing = sorted(set(TINY_CELLS) - {p.parent.name for p in run_dir.glob("cells/*/status.json")})
    assert code == 1 and len(missing) == 3
    line = next(ln for ln in out.splitlines() if ln.startswith("run INCOMPLETE"))
    assert line.startswith("run INCOMPLETE: 3 of 6 cells missing (")
    assert sorted(line.split("(")[1].split(")")[0].split(", ")) == missing
    assert line.endswith(f"complete it with 'fxbench run --resume {run_dir}'")
    html = (run_dir / "index.html").read_text(encoding="utf-8")
    assert "INCOMPLETE: 3 of 6 cells missing (the run did not finish)" in html
    assert "all 3 cells completed" not in html and "all 6 cells completed" not in html


def test_resume_of_the_killed_run_completes_it(killed, finished, tmp_path, capsys):
    run_dir = _copy(killed, tmp_path)
    code = cli_main(["run", "--resume", str(run_dir), "--jobs", "1", "--no-progress"])
    assert code == 0, capsys.readouterr().err
    assert _report(run_dir, capsys)[0] == 0
    pd.testing.assert_frame_equal(pd.read_parquet(finished / "metrics.parquet"),
                                  pd.read_parquet(run_dir / "metrics.parquet"), check_exact=True)


@pytest.mark.parametrize("damage, code, match", [
    (lambda d: (d / "config.toml").unlink(), 2,
     r"no config\.toml; the report needs the run's resolved configuration"),
    (lambda d: (d / "metadata.json").unlink(), 2, r"no metadata\.json; the report needs the run's record"),
    (lambda d: shutil.rmtree(d / "cells"), 1, r"run INCOMPLETE: 6 of 6 cells missing"),
    (lambda d: (d / "cells" / "tiny_dyno__noise" / "status.json").unlink(), 1,
     r"run INCOMPLETE: 1 of 6 cells missing \(tiny_dyno__noise\)"),
    (lambda d: shutil.rmtree(d / "cells" / "tiny_ident__clean"), 1,
     r"run INCOMPLETE: 1 of 6 cells missing \(tiny_ident__clean\)"),
], ids=["no-config", "no-metadata", "no-cells", "no-status", "no-ident-cell"])
def test_report_refuses_or_flags_what_it_cannot_check(finished, tmp_path, capsys, damage, code, match):
    run_dir = _copy(finished, tmp_path)
    before = (run_dir / "index.html").read_bytes()
    damage(run_dir)
    got, out, err = _report(run_dir, capsys)
    assert got == code
    if code == 2:
        assert len(err.splitlines()) == 1 and re.search(match, err)
        assert (run_dir / "index.html").read_bytes() == before  # nothing rewritten
        assert "No acceptance criteria declared" not in out
    else:
        assert re.search(match, out)


def test_a_finished_run_records_every_planned_cell(finished):
    meta = json.loads((finished / "metadata.json").read_text())
    assert meta["state"] == "done" and meta["cells"] == {c: "done" for c in TINY_CELLS}
