"""Fault injection, run-directory damage: unfinished runs, deleted and corrupt files.

``fxbench report`` never reports success for cells that did not run: an unfinished run (killed)
names its missing cells and exits 1; a run directory without its configuration or record is
refused (exit 2). ``fxbench run --resume`` checks every finished cell it keeps and runs again
the ones whose files are damaged.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import xml.etree.ElementTree as ET
from pathlib import Path

import pandas as pd
import pytest
from cli_process import start_run, wait_for_cells
from tiny_campaign import TINY_CELLS, write_tiny_campaign

from testbench.campaign import load_config, run_campaign
from testbench.cli import main as cli_main
from testbench.report import finish_run


@pytest.fixture(scope="module")
def finished(tmp_path_factory) -> Path:
    base = tmp_path_factory.mktemp("finished")
    run_dir = run_campaign(load_config(write_tiny_campaign(base)), reports_dir=base / "r", jobs=1, progress=False)
    finish_run(run_dir)
    return run_dir


@pytest.fixture(scope="module")
def killed(tmp_path_factory) -> Path:
    """A tiny run killed with SIGKILL once 3 of its 6 cells had finished (no clean-up ran)."""
    base = tmp_path_factory.mktemp("killed")
    cfg = write_tiny_campaign(base)
    proc = start_run(cfg, base / "r", capture=False)
    wait_for_cells(base / "r", 3)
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
    assert "INCOMPLETE: 3 of 6 cells missing (the run has not finished)" in html
    assert "all 3 cells completed" not in html and "all 6 cells completed" not in html


def test_junit_of_a_killed_run_lists_each_missing_cell_as_an_error(killed, tmp_path, capsys):
    run_dir = _copy(killed, tmp_path)
    config = (run_dir / "config.toml").read_text(encoding="utf-8").replace("criteria = []\n", "")
    (run_dir / "config.toml").write_text(
        config + '\n[[criteria]]\nmetric = "mae"\nmethod = "pio_model"\nmax = 1e12\n', encoding="utf-8"
    )
    code, out, _ = _report(run_dir, capsys)
    assert code == 1
    missing = sorted(set(TINY_CELLS) - {p.parent.name for p in run_dir.glob("cells/*/status.json")})
    root = ET.parse(run_dir / "junit.xml").getroot()
    (cells,) = [s for s in root.iter("testsuite") if s.get("name").endswith(".cells")]
    assert sorted(c.get("name") for c in cells.iter("testcase")) == missing
    assert all(c.find("error").get("message").startswith("cell missing") for c in cells.iter("testcase"))
    assert int(root.get("errors")) >= len(missing)


def test_resume_of_the_killed_run_completes_it(killed, finished, tmp_path, capsys):
    run_dir = _copy(killed, tmp_path)
    code = cli_main(["run", "--resume", str(run_dir), "--jobs", "1", "--no-progress"])
    assert code == 0, capsys.readouterr().err
    assert _report(run_dir, capsys)[0] == 0
    pd.testing.assert_frame_equal(
        pd.read_parquet(finished / "metrics.parquet"), pd.read_parquet(run_dir / "metrics.parquet"), check_exact=True
    )


@pytest.mark.parametrize(
    "damage, code, match",
    [
        (
            lambda d: (d / "config.toml").unlink(),
            2,
            r"no config\.toml; the report needs the run's resolved configuration",
        ),
        (lambda d: (d / "metadata.json").unlink(), 2, r"no metadata\.json; the report needs the run's record"),
        (lambda d: shutil.rmtree(d / "cells"), 1, r"run INCOMPLETE: 6 of 6 cells missing"),
        (
            lambda d: (d / "cells" / "tiny_dyno__noise" / "status.json").unlink(),
            1,
            r"run INCOMPLETE: 1 of 6 cells missing \(tiny_dyno__noise\)",
        ),
        (
            lambda d: shutil.rmtree(d / "cells" / "tiny_ident__clean"),
            1,
            r"run INCOMPLETE: 1 of 6 cells missing \(tiny_ident__clean\)",
        ),
    ],
    ids=["no-config", "no-metadata", "no-cells", "no-status", "no-ident-cell"],
)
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


# ---------------------------------------------------------------------- --resume verification
DYNO, IDENT = "tiny_dyno__noise", "tiny_ident__clean"


def _truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _cut_rows(path: Path) -> None:
    pd.read_parquet(path).head(10).to_parquet(path)


def _truncates(name: str):
    """Damage: the cell folder's file ``name`` loses its second half."""
    return lambda d: _truncate(d / name)


def _writes(name: str, text: str):
    """Damage: the cell folder's file ``name`` holds ``text``."""
    return lambda d: (d / name).write_text(text)


def _edits_json(name: str, change):
    """Damage: the cell folder's JSON file ``name`` is rewritten as ``change(its content)``."""
    return lambda d: (d / name).write_text(json.dumps(change(json.loads((d / name).read_text()))))


DAMAGE = {
    "traces-truncated": (DYNO, _truncates("traces.parquet"), r"traces\.parquet: cannot read Parquet"),
    "traces-text": (DYNO, _writes("traces.parquet", "not parquet"), r"traces\.parquet: cannot read Parquet"),
    "traces-deleted": (DYNO, lambda d: (d / "traces.parquet").unlink(), r"traces\.parquet does not exist"),
    "traces-of-another-cell": (
        DYNO,
        lambda d: shutil.copy(d.parent / "tiny_turn__noise" / "traces.parquet", d / "traces.parquet"),
        r"traces\.parquet: missing column\(s\) \['w_roller'\] of a 'tiny_dyno' cell",
    ),
    "traces-rows-cut": (
        DYNO,
        lambda d: _cut_rows(d / "traces.parquet"),
        r"traces\.parquet: 10 rows, but status\.json records 500 samples",
    ),
    "status-not-json": (DYNO, _writes("status.json", "{nope"), r"status\.json is not valid JSON"),
    "status-a-list": (DYNO, _writes("status.json", "[1, 2]"), r"status\.json: expected a JSON object, got list"),
    "status-latin1": (
        DYNO,
        lambda d: (d / "status.json").write_bytes(b'{"state": "done\xe9"}'),
        r"status\.json is not valid JSON: 'utf-8' codec can't decode",
    ),
    "status-other-cell": (
        DYNO,
        _edits_json("status.json", lambda status: {**status, "cell_id": "tiny_turn__noise"}),
        r"status\.json: cell_id is 'tiny_turn__noise', not 'tiny_dyno__noise'",
    ),
    "ident-traces-truncated": (IDENT, _truncates("traces.parquet"), r"traces\.parquet: cannot read Parquet"),
    "ident-tuning-not-json": (IDENT, _writes("tuning.json", "{"), r"tuning\.json is not valid JSON"),
    "ident-tuning-no-method": (
        IDENT,
        _edits_json("tuning.json", lambda records: {k: v for k, v in records.items() if k != "kalman"}),
        r"tuning\.json: no tuning record for method\(s\) \['kalman'\]",
    ),
    "ident-tracks-truncated": (IDENT, _truncates("eigenvalues.parquet"), r"eigenvalues\.parquet: cannot read Parquet"),
}


@pytest.mark.parametrize("name", list(DAMAGE))
def test_resume_runs_a_damaged_cell_again_and_ends_as_an_intact_run(finished, tmp_path, capsys, name):
    cell, damage, match = DAMAGE[name]
    run_dir = _copy(finished, tmp_path)
    damage(run_dir / "cells" / cell)
    code = cli_main(["run", "--resume", str(run_dir), "--jobs", "1", "--no-progress"])
    err = capsys.readouterr().err
    assert code == 0 and "Traceback" not in err, err
    line = next(ln for ln in err.splitlines() if " is damaged (" in ln)
    assert line.startswith(f"fxbench run: cell {cell} of {run_dir} is damaged (") and line.endswith("; it runs again")
    assert re.search(match, line), line
    # the cell ran again: the run equals the undamaged one (cells are deterministic)
    pd.testing.assert_frame_equal(
        pd.read_parquet(finished / "cells" / cell / "traces.parquet"),
        pd.read_parquet(run_dir / "cells" / cell / "traces.parquet"),
        check_exact=True,
    )
    pd.testing.assert_frame_equal(
        pd.read_parquet(finished / "metrics.parquet"), pd.read_parquet(run_dir / "metrics.parquet"), check_exact=True
    )
    assert _report(run_dir, capsys)[0] == 0


def test_resume_keeps_intact_cells_untouched(finished, tmp_path, capsys):
    run_dir = _copy(finished, tmp_path)
    _truncate(run_dir / "cells" / DYNO / "traces.parquet")
    before = {c: (run_dir / "cells" / c / "traces.parquet").stat().st_mtime_ns for c in TINY_CELLS if c != DYNO}
    assert cli_main(["run", "--resume", str(run_dir), "--jobs", "1", "--no-progress"]) == 0
    assert capsys.readouterr().err.count(" is damaged (") == 1
    assert {c: (run_dir / "cells" / c / "traces.parquet").stat().st_mtime_ns for c in before} == before


def test_resume_rewrites_an_unreadable_metadata_json(finished, tmp_path, capsys):
    run_dir = _copy(finished, tmp_path)
    (run_dir / "metadata.json").write_text("{")
    assert cli_main(["run", "--resume", str(run_dir), "--jobs", "1", "--no-progress"]) == 0
    assert json.loads((run_dir / "metadata.json").read_text())["state"] == "done"
    assert _report(run_dir, capsys)[0] == 0


def test_a_run_directory_in_use_is_refused(finished, tmp_path, capsys):
    """Two ``--resume`` of one run at once would write the same cells twice: the second is
    refused while the first holds the directory's lock (released when its process ends)."""
    from testbench.rundir import run_dir_lock

    run_dir = _copy(finished, tmp_path)
    with run_dir_lock(run_dir):
        code = cli_main(["run", "--resume", str(run_dir), "--jobs", "1", "--no-progress"])
        err = capsys.readouterr().err
        assert code == 2 and len(err.strip().splitlines()) == 1
        assert f"{run_dir} is in use by another fxbench run (pid {os.getpid()})" in err
        shutil.rmtree(run_dir / "cells" / DYNO)
        code, out, _ = _report(run_dir, capsys)
        assert code == 1 and f"the run is still running (pid {os.getpid()})" in out
    assert cli_main(["run", "--resume", str(run_dir), "--jobs", "1", "--no-progress"]) == 0


def test_an_unwritable_report_file_is_a_one_line_error(finished, tmp_path, capsys):
    run_dir = _copy(finished, tmp_path)
    (run_dir / "index.html").unlink()
    (run_dir / "index.html").mkdir()
    code, out, err = _report(run_dir, capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert re.search(r"cannot write .*index\.html: Is a directory", err)


def test_config_edited_after_the_run_is_refused_except_its_criteria(finished, tmp_path, capsys):
    import tomli_w

    from testbench.tomlfile import loads

    run_dir = _copy(finished, tmp_path)
    cfg = run_dir / "config.toml"
    original = cfg.read_text()
    gate = {"metric": "mae", "method": "csir", "manoeuvre": "tiny_dyno", "case": "clean", "max": 1e12}
    cfg.write_text(tomli_w.dumps({**loads(original), "criteria": [gate]}))
    code, out, _ = _report(run_dir, capsys)  # criteria judge a run: editing them is how gates evolve
    assert code == 0 and "criteria: 1 passed, 0 failed" in out
    cfg.write_text(original.replace('"noise"', '"interference"'))
    code, _, err = _report(run_dir, capsys)
    assert code == 2 and "config.toml differs from the configuration the run recorded in metadata.json" in err


def test_resume_refuses_a_configuration_edited_since_the_run_started(finished, killed, tmp_path, capsys):
    run_dir = _copy(finished, tmp_path / "a")
    cfg = run_dir / "config.toml"
    cfg.write_text(cfg.read_text().replace('"noise"', '"interference"'))
    code = cli_main(["run", "--resume", str(run_dir), "--jobs", "1", "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "config.toml differs from the configuration the run started with" in err
    assert {p.parent.name for p in run_dir.glob("cells/*/status.json")} == set(TINY_CELLS)  # untouched
    # a run killed before it recorded its configuration: the planned cells are compared
    run_dir = _copy(killed, tmp_path / "b")
    cfg = run_dir / "config.toml"
    cfg.write_text(cfg.read_text().replace('"noise"', '"interference"'))
    code = cli_main(["run", "--resume", str(run_dir), "--jobs", "1", "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and "its configuration now plans other cells than the run did" in err
    assert "3 no longer planned ['tiny_dyno__noise', 'tiny_ident__noise', 'tiny_turn__noise']" in err
