"""``finish_run``: evaluate a run's acceptance criteria and write its verdicts and report."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from ..rundir import atomic_write_text, load_run
from .criteria import Check, evaluate_criteria, parse_criteria
from .html import render_report
from .junit import criteria_json, junit_xml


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
    junit_xml, criteria_json : Path or None
        Written only when the configuration declares criteria.
    """

    run_dir: Path
    index_html: Path
    failed: int
    checks: list[Check] = field(default_factory=list)
    failed_cells: list[str] = field(default_factory=list)
    junit_xml: Path | None = None
    criteria_json: Path | None = None

    @property
    def passed(self) -> int:
        """Number of passed checks."""
        return sum(c.passed for c in self.checks)


def finish_run(run_dir: str | os.PathLike[str]) -> RunOutcome:
    """Evaluate the ``[[criteria]]`` of ``run_dir/config.toml`` and write the run's verdicts
    (``criteria.json``, ``junit.xml``, only when criteria are declared) and ``index.html``.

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
        The directory is missing or holds malformed files.
    CriteriaError
        A ``[[criteria]]`` table is malformed (unknown key or metric, no bound, wrong type).
    """
    run = load_run(run_dir)
    criteria = parse_criteria(run.config.get("criteria"), source=str(run.path / "config.toml"))
    checks = evaluate_criteria(criteria, run.metrics, run.cells) if criteria else []
    junit_path = json_path = None
    if criteria:
        props = {"run_dir": run.name}
        if run.git_commit:
            props["git_commit"] = run.git_commit
        junit_path, json_path = run.path / "junit.xml", run.path / "criteria.json"
        atomic_write_text(junit_path, junit_xml(checks, run.name, props))
        atomic_write_text(json_path, criteria_json(checks))
    index = run.path / "index.html"
    atomic_write_text(index, render_report(run, checks))
    return RunOutcome(
        run_dir=run.path, index_html=index, failed=sum(not c.passed for c in checks),
        checks=checks, failed_cells=[c.cell_id for c in run.cells if c.state != "done"],
        junit_xml=junit_path, criteria_json=json_path)
