"""``finish_comparison``: compare a run with a baseline run and write the comparison's files
(``compare/`` of the run: index.html, compare.csv, junit.xml, compare.json)."""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from ..report.figures import MethodDisplay, showing_methods
from ..report.finish import metrics_problems
from ..rundir import RunData, RunDirError, atomic_write_text, load_run, run_dir_lock, write_csv
from .comparison import DEFAULT_TOLERANCE, BaselineComparison, compare_runs
from .junit import baseline_junit_xml, change_message
from .page import render_comparison

#: folder of a run directory that holds its comparison with a baseline
COMPARE_DIR = "compare"


class UnfinishedRunError(RunDirError):
    """A run to compare is still running or did not finish all its planned cells (a failed
    check, exit status 1: the comparison would judge cells that are not there)."""


def _check_finished(run: RunData, side: str) -> None:
    """Refuse to compare a run that is still running, lacks planned cells or whose metrics
    table lacks finished cells (was: "unchanged" over what was there)."""
    holder = run_dir_lock.holder(run.path)
    if holder:
        raise UnfinishedRunError(f"{side} {run.path} is still running ({holder}): compare it when it has finished")
    miss = run.missing_cells
    if miss:
        shown = ", ".join(miss[:5]) + (f", ... ({len(miss) - 5} more)" if len(miss) > 5 else "")
        raise UnfinishedRunError(
            f"{side} {run.path} is INCOMPLETE: {len(miss)} of {len(run.planned_cells or ())} "
            f"cells missing ({shown}); complete it with 'fxbench run --resume {run.path}', "
            "then compare"
        )
    problems = metrics_problems(run)
    if problems:
        raise RunDirError(
            f"{side} {run.path}: damaged files: "
            + "; ".join(problems)
            + f" ('fxbench run --resume {run.path}' writes them again)"
        )


@dataclass(frozen=True)
class ComparisonOutcome:
    """What :func:`finish_comparison` wrote and found.

    Attributes
    ----------
    comparison : BaselineComparison
    index_html, csv, junit_xml, summary_json : Path
        The comparison page, the table of changes (compare.csv), the JUnit verdicts and the
        summary (compare.json), all in one folder.
    """

    comparison: BaselineComparison
    index_html: Path
    csv: Path
    junit_xml: Path
    summary_json: Path

    @property
    def worse(self) -> int:
        """Number of regressions."""
        return self.comparison.count("worse")


def finish_comparison(
    baseline_dir: str | os.PathLike[str],
    run_dir: str | os.PathLike[str],
    *,
    out_dir: str | os.PathLike[str] | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
    ignore: Iterable[str] = (),
    metrics: Sequence[str] | None = None,
) -> ComparisonOutcome:
    """Compare a run with a baseline and write ``index.html``, ``compare.csv``, ``junit.xml``
    and ``compare.json`` (default folder: ``run_dir/compare/``), each atomically.

    Parameters
    ----------
    baseline_dir, run_dir : path-like
        Run directories (the baseline first).
    out_dir : path-like or None
        Where the files go (default ``run_dir/compare``).
    tolerance, ignore, metrics
        As :func:`testbench.compare.comparison.compare_runs`.

    Returns
    -------
    ComparisonOutcome

    Raises
    ------
    UnfinishedRunError
        A run is still running or lacks planned cells (a comparison would call it unchanged).
    RunDirError
        A directory is missing or holds malformed files (also a metrics table that lacks
        finished cells or holds NaN values no failure explains).
    NotComparableError
        The runs differ in configuration, plant FMUs or seeds (each difference named).
    """
    base, run = load_run(baseline_dir), load_run(run_dir)
    for side, r in (("baseline", base), ("run", run)):
        _check_finished(r, side)
    comp = compare_runs(base, run, tolerance=tolerance, ignore=ignore, metrics=metrics)
    out = Path(out_dir) if out_dir is not None else run.path / COMPARE_DIR
    out.mkdir(parents=True, exist_ok=True)
    props = {"baseline": base.name, "run": run.name, "mode": comp.mode, "tolerance": f"{comp.tolerance:g}"}
    for key, r in (("baseline_git_commit", base), ("git_commit", run)):
        if r.git_commit:
            props[key] = r.git_commit
    files = ComparisonOutcome(comp, out / "index.html", out / "compare.csv", out / "junit.xml", out / "compare.json")
    write_csv(files.csv, comp.table())
    atomic_write_text(files.junit_xml, baseline_junit_xml(comp, run.name, props))
    summary = {
        "baseline": str(base.path),
        "run": str(run.path),
        "mode": comp.mode,
        "tolerance": comp.tolerance,
        "counts": {v: comp.count(v) for v in ("worse", "better", "unchanged", "not comparable")},
        "notes": comp.notes,
        "worse": [change_message(c) for c in comp.worse],
    }
    atomic_write_text(files.summary_json, json.dumps(summary, indent=2) + "\n")
    with showing_methods(MethodDisplay.of(run.metadata).also(MethodDisplay.of(base.metadata))):
        page = render_comparison(comp, base, run)
    atomic_write_text(files.index_html, page)
    return files
