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

    def test_no_regression(mil_run, mil_baseline):     # mil_baseline: --mil-baseline DIR
        mil_run("configs/my_campaign.toml").assert_no_regression(mil_baseline)

Outside pytest, :func:`run_mil` does the same and returns a :class:`MilResult`;
:meth:`MilResult.from_run_dir` reads a run that already exists.  See docs/report.md.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from .compare import ComparisonOutcome
from .report import RunOutcome, finish_run

__all__ = ["MilResult", "MilLookupError", "run_mil", "mil_run", "mil_baseline", "assert_no_regression", "BASELINE_ENV"]

#: environment variable naming the baseline run directory of :func:`mil_baseline`
BASELINE_ENV = "FXBENCH_BASELINE"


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
        Tidy metrics: manoeuvre, case, method, wheel (FL|FR|RL|RR|mean), metric, value, unit,
        and ``variant``, ``repeat`` when the run has those axes (one row per repeat).
    outcome : RunOutcome
        Verdicts of the configuration's acceptance criteria and the report's path.
    """

    run_dir: Path
    metrics: pd.DataFrame
    outcome: RunOutcome

    @classmethod
    def from_run_dir(cls, run_dir: str | os.PathLike[str]) -> MilResult:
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

    @property
    def statistics(self) -> pd.DataFrame:
        """Means over the repeats with their 95 % intervals (``statistics.csv``: manoeuvre,
        case, variant, method, wheel, metric, unit, n, mean, std, ci_low, ci_high, note)."""
        assert self.outcome.statistics is not None
        return self.outcome.statistics.summary

    def _row(self, metric: str, method: str, manoeuvre: str, case: str, wheel: str, variant: str) -> dict[str, Any]:
        stats = self.outcome.statistics
        assert stats is not None
        row = stats.mean(manoeuvre, case, variant, method, metric, wheel)
        if row is None:
            m = self.statistics
            present = {
                c: sorted(set(m[c].astype(str))) for c in ("metric", "method", "manoeuvre", "case", "variant", "wheel")
            }
            raise MilLookupError(
                f"{self.run_dir / 'metrics.parquet'}: no value for metric={metric!r}, "
                f"method={method!r}, manoeuvre={manoeuvre!r}, case={case!r}, wheel={wheel!r}, "
                f"variant={variant!r}; present: {present}"
            )
        return row

    def value(
        self, metric: str, method: str, manoeuvre: str, case: str, wheel: str = "mean", variant: str = "nominal"
    ) -> float:
        """One metric: its mean over the repeats (the value itself for a run without
        repeats).

        Parameters
        ----------
        metric : str
            ``mae`` [N], ``mse`` [N^2], ``rmse`` [N], ``max_abs`` [N], ``nrmse_pct`` [%],
            ``eig_err`` [-].
        method, manoeuvre, case : str
            Ids as in the configuration.
        wheel : str
            ``FL``, ``FR``, ``RL``, ``RR`` or ``mean`` (over wheels, default).
        variant : str
            Plant variant (``"nominal"`` for a run without the axis).

        Raises
        ------
        MilLookupError
            No such value; the message lists the values present for each column.
        """
        return float(self._row(metric, method, manoeuvre, case, wheel, variant)["mean"])

    def interval(
        self, metric: str, method: str, manoeuvre: str, case: str, wheel: str = "mean", variant: str = "nominal"
    ) -> tuple[float, float]:
        """The 95 % interval (low, high) of :meth:`value` (NaN, NaN with one repeat)."""
        row = self._row(metric, method, manoeuvre, case, wheel, variant)
        return float(row["ci_low"]), float(row["ci_high"])

    def table(self, metric: str, wheel: str = "mean", variant: str = "nominal") -> pd.DataFrame:
        """A metric as a (manoeuvre, case) x method table of means over the repeats, on one
        plant variant, like the paper's Tables 1-3.

        Raises
        ------
        MilLookupError
            No value of that metric, wheel and variant (was: an empty table, over which an
            assertion checks nothing); the message lists the values present.
        """
        full = self.statistics
        m = full[(full["metric"] == metric) & (full["wheel"] == wheel) & (full["variant"] == variant)]
        if m.empty:
            present = {c: sorted(set(full[c].astype(str))) for c in ("metric", "wheel", "variant")}
            raise MilLookupError(
                f"{self.run_dir / 'statistics.csv'}: no value for metric={metric!r}, "
                f"wheel={wheel!r}, variant={variant!r}; present: {present}"
            )
        return m.pivot_table(index=["manoeuvre", "case"], columns="method", values="mean", aggfunc="first", sort=False)

    def assert_no_regression(
        self,
        baseline: str | os.PathLike[str],
        *,
        tolerance: float | None = None,
        ignore: Sequence[str] = (),
        metrics: Sequence[str] | None = None,
    ) -> ComparisonOutcome:
        """Assert that no value of this run is worse than in a baseline run.

        Compares as ``fxbench compare BASELINE_RUN RUN`` (docs/report.md, section
        "Baselines") and writes the comparison page, ``compare.csv`` and JUnit to
        ``run_dir/compare/``.

        Parameters
        ----------
        baseline : path-like
            The accepted run directory.
        tolerance : float or None
            Relative change that counts (default 0.01).
        ignore : sequence of str
            Configuration keys whose differences are accepted.
        metrics : sequence of str or None
            Metrics to compare (default: all).

        Returns
        -------
        ComparisonOutcome
            When nothing is worse.

        Raises
        ------
        AssertionError
            Listing every value that is worse, with its change and interval, largest change
            first.
        NotComparableError
            The runs differ in configuration, plant FMUs or seeds (each difference named).
        """
        from .compare import DEFAULT_TOLERANCE, change_message, finish_comparison

        out = finish_comparison(
            baseline,
            self.run_dir,
            tolerance=DEFAULT_TOLERANCE if tolerance is None else tolerance,
            ignore=ignore,
            metrics=metrics,
        )
        worse = sorted(out.comparison.worse, key=lambda c: -c.change if c.change == c.change else 0.0)
        if worse:
            lines = "\n".join(f"  {change_message(c)}" for c in worse)
            raise AssertionError(
                f"{len(worse)} value(s) of {self.run_dir} worse than the "
                f"baseline {baseline} (page: {out.index_html}):\n{lines}"
            )
        return out

    def check_criteria(self) -> None:
        """Raise AssertionError listing every failed acceptance check (for pytest)."""
        bad = [c for c in self.outcome.checks if not c.passed]
        if bad:
            lines = "\n".join(f"  {c.status}: {c.test_name}: {c.message}" for c in bad)
            raise AssertionError(f"{len(bad)} MiL acceptance check(s) failed in {self.run_dir}:\n{lines}")


def run_mil(
    config: str | os.PathLike[str] | None = None,
    *,
    reports_dir: str | os.PathLike[str],
    quick: bool = False,
    jobs: int | None = 1,
) -> MilResult:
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
    from .campaign import run_campaign  # the campaign is imported on use
    from .cli.run import load_campaign  # the configuration and its criteria, checked

    cfg = load_campaign(config, quick=quick)
    run_dir = run_campaign(cfg, reports_dir=Path(reports_dir), jobs=jobs, progress=False)
    return MilResult.from_run_dir(run_dir)


try:  # the fixture exists only where pytest does (a test extra, not a runtime dependency)
    import pytest as _pytest
except ImportError:  # pragma: no cover
    _pytest = None  # type: ignore[assignment]  # no pytest: no fixture below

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


def assert_no_regression(
    run_dir: str | os.PathLike[str], baseline: str | os.PathLike[str], **options: Any
) -> ComparisonOutcome:
    """:meth:`MilResult.assert_no_regression` for a run directory that exists."""
    return MilResult.from_run_dir(run_dir).assert_no_regression(baseline, **options)


if _pytest is not None:

    def pytest_addoption(parser: Any) -> None:
        """``--mil-baseline DIR`` (when the plugin is loaded early: ``-p testbench.mil`` or in
        the root ``conftest.py``)."""
        parser.addoption(
            "--mil-baseline",
            default=None,
            metavar="DIR",
            help=f"baseline run directory for the mil_baseline fixture (default: ${BASELINE_ENV})",
        )

    @_pytest.fixture
    def mil_baseline(request: Any) -> Path:
        """pytest fixture: the baseline run directory, from ``--mil-baseline DIR`` or the
        environment variable ``FXBENCH_BASELINE``; the test is skipped when neither is set, and
        fails when the directory does not exist."""
        try:
            given = request.config.getoption("--mil-baseline")
        except ValueError:  # the plugin was loaded too late to add the option
            given = None
        given = given or os.environ.get(BASELINE_ENV)
        if not given:
            _pytest.skip(f"no baseline run given (--mil-baseline DIR or ${BASELINE_ENV})")
        path = Path(given)
        if not path.is_dir():
            _pytest.fail(f"baseline run directory {str(path)!r} does not exist", pytrace=False)
        return path
