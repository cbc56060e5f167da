"""The pytest helper for MiL checks (testbench.mil) on a fixture run directory."""

from __future__ import annotations

import pandas as pd
import pytest

from report_fixtures import FixtureSpec, write_run
from testbench.mil import MilLookupError, MilResult


@pytest.fixture
def result(tmp_path) -> MilResult:
    spec = FixtureSpec(validation=("jturn",), identification=(), cases=("clean", "noise"),
                       n=400, criteria_toml='[[criteria]]\nmetric = "mae"\nmethod = "csir"\n'
                                            'better_than = "cffsir"\n')
    return MilResult.from_run_dir(write_run(tmp_path, spec))


def test_value_reads_the_metrics_table(result):
    m = pd.read_csv(result.run_dir / "metrics.csv")
    row = m[(m.metric == "rmse") & (m.method == "cffsir") & (m.manoeuvre == "jturn")
            & (m.case == "noise") & (m.wheel == "RL")]
    assert result.value("rmse", "cffsir", "jturn", "noise", wheel="RL") == row.value.iloc[0]
    assert result.index_html.is_file() and result.failed_cells == []


def test_value_lookup_error_lists_what_is_present(result):
    with pytest.raises(MilLookupError, match=r"no value for metric='mae', method='kalman'.*"
                                             r"'method': \['cffsir', 'csir', 'pio_model'\]"):
        result.value("mae", "kalman", "jturn", "noise")


def test_table_is_case_by_method(result):
    t = result.table("mae")
    assert list(t.columns) == ["cffsir", "csir", "pio_model"]
    assert list(t.index) == [("jturn", "clean"), ("jturn", "noise")]
    assert t.loc[("jturn", "noise"), "csir"] == result.value("mae", "csir", "jturn", "noise")


def test_check_criteria_raises_with_every_failure(result):
    # planted: C-SIR's error is twice CFF-SIR's, so "csir better_than cffsir" fails twice
    with pytest.raises(AssertionError, match=r"2 MiL acceptance check\(s\) failed .*\n"
                                             r"  failed: csir mae better than cffsir "
                                             r"\[csir jturn/clean/mean\]"):
        result.check_criteria()
