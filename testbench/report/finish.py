"""``finish_run``: evaluate a run's acceptance criteria and write its verdicts and report.

The comparison of a run with a baseline run is :mod:`testbench.compare` (it uses
:func:`metrics_problems` to refuse a damaged run)."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from ..rundir import (
    CELL_METRICS_FILE,
    CellStatus,
    RunData,
    RunDirError,
    atomic_write_text,
    cell_file_problems,
    config_as_run,
    load_run,
    metrics_tables_problem,
    run_dir_lock,
    write_csv,
)
from .criteria import Check, evaluate_criteria, parse_criteria
from .failures import MethodFailure, method_failures
from .figures import MethodDisplay, showing_methods
from .html import render_pages
from .junit import criteria_json, junit_xml
from .statistics import RunStatistics, StatisticsError, run_statistics
from .tables import FINITE_METRICS
from .tuning import case_picks


@dataclass(frozen=True)
class RunOutcome:
    """What :func:`finish_run` wrote and found.

    Attributes
    ----------
    run_dir : Path
    index_html : Path
        The report.
    failed : int
        Number of failed checks (bound violated, or nothing to judge).
    checks : list of Check
        Every evaluated check (empty without criteria).
    failed_cells : list of str
        Ids of cells whose state is not ``"done"``.
    missing_cells : list of str
        Cells the run planned that never finished (killed or still running).
    planned : int
        Number of cells the run planned (the cells present when it does not record them).
    running : str or None
        ``"pid N"`` of the ``fxbench run`` still writing the run directory, if one is.
    junit_xml, criteria_json : Path or None
        Written only when the configuration declares criteria.
    statistics : RunStatistics or None
        Means, intervals and paired comparisons (``statistics.csv``, ``paired.csv``).
    method_failures : list of MethodFailure
        Methods that failed inside finished cells (``method_failures`` of their status).
    pick : dict case -> {variant: method}
        The testbench's pick (:func:`testbench.report.tuning.case_picks`: the identified
        method with the best mean held-out tuning score; validation data unseen).
    optional : tuple of str
        Methods the campaign declares optional (``[campaign].optional``): their failures do
        not fail the run.
    nan_metrics : list of (manoeuvre, case, variant, repeat, method)
        Methods of finished cells with NaN metrics that no recorded failure explains
        (:func:`unexplained_nan`); they fail the run as a failure does.
    """

    run_dir: Path
    index_html: Path
    failed: int
    checks: list[Check] = field(default_factory=list)
    failed_cells: list[str] = field(default_factory=list)
    missing_cells: list[str] = field(default_factory=list)
    planned: int = 0
    running: str | None = None
    junit_xml: Path | None = None
    criteria_json: Path | None = None
    statistics: RunStatistics | None = None
    method_failures: list[MethodFailure] = field(default_factory=list)
    pick: dict[str, dict[str, str]] = field(default_factory=dict)
    optional: tuple[str, ...] = ()
    nan_metrics: list[tuple[str, str, str, int, str]] = field(default_factory=list)

    @property
    def passed(self) -> int:
        """Number of passed checks."""
        return sum(c.passed for c in self.checks)

    @property
    def required_failures(self) -> list[MethodFailure]:
        """The method failures that fail the run (of methods not declared optional)."""
        return [f for f in self.method_failures if f.method not in self.optional]

    @property
    def required_nan(self) -> list[tuple[str, str, str, int, str]]:
        """The unexplained NaN metrics of methods not declared optional."""
        return [k for k in self.nan_metrics if k[4] not in self.optional]


def finish_run(run_dir: str | os.PathLike[str]) -> RunOutcome:
    """Write the run's statistics (``statistics.csv``, ``paired.csv``), evaluate the
    ``[[criteria]]`` of ``run_dir/config.toml``, write the verdicts (``criteria.json``,
    ``junit.xml``, only when criteria are declared) and ``index.html``.

    Parameters
    ----------
    run_dir : path-like
        A run directory (layout in docs/architecture.md).

    Returns
    -------
    RunOutcome

    Raises
    ------
    RunDirError
        The directory is missing, has no ``config.toml`` or ``metadata.json``, or holds
        malformed files (also a metrics table whose repeats
        cannot be summarised, or a malformed ``[campaign] compare``).
    CriteriaError
        A ``[[criteria]]`` table is malformed (unknown key or metric, no bound, wrong type).
    """
    run = load_run(run_dir)
    _check_intact(run)
    try:
        stats = run_statistics(run.metrics, run.config, source=str(run.path / "config.toml"))
    except StatisticsError as exc:
        raise RunDirError(f"{run.path}: {exc}") from None
    write_csv(run.path / "statistics.csv", stats.summary)
    write_csv(run.path / "paired.csv", stats.paired)
    criteria = parse_criteria(run.config.get("criteria"), source=str(run.path / "config.toml"))
    checks = evaluate_criteria(criteria, run.metrics, run.cells, stats) if criteria else []
    junit_path = json_path = None
    if criteria:
        props = {"run_dir": run.name}
        if run.git_commit:
            props["git_commit"] = run.git_commit
        junit_path, json_path = run.path / "junit.xml", run.path / "criteria.json"
        atomic_write_text(junit_path, junit_xml(checks, run.name, props, _cells_not_done(run) + _methods_failed(run)))
        atomic_write_text(json_path, criteria_json(checks))
    index = run.path / "index.html"
    pick = case_picks(run.metadata if isinstance(run.metadata, dict) else {})
    with showing_methods(MethodDisplay.of(run.metadata)):  # the run's order and labels
        pages = render_pages(run, checks, stats, pick)
    for rel, text in pages.items():  # index.html and pages/
        atomic_write_text(run.path / rel, text)
    return RunOutcome(
        run_dir=run.path,
        index_html=index,
        failed=sum(not c.passed for c in checks),
        checks=checks,
        failed_cells=[c.cell_id for c in run.cells if c.state != "done"],
        missing_cells=run.missing_cells,
        planned=len(run.planned_cells or run.cells),
        running=run_dir_lock.holder(run.path),
        junit_xml=junit_path,
        criteria_json=json_path,
        statistics=stats,
        method_failures=method_failures(run),
        pick=pick,
        optional=_optional(run),
        nan_metrics=unexplained_nan(run),
    )


def _optional(run: RunData) -> tuple[str, ...]:
    """``[campaign].optional`` of the run's configuration (checked when the run was loaded)."""
    camp = run.config.get("campaign")
    value = camp.get("optional") if isinstance(camp, dict) else None
    return tuple(str(m) for m in value) if isinstance(value, list) else ()


def _cells_not_done(run: RunData) -> list[tuple[str, str]]:
    """(cell id, one-line reason) of every planned cell that failed or has no record."""
    out = [
        (c.cell_id, f"cell {c.state}: " + (c.error or "no error recorded").splitlines()[0])
        for c in run.cells
        if c.state != "done"
    ]
    out += [(cid, "cell missing: it never ran or left no record (the run did not finish)") for cid in run.missing_cells]
    return out


def _methods_failed(run: RunData) -> list[tuple[str, str]]:
    """(``<cell id> <method>``, one-line reason) of every method failure that fails the run
    (the method is not in ``[campaign].optional``): JUnit shows it as the exit status does."""
    optional = _optional(run)
    return [
        (
            f"{f.cell_id} {f.method}",
            f"method {f.method} failed in cell {f.cell_id} ({f.where.partition(', ')[2]}): {f.reason}",
        )
        for f in method_failures(run)
        if f.method not in optional
    ]


def _check_intact(run: RunData) -> None:
    """Refuse (RunDirError) a run directory the report cannot vouch for: without its resolved
    configuration or record, with damaged files, or with a configuration edited after the run
    (beyond what only judges it)."""
    for name, what in (("config.toml", "resolved configuration"), ("metadata.json", "record")):
        if not (run.path / name).is_file():
            raise RunDirError(
                f"{run.path}: no {name}; the report needs the run's {what}, which 'fxbench run' "
                f"writes before the first cell (not a complete run directory; a report without "
                "it would claim what cannot be checked)"
            )
    damaged = [
        p
        for c in run.cells
        if c.state == "done"
        for p in cell_file_problems(run.path / "cells" / c.cell_id, _samples(c))
    ]
    table_problem = metrics_tables_problem(run)
    if table_problem:
        damaged.append(table_problem)
    assembled = run.metadata.get("state") in ("done", "failed", "interrupted")  # tables written
    if assembled or (run.metadata.get("state") is None and run.metadata):
        damaged += metrics_problems(run)
    elif not run.missing_cells and not run_dir_lock.holder(run.path) and any(c.state == "done" for c in run.cells):
        damaged.append(
            f"{run.path / 'metrics.csv'}: the run ended before it wrote its tables "
            "(metadata.json still says 'running' and no run holds the directory)"
        )
    if (
        assembled
        and run.identification is None
        and any(c.kind == "identification" and c.state == "done" for c in run.cells)
    ):
        damaged.append(f"{run.path / 'identification.parquet'} does not exist")
    recorded = run.metadata.get("config")
    if isinstance(recorded, dict) and config_as_run(recorded) != config_as_run(run.config):
        raise RunDirError(
            f"{run.path / 'config.toml'} differs from the configuration the run recorded in "
            "metadata.json in more than its [[criteria]] and [campaign].compare (edited after the "
            "run?); the report judges a run by the configuration it ran with: restore "
            "config.toml, or run the edited configuration anew"
        )
    if damaged:
        raise RunDirError(
            f"{run.path}: damaged files: "
            + "; ".join(damaged)
            + f" ('fxbench run --resume {run.path}' writes them again)"
        )


def _failed_methods(cell: CellStatus) -> set[str]:
    """The methods a cell records as failed (``method_failures`` keys ``<method>/<wheel>``)."""
    raw = cell.extra.get("method_failures")
    return {str(k).partition("/")[0] for k in raw} if isinstance(raw, dict) else set()


def _cell_key(cell: CellStatus) -> tuple[str, str, str, int]:
    return cell.manoeuvre, cell.case, cell.variant, int(cell.repeat)


def metrics_problems(run: RunData, shown: int = 3) -> list[str]:
    """What the metrics table lacks for the finished cells: a cell without any row (a table cut
    short or deleted; an identification cell may lack rows only when a method of it failed). At
    most ``shown`` cells named."""
    m = run.metrics
    have = set(zip(m["manoeuvre"], m["case"], m["variant"], m["repeat"].astype(int)))
    missing = [
        c.cell_id
        for c in run.cells
        if c.state == "done"
        and _cell_key(c) not in have
        and (c.kind != "identification" or not _failed_methods(c))
        and not _scores_nothing(run.path / "cells" / c.cell_id)
    ]
    if not missing:
        return []
    pq = run.path / "metrics.parquet"
    table = pq if pq.is_file() else run.path / "metrics.csv"
    names = ", ".join(missing[:shown]) + (f", ... ({len(missing) - shown} more)" if len(missing) > shown else "")
    lacks = "has no rows of" if table.is_file() else "does not exist: no metrics of"
    return [f"{table} {lacks} {len(missing)} finished cell(s): {names}"]


def _scores_nothing(cell_dir: Path) -> bool:
    """Whether a finished cell's own metrics (``cells/<id>/metrics.parquet``, verified by its
    hash in ``status.json``) hold no row: a recorded log without a reference force is estimated
    but not scored, so the run's table rightly has no row of it."""
    path = cell_dir / CELL_METRICS_FILE
    if not path.is_file():
        return False
    try:
        import pyarrow.parquet as pq

        return pq.ParquetFile(path).metadata.num_rows == 0
    except Exception:  # unreadable: cell_file_problems names it
        return False


def unexplained_nan(run: RunData) -> list[tuple[str, str, str, int, str]]:
    """(manoeuvre, case, variant, repeat, method) of every finished cell's method with NaN
    values of :data:`FINITE_METRICS` that its cell does not record as a failure (a method whose
    estimate broke down, in a run from before failures were recorded, or an edited table): a
    result no verdict may pass over."""
    failed = {_cell_key(c): _failed_methods(c) for c in run.cells}
    m = run.metrics
    bad = m[m["metric"].isin(FINITE_METRICS) & m["value"].isna()]
    return sorted(
        {
            (r.manoeuvre, r.case, r.variant, int(r.repeat), r.method)
            for r in bad.itertuples()
            if r.method not in failed.get((r.manoeuvre, r.case, r.variant, int(r.repeat)), ())
        }
    )


def _samples(cell: CellStatus) -> int | None:
    samples = cell.extra.get("samples")
    return samples if isinstance(samples, int) and not isinstance(samples, bool) else None
