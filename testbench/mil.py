"""MiL checks as pytest tests: run a campaign configuration and get its metrics table.

Use the :func:`mil_run` fixture by enabling this module as a pytest plugin in a ``conftest.py``
(or at the top of a test module)::

    pytest_plugins = ["testbench.mil"]

    def test_cffsir_beats_csir_on_the_jturn(mil_run):
        result = mil_run("configs/my_campaign.toml", quick=True)
        assert result.failed_cells == []
        ours = result.value("mae", "cffsir", "jturn", "noise")       # [N], mean over wheels
        assert ours < result.value("mae", "csir", "jturn", "noise")
        result.check_criteria()     # the [[criteria]] of the configuration, as one assertion

Outside pytest, :func:`run_mil` does the same and returns a :class:`MilResult`;
:meth:`MilResult.from_run_dir` reads a run that already exists.  See docs/report.md.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import pandas as pd

from .report import RunOutcome, finish_run

__all__ = ["MilResult", "MilLookupError", "run_mil", "mil_run"]


class MilLookupError(LookupError):
    """A metric asked of a :class:`MilResult` is not in its table."""


@dataclass(frozen=True)
class MilResult:
    """The outcome of one MiL run.

    Attributes
    ----------
    run_dir : Path
        The run directory (traces, metadata, report).
    metrics : pandas.DataFrame
        Tidy metrics: manoeuvre, case, method, wheel (FL|FR|RL|RR|mean), metric, value, unit.
    outcome : RunOutcome
        Verdicts of the configuration's acceptance criteria and the report's path.
    """

    run_dir: Path
    metrics: pd.DataFrame
    outcome: RunOutcome

    @classmethod
    def from_run_dir(cls, run_dir: str | os.PathLike[str]) -> "MilResult":
        """Read an existing run directory (rebuilding its report and verdicts)."""
        outcome = finish_run(run_dir)
        path = Path(run_dir)
        pq, csv = path / "metrics.parquet", path / "metrics.csv"
        metrics = pd.read_parquet(pq) if pq.is_file() else pd.read_csv(csv)
        return cls(path, metrics, outcome)

    @property
    def failed_cells(self) -> list[str]:
        """Ids of cells that did not complete."""
        return list(self.outcome.failed_cells)

    @property
    def index_html(self) -> Path:
        """The run's report."""
        return self.outcome.index_html

    def value(self, metric: str, method: str, manoeuvre: str, case: str,
              wheel: str = "mean") -> float:
        """One metric value.

        Parameters
        ----------
        metric : str
            ``mae`` [N], ``mse`` [N^2], ``rmse`` [N], ``max_abs`` [N], ``nrmse_pct`` [%],
            ``eig_err`` [-].
        method, manoeuvre, case : str
            Ids as in the configuration.
        wheel : str
            ``FL``, ``FR``, ``RL``, ``RR`` or ``mean`` (over wheels, default).

        Raises
        ------
        MilLookupError
            No such row; the message lists the values present for each column.
        """
        m = self.metrics
        sel = m[(m["metric"] == metric) & (m["method"] == method) & (m["manoeuvre"] == manoeuvre)
                & (m["case"] == case) & (m["wheel"] == wheel)]
        if sel.empty:
            present = {c: sorted(set(m[c].astype(str))) for c in
                       ("metric", "method", "manoeuvre", "case", "wheel")}
            raise MilLookupError(
                f"{self.run_dir / 'metrics.parquet'}: no value for metric={metric!r}, "
                f"method={method!r}, manoeuvre={manoeuvre!r}, case={case!r}, wheel={wheel!r}; "
                f"present: {present}")
        return float(sel["value"].iloc[0])

    def table(self, metric: str, wheel: str = "mean") -> pd.DataFrame:
        """A metric as a (manoeuvre, case) x method table, like the paper's Tables 1-3."""
        m = self.metrics[(self.metrics["metric"] == metric) & (self.metrics["wheel"] == wheel)]
        return m.pivot_table(index=["manoeuvre", "case"], columns="method", values="value",
                             aggfunc="first")

    def check_criteria(self) -> None:
        """Raise AssertionError listing every failed acceptance check (for pytest)."""
        bad = [c for c in self.outcome.checks if not c.passed]
        if bad:
            lines = "\n".join(f"  {c.status}: {c.test_name}: {c.message}" for c in bad)
            raise AssertionError(f"{len(bad)} MiL acceptance check(s) failed in "
                                 f"{self.run_dir}:\n{lines}")


def run_mil(config: str | os.PathLike[str] | None = None, *, reports_dir: str | os.PathLike[str],
            quick: bool = False, jobs: int | None = 1) -> MilResult:
    """Run a campaign configuration, write its report, and return its metrics.

    Parameters
    ----------
    config : path-like or None
        Campaign TOML; None is the built-in paper campaign.
    reports_dir : path-like
        Where the run directory is created.
    quick : bool
        The short variant of every scenario (as ``fxbench run --quick``).
    jobs : int or None
        Parallel processes (None: one per core).

    Returns
    -------
    MilResult
    """
    from .campaign import run_campaign   # the campaign is imported on use
    from .run_command import load_campaign  # the configuration and its criteria, checked

    cfg = load_campaign(config, quick=quick)
    run_dir = run_campaign(cfg, reports_dir=Path(reports_dir), jobs=jobs, progress=False)
    return MilResult.from_run_dir(run_dir)


try:  # the fixture exists only where pytest does (a test extra, not a runtime dependency)
    import pytest as _pytest
except ImportError:  # pragma: no cover
    _pytest = None

if _pytest is not None:
    @_pytest.fixture
    def mil_run(tmp_path: Path) -> Callable[..., MilResult]:
        """pytest fixture: ``mil_run(config=None, quick=False, jobs=1) -> MilResult``.

        Runs go to a fresh ``tmp_path/reports``; the run directory is kept by pytest's
        temporary-directory retention for inspection after a failure.
        """
        def run(config: Any = None, *, quick: bool = False, jobs: int | None = 1) -> MilResult:
            return run_mil(config, reports_dir=tmp_path / "reports", quick=quick, jobs=jobs)
        return run
