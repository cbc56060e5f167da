"""The run-directory module: the metrics layout with its variant and repeat axes, and runs from
before those axes read as one nominal repeat."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pandas as pd
import pytest

from testbench.rundir import AXES, METRIC_COLUMNS, RunDirError, load_run, with_axes, write_csv, write_json
from testbench.sim.metrics import cell_metrics

OLD = ["manoeuvre", "case", "method", "wheel", "metric", "value", "unit"]


def _old_table() -> pd.DataFrame:
    return pd.DataFrame(
        [["jturn", "noise", "csir", "mean", "mae", 12.5, "N"], ["jturn", "clean", "csir", "FL", "mse", 3.0, "N^2"]],
        columns=OLD,
    )


def _status(cid: str, **extra) -> dict:
    return {
        "cell_id": cid,
        "manoeuvre": "jturn",
        "case": "noise",
        "kind": "validation",
        "state": "done",
        "error": None,
        "wall_time_s": 1.0,
        **extra,
    }


def _documented_metrics_layout() -> tuple[list[str], set[str]]:
    """(columns, metric names) of metrics.csv as docs/architecture.md, "Run directory", lists
    them."""
    text = (Path(__file__).resolve().parents[1] / "docs" / "architecture.md").read_text()
    found = re.search(
        r"metrics\.csv, metrics\.parquet +tidy table, columns in this order:\n"
        r" +(.+)\n +metric in \{([^}]+)\}",  # the set may wrap over lines
        text,
    )
    assert found, "docs/architecture.md no longer lists the columns of metrics.csv"
    columns = [re.sub(r"\(.*\)", "", c).strip() for c in found.group(1).split(",")]
    return columns, {m.strip() for m in found.group(2).split(",")}


def test_the_layout_is_the_documented_one(tmp_path):
    """A validation cell's metrics, as the campaign computes them (testbench.sim.metrics), written
    with write_csv and read back by load_run, have the documented columns in the documented
    order and only documented metric names; a missing axis reads as nominal, repeat 0."""
    columns, metrics = _documented_metrics_layout()
    traces = pd.DataFrame(
        {
            "scored": [False, True, True, True],
            "fx_true_FL": [0.0, 100.0, 200.0, 300.0],
            "fx_csir_FL": [9.0, 110.0, 190.0, 330.0],
        }
    )
    rows = cell_metrics(traces, "jturn", "noise", ["csir"], ["FL"], variant="deviated", repeat=2)
    assert list(rows.columns) == columns
    assert set(rows.metric) <= metrics and "eig_err" not in set(rows.metric)
    write_csv(tmp_path / "metrics.csv", rows)
    header = (tmp_path / "metrics.csv").read_text().splitlines()[0]
    assert header.split(",") == columns
    write_json(
        tmp_path / "cells" / "jturn__noise__deviated__r2" / "status.json",
        _status("jturn__noise__deviated__r2", variant="deviated", repeat=2),
    )
    back = load_run(tmp_path).metrics
    assert list(back.columns) == columns
    assert set(back.variant) == {"deviated"} and set(back.repeat) == {2}
    assert AXES == {"variant": "nominal", "repeat": 0}


def test_a_table_without_axes_reads_as_one_nominal_repeat():
    got = with_axes(_old_table())
    assert list(got.columns) == list(METRIC_COLUMNS)
    assert got.variant.tolist() == ["nominal", "nominal"] and got.repeat.tolist() == [0, 0]
    assert got.value.tolist() == [12.5, 3.0] and got.repeat.dtype.kind == "i"


def test_axes_present_are_kept_and_checked():
    t = _old_table().assign(variant=["deviated", ""], repeat=[3, 1])
    got = with_axes(t)
    assert got.variant.tolist() == ["deviated", "nominal"] and got.repeat.tolist() == [3, 1]
    with pytest.raises(RunDirError, match=r"column 'repeat' must hold integers >= 0; got \['-1'\]"):
        with_axes(t.assign(repeat=[-1, 0]))
    with pytest.raises(RunDirError, match=r"missing column\(s\) \['metric'\]"):
        with_axes(t.drop(columns="metric"))


def test_load_run_of_an_old_and_a_new_run(tmp_path):
    old, new = tmp_path / "old", tmp_path / "new"
    write_csv(old / "metrics.csv", _old_table())
    write_json(old / "cells" / "jturn__noise" / "status.json", _status("jturn__noise"))
    run = load_run(old)
    assert set(run.metrics.variant) == {"nominal"} and set(run.metrics.repeat) == {0}
    (cell,) = run.cells
    assert (cell.variant, cell.repeat) == ("nominal", 0) and "variant" not in cell.extra

    write_csv(new / "metrics.csv", with_axes(_old_table()).assign(variant="deviated", repeat=1))
    for cid, var, rep in (
        ("jturn__noise__deviated__r1", "deviated", 1),
        ("jturn__noise__r1", "nominal", 1),
        ("jturn__noise__deviated__r0", "deviated", 0),
    ):
        write_json(new / "cells" / cid / "status.json", _status(cid, variant=var, repeat=rep))
    run = load_run(new)
    assert [(c.variant, c.repeat) for c in run.cells] == [("nominal", 1), ("deviated", 0), ("deviated", 1)]
    assert run.cell("jturn", "noise", "deviated", 1).cell_id == "jturn__noise__deviated__r1"
    assert run.cell("jturn", "noise", "nominal").cell_id == "jturn__noise__r1"
    assert set(run.metrics.variant) == {"deviated"}


def test_a_malformed_repeat_in_a_status_is_named(tmp_path):
    write_json(tmp_path / "cells" / "c" / "status.json", _status("c", repeat="two"))
    with pytest.raises(RunDirError, match=r"status.json: 'repeat' must be an integer >= 0, got 'two'"):
        load_run(tmp_path)
    (tmp_path / "cells" / "c" / "status.json").write_text(json.dumps(_status("c", repeat=0)))
    assert load_run(tmp_path).cells[0].repeat == 0


@pytest.mark.parametrize("umask", [0o022, 0o002, 0o077, 0o027])
def test_atomic_writes_get_the_permissions_of_a_plain_open(tmp_path, umask):
    """Run-directory files and FMUs are readable as the umask says (0o666 less the umask), like
    a file written with open(): a shared report folder is readable by colleagues."""
    import os
    import stat

    from testbench.exporter.build import zip_fmu
    from testbench.rundir import atomic_write_text, write_parquet

    fmu_tree = tmp_path / "tree"
    (fmu_tree / "resources").mkdir(parents=True)
    (fmu_tree / "modelDescription.xml").write_text("<fmiModelDescription/>")
    old = os.umask(umask)
    try:
        with open(tmp_path / "plain.txt", "w") as fh:
            fh.write("x")
        write_json(tmp_path / "run" / "status.json", {"a": 1})
        atomic_write_text(tmp_path / "run" / "index.html", "<html></html>")
        write_parquet(tmp_path / "run" / "t.parquet", pd.DataFrame({"t": [0.0]}))
        write_csv(tmp_path / "run" / "m.csv", pd.DataFrame({"v": [1.0]}))
        zip_fmu(fmu_tree, tmp_path / "fmu" / "M.fmu")
    finally:
        os.umask(old)
    written = sorted((tmp_path / "run").iterdir()) + [tmp_path / "fmu" / "M.fmu"]
    modes = {p.name: stat.S_IMODE(p.stat().st_mode) for p in written}
    assert stat.S_IMODE((tmp_path / "plain.txt").stat().st_mode) == 0o666 & ~umask
    assert modes == {p.name: 0o666 & ~umask for p in written}
    assert not list(tmp_path.rglob("*.tmp"))
