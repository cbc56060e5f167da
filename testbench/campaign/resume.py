"""Which finished cells of a run directory ``--resume`` keeps: only the intact ones.

A cell counts as finished when its ``status.json`` says ``done``; before it is kept, its files
are checked as the end of the run will use them: ``status.json`` is a JSON object naming the
cell; every file it records (``files``: name -> SHA-256) exists with that content hash; its
stored rows of the metrics table (``metrics.parquet``) read and hold exactly the cell's keys;
a kept ``traces.parquet`` reads, has the trace columns of its scenario and methods and as many
rows as the status records samples, and its metrics can be computed (a cell of a run from
before the stored rows: only from its traces); an identification cell also has a readable
``tuning.json`` with an entry per method and readable eigenvalue tracks. A cell that fails any
check is damaged: :func:`verify_finished` names what is wrong, and the campaign runs the cell
again (cells are deterministic: same seed, same result). An intact identification cell without
traces (``[campaign] traces``) records the content hash of its training data instead: when
one of its validation cells has to run, the campaign simulates the training data again and
checks them against it (the cell runs again only when they differ).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from ..rundir import (
    CELL_METRICS_FILE,
    STATUS_FILE,
    TRACES_FILE,
    TUNING_FILE,
    CellStatus,
    RecordVersionError,
    RunDirError,
    TuningRecord,
    cell_dir,
    config_as_run,
    file_hash,
    read_metadata,
    read_parquet,
    read_record,
)
from ..sim.loop import SignalLayout
from ..sim.metrics import TABLE_COLUMNS
from .cell_task import CellTask
from .cells import metrics_of

__all__ = ["check_same_campaign", "verify_finished"]

_NOT_DONE = "not done"


def check_same_campaign(run_dir: Path, raw: Mapping, tasks: Mapping[str, CellTask]) -> None:
    """Refuse (ValueError) to resume a run whose configuration was edited since it started:
    ``--resume`` completes a run as it started. Compared: the configuration the run recorded
    (except ``[[criteria]]`` and ``[campaign].compare``, which only judge it) and the cells it
    planned (``metadata.json``); an unreadable record is not compared, one of another format
    version refused (:class:`~testbench.rundir.RecordVersionError`)."""
    try:
        meta = read_metadata(run_dir)
    except RecordVersionError:
        raise
    except RunDirError:
        return
    if meta is None:
        return
    recorded = meta.config
    if isinstance(recorded, dict) and config_as_run(recorded) != config_as_run(dict(raw)):
        raise ValueError(
            f"{run_dir / 'config.toml'} differs from the configuration the run started with "
            "(recorded in metadata.json): edited since? --resume completes a run as it started; "
            "restore config.toml, or run the edited configuration as a new run"
        )
    planned = meta.cells
    if isinstance(planned, dict) and set(planned) != set(tasks):
        gone = sorted(set(planned) - set(tasks))
        new = sorted(set(tasks) - set(planned))
        raise ValueError(
            f"{run_dir}: its configuration now plans other cells than the run did (config.toml "
            f"edited?): {len(gone)} no longer planned {gone[:3]}, {len(new)} new {new[:3]}; "
            "--resume completes a run as it started; run the edited configuration as a new run"
        )


def verify_finished(run_dir: Path, tasks: Mapping[str, CellTask]) -> tuple[set[str], dict[str, str]]:
    """The intact finished cells of ``run_dir`` among ``tasks``, and the damaged ones.

    Returns
    -------
    done : set of str
        Cells whose files are intact (kept).
    damaged : dict cell id -> str
        Cells with a ``status.json`` whose files are not intact, and why (one line).
    """
    done: set[str] = set()
    damaged: dict[str, str] = {}
    for cid, task in tasks.items():
        d = cell_dir(run_dir, cid)
        if not (d / "status.json").exists():
            continue
        why = _problem(d, task)
        if why is None:
            done.add(cid)
        elif why != _NOT_DONE:
            damaged[cid] = why
    return done, damaged


def _problem(d: Path, task: CellTask) -> str | None:
    """Why the finished cell in ``d`` is not intact, ``_NOT_DONE`` for a cell that did not
    finish as done (failed: run again as usual), None when it is intact."""
    try:
        status = read_record(d / STATUS_FILE, CellStatus)
    except RunDirError as exc:
        return str(exc)
    if status.state != "done":
        return _NOT_DONE
    if status.cell_id != task.cell_id:
        return f"{d / STATUS_FILE}: cell_id is {status.cell_id!r}, not {task.cell_id!r}"
    files = status.files
    why = _content_problem(d, task, status, files)
    if why is None and files is not None:  # a change the reading checks cannot see
        why = _hash_problem(d, files)
    return why


def _content_problem(d: Path, task: CellTask, status: CellStatus, files: object) -> str | None:
    """Why the cell's files do not read as the end of the run uses them (None: they do)."""
    ident = task.kind == "identification"
    if isinstance(files, dict) and CELL_METRICS_FILE in files:
        why = _stored_metrics_problem(d, task)
        if why is not None:
            return why
        if TRACES_FILE not in files:  # not kept ([campaign] traces)
            if ident and status.training_hash is None:
                return f"{d / 'status.json'}: no training_hash (an identification cell without traces)"
            return _identification_problem(d, task) if ident else None
    try:
        traces = read_parquet(d / "traces.parquet")
    except RunDirError as exc:
        return str(exc)
    no_estimates = task.kind in ("identification", "tracking")  # no estimate columns
    expected = SignalLayout.of(task.scenario).columns(() if no_estimates else task.methods) + ["segment", "scored"]
    missing = [c for c in expected if c not in traces.columns]
    if missing:
        return (
            f"{d / 'traces.parquet'}: missing column(s) {missing[:5]}"
            + (f" and {len(missing) - 5} more" if len(missing) > 5 else "")
            + f" of a {task.scenario.name!r} cell"
        )
    samples = task.total_samples() if status.samples is None else status.samples
    if len(traces) != samples:
        return f"{d / 'traces.parquet'}: {len(traces)} rows, but status.json records {samples} samples"
    try:
        if task.kind == "tracking":
            return _tracking_problem(d, task)
        if ident:
            return _identification_problem(d, task)
        metrics_of(task, traces, None)
    except (ValueError, KeyError) as exc:  # MetricsError is a ValueError
        return f"{d / 'traces.parquet'}: its metrics cannot be computed: {exc}"
    return None


def _tracking_problem(d: Path, task: CellTask) -> str | None:
    try:
        tracks = read_parquet(d / "eigenvalues.parquet")
        metrics_of(task, None, tracks)
    except RunDirError as exc:
        return str(exc)
    except (ValueError, KeyError) as exc:
        return f"{d / 'eigenvalues.parquet'}: its metrics cannot be computed: {exc}"
    return None


def _hash_problem(d: Path, files: object) -> str | None:
    """Why the files ``status.json`` records (name -> content hash) are not as written."""
    if not isinstance(files, dict) or not all(isinstance(v, str) for v in files.values()):
        return f"{d / 'status.json'}: 'files' must map file names to content hashes"
    for name, recorded in files.items():
        path = d / str(name)
        if not path.is_file():
            return f"{path} does not exist (status.json records it)"
        if file_hash(path) != recorded:
            return f"{path}: its content hash differs from the one status.json records (changed?)"
    return None


def _stored_metrics_problem(d: Path, task: CellTask) -> str | None:
    """Why the cell's stored rows of the metrics table are not the cell's."""
    path = d / CELL_METRICS_FILE
    try:
        rows = read_parquet(path)
    except RunDirError as exc:
        return str(exc)
    missing = [c for c in TABLE_COLUMNS if c not in rows.columns]
    if missing:
        return f"{path}: missing column(s) {missing}"
    key = {"manoeuvre": task.scenario.name, "case": task.case.name, "variant": task.variant, "repeat": task.repeat}
    log = task.scenario.recorded
    scores = log is None or bool(log.scored_wheels)  # a log without reference: no rows
    if rows.empty and scores:
        return f"{path}: no rows"
    for col, want in key.items():
        if not (rows[col] == want).all():
            return f"{path}: expected the rows of {col} = {want!r} only"
    if task.kind == "validation" and scores:
        have = set(rows["method"])
        lost = [m for m in task.all_methods if m not in have]
        if lost:
            return f"{path}: no rows for method(s) {lost}"
    return None


def _identification_problem(d: Path, task: CellTask) -> str | None:
    try:
        tuning = read_record(d / TUNING_FILE, TuningRecord).methods
        tracks = read_parquet(d / "eigenvalues.parquet")
    except RunDirError as exc:
        return str(exc)
    missing = [m for m in task.methods if m not in tuning]
    if missing:
        return f"{d / TUNING_FILE}: no tuning record for method(s) {missing}"
    try:
        metrics_of(task, None, tracks)
    except (ValueError, KeyError) as exc:
        return f"{d / 'eigenvalues.parquet'}: its metrics cannot be computed: {exc}"
    return None
