"""The pytest helper for MiL checks (testbench.mil) on a fixture run directory."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
from report_fixtures import FixtureSpec, write_run

from testbench.mil import MilLookupError, MilResult

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def result(tmp_path) -> MilResult:
    spec = FixtureSpec(
        validation=("jturn",),
        identification=(),
        cases=("clean", "noise"),
        n=400,
        criteria_toml='[[criteria]]\nmetric = "mae"\nmethod = "csir"\nbetter_than = "cffsir"\n',
    )
    return MilResult.from_run_dir(write_run(tmp_path, spec))


def test_value_reads_the_metrics_table(result):
    m = pd.read_csv(result.run_dir / "metrics.csv")
    row = m[
        (m.metric == "rmse")
        & (m.method == "cffsir")
        & (m.manoeuvre == "jturn")
        & (m.case == "noise")
        & (m.wheel == "RL")
    ]
    assert result.value("rmse", "cffsir", "jturn", "noise", wheel="RL") == row.value.iloc[0]
    assert result.index_html.is_file() and result.failed_cells == []


def test_value_lookup_error_lists_what_is_present(result):
    with pytest.raises(
        MilLookupError,
        match=r"no value for metric='mae', method='kalman'.*"
        r"'method': \['cffsir', 'csir', 'pio_model'\]",
    ):
        result.value("mae", "kalman", "jturn", "noise")


def test_table_is_case_by_method(result):
    t = result.table("mae")
    assert list(t.columns) == ["cffsir", "csir", "pio_model"]
    assert list(t.index) == [("jturn", "clean"), ("jturn", "noise")]
    assert t.loc[("jturn", "noise"), "csir"] == result.value("mae", "csir", "jturn", "noise")


def test_check_criteria_raises_with_every_failure(result):
    # planted: C-SIR's error is twice CFF-SIR's, so "csir better_than cffsir" fails twice
    with pytest.raises(
        AssertionError,
        match=r"2 MiL acceptance check\(s\) failed .*\n"
        r"  failed: csir mae better than cffsir "
        r"\[csir jturn/clean/mean\]",
    ):
        result.check_criteria()


def doc_example() -> str:
    """The pytest example of docs/report.md (the python block that enables the plugin)."""
    text = (ROOT / "docs" / "report.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    examples = [b for b in blocks if 'pytest_plugins = ["testbench.mil"]' in b]
    assert len(examples) == 1, "docs/report.md must hold exactly one pytest example"
    return examples[0]


@pytest.mark.slow
def test_documented_example_runs(tmp_path):
    """Runs the example of docs/report.md with pytest, as a user would (a real MiL run)."""
    (tmp_path / "test_my_mil.py").write_text(doc_example(), encoding="utf-8")
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "pytest",
            "-q",
            "-p",
            "no:cacheprovider",
            "--rootdir",
            str(tmp_path),
            "--basetemp",
            str(tmp_path / "tmp"),
            "test_my_mil.py",
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
    assert "1 passed" in proc.stdout
    runs = list((tmp_path / "tmp").glob("test_jturn_estimation0/reports/*/index.html"))
    assert len(runs) == 1


def test_value_and_interval_over_repeats(tmp_path):
    r = MilResult.from_run_dir(
        write_run(tmp_path, FixtureSpec(validation=("jturn",), identification=(), cases=("noise",), n=400, repeats=3))
    )
    m = pd.read_csv(r.run_dir / "metrics.csv")
    sel = m[(m.metric == "mae") & (m.method == "csir") & (m.wheel == "FR")].value
    assert len(sel) == 3
    assert r.value("mae", "csir", "jturn", "noise", wheel="FR") == pytest.approx(sel.mean(), rel=1e-14)
    low, high = r.interval("mae", "csir", "jturn", "noise", wheel="FR")
    assert low < sel.mean() < high
    assert r.table("mae").loc[("jturn", "noise"), "csir"] == r.value("mae", "csir", "jturn", "noise")


def test_assert_no_regression(tmp_path):
    from testbench.compare import NotComparableError
    from testbench.mil import assert_no_regression

    spec = dict(validation=("jturn",), identification=(), cases=("clean", "noise"), n=400)
    base = write_run(tmp_path / "b", FixtureSpec(**spec))
    same = write_run(tmp_path / "s", FixtureSpec(**spec))
    worse = write_run(tmp_path / "w", FixtureSpec(**spec, cell_errors={("jturn", "noise"): {"csir": (4.0, 4.0)}}))
    other = write_run(tmp_path / "o", FixtureSpec(**spec, plant_hash="11" * 32))
    out = MilResult.from_run_dir(same).assert_no_regression(base)
    assert out.worse == 0 and out.index_html.is_file()
    with pytest.raises(
        AssertionError,
        match=r"5 value\(s\) of .* worse than the baseline .*\n"
        r"  worse: csir jturn/noise mse: baseline",
    ):
        assert_no_regression(worse, base)
    with pytest.raises(NotComparableError, match="plant ChassisDynamometer: FMU source hash"):
        assert_no_regression(other, base)


BASELINE_TEST = """
pytest_plugins = ["testbench.mil"]

def test_against_baseline(mil_baseline):
    from testbench.mil import assert_no_regression
    assert_no_regression({run!r}, mil_baseline)
"""


@pytest.mark.parametrize("how", ["option", "env", "none"])
def test_mil_baseline_fixture(tmp_path, how):
    spec = dict(validation=("jturn",), identification=(), cases=("clean",), n=300)
    base = write_run(tmp_path / "b", FixtureSpec(**spec))
    run = write_run(tmp_path / "r", FixtureSpec(**spec, cell_errors={("jturn", "clean"): {"cffsir": (3.0, 2.0)}}))
    (tmp_path / "test_base.py").write_text(BASELINE_TEST.format(run=str(run)))
    env = {k: v for k, v in __import__("os").environ.items() if k != "FXBENCH_BASELINE"}
    args = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--rootdir", str(tmp_path), "test_base.py"]
    if how == "option":
        args[3:3] = ["-p", "testbench.mil", "--mil-baseline", str(base)]
    elif how == "env":
        env["FXBENCH_BASELINE"] = str(base)
    proc = subprocess.run(args, cwd=tmp_path, capture_output=True, text=True, env=env, timeout=300)
    if how == "none":
        assert proc.returncode == 0 and "1 skipped" in proc.stdout, proc.stdout[-2000:]
    else:
        assert proc.returncode == 1 and "1 failed" in proc.stdout, proc.stdout[-2000:]
        assert "worse: cffsir jturn/clean mae" in proc.stdout
