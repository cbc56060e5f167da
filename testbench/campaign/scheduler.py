"""The campaign's scheduler: cells with dependencies, submitted to an executor as they become
ready, their outcomes written to the run directory as they arrive.

A validation cell depends on the identification cell of its case (it needs what that cell
chose and fitted, its ``ident_spec``); a cell whose dependency failed is recorded as failed
without running. Of the cells ready, identification cells go first, then the longest; an executor
with a fixed number of workers (``slots``) gets no more cells than it can run at once plus the
few it keeps waiting (``ahead``, one per worker of a local pool, so that a worker never idles
while the campaign receives and writes an outcome), so the choice of the next cell is made when
a worker is about to be free, not when the cell became ready. When a worker process dies (a
crash in native code, e.g. an FMU), every cell that was on the pool (running or waiting) is a
suspect: the suspects are then run one at a time, so that a crash names its cell, which alone is
recorded as failed; the others run again.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ..rundir import (
    ESTIMATORS_FILE,
    STATUS_FILE,
    TUNING_FILE,
    atomic_write_bytes,
    atomic_write_text,
    cell_dir,
    content_hash,
    write_json,
    write_parquet,
)
from ..rundir.records import TuningRecord
from .cell_task import CellOutcome, CellTask
from .cells import execute_cell, failed_outcome
from .progress import CellProgress

__all__ = ["CellScheduler", "write_outcome"]


def write_outcome(run_dir: Path, out: CellOutcome) -> None:
    """The files of one finished cell; ``status.json`` last (it marks the cell finished)."""
    d = cell_dir(run_dir, out.cell_id)
    d.mkdir(parents=True, exist_ok=True)
    for old in d.iterdir():  # left by an earlier try of the cell (--resume): not this outcome's
        if old.is_file() and old.name not in out.files and old.name != "status.json":
            old.unlink()
    for name, data in out.files.items():  # encoded where the cell ran (cells.encode_files)
        atomic_write_bytes(d / name, data)
    if out.traces is not None:
        write_parquet(d / "traces.parquet", out.traces, float_dictionary=False)
    if out.tracks is not None and "eigenvalues.parquet" not in out.files:
        write_parquet(d / "eigenvalues.parquet", out.tracks)
    if out.tuning is not None:
        write_json(d / TUNING_FILE, TuningRecord(out.tuning).to_json())
    if out.estimators is not None:
        write_json(d / ESTIMATORS_FILE, out.estimators.to_json())
    if out.traceback:
        atomic_write_text(d / "error.txt", out.traceback)
    status = out.status()
    if out.files:  # what --resume verifies the kept files by (testbench.campaign.resume)
        status = dataclasses.replace(
            status, files={name: content_hash(data) for name, data in sorted(out.files.items())}
        )
    write_json(d / STATUS_FILE, status.to_json())


class CellScheduler:
    """Runs the cells not yet done on ``executor`` in dependency order.

    Parameters
    ----------
    tasks : mapping cell id -> CellTask
        Every cell of the campaign, in submission order.
    depends : mapping cell id -> list of cell ids
        The cells each one needs first.
    done : set of str
        Cells finished earlier (kept; ``--resume``).
    specs : dict cell id -> ident_spec
        ``ident_spec`` of the identification cells in ``done``; filled as others finish.
    executor : InlineExecutor, ProcessExecutor or DaskExecutor
    run_dir : Path
    bars : CellProgress

    Attributes
    ----------
    tables : dict cell id -> (metrics, tracks)
        Of the cells done in this run: their rows of the metrics table and (identification
        cells) their eigenvalue tracks, as their outcomes carried them, for the assembly of the
        run's tables without reading the cells' files back.
    """

    def __init__(
        self,
        tasks: Mapping[str, CellTask],
        depends: Mapping[str, list[str]],
        done: set[str],
        specs: dict[str, dict[str, Any]],
        executor: Any,
        run_dir: Path,
        bars: CellProgress,
    ) -> None:
        self.tasks, self.depends, self.done, self.specs = tasks, depends, done, specs
        self.executor, self.run_dir, self.bars = executor, run_dir, bars
        self.todo = [cid for cid in tasks if cid not in done]
        self.channel = executor.progress_channel(bars.update)
        self.running: dict[Any, str] = {}  # future -> cell id
        self.submitted: set[str] = set()
        self.suspects: list[str] = []  # cells that were running when a worker process died
        self.states: dict[str, str] = {cid: "done" for cid in done}
        self.order = {cid: n for n, cid in enumerate(tasks)}
        self.tables: dict[str, tuple[Any, Any]] = {}

    def run(self) -> None:
        """Until every cell has an outcome (KeyboardInterrupt passes through)."""
        self._submit_ready()
        while self.running:
            finished, _ = self.executor.wait(list(self.running), timeout=0.2)
            for cid, n in self.executor.poll_progress():
                self.bars.update(cid, n)
            broken = False
            for fut in finished:
                broken |= self._collect(fut)
            if broken:
                # every other future of the dead pool fails too: they are suspects
                self._suspect(list(self.running.values()))
                self.running.clear()
                self.executor.restart()
            self._submit_ready()

    # ------------------------------------------------------------------ submission
    def _submit(self, cid: str) -> None:
        self.bars.start(cid)
        try:
            self.running[self.executor.submit(execute_cell, self.tasks[cid])] = cid
        except Exception as exc:
            if not self.executor.is_broken(exc):
                raise
            # the pool died since the last wait: what ran on it are suspects
            self._suspect(list(self.running.values()))
            self.running.clear()
            self.executor.restart()
            self.running[self.executor.submit(execute_cell, self.tasks[cid])] = cid

    def _submit_ready(self) -> None:
        if self.suspects:
            # isolation: run the suspects one at a time, so a crash names its cell
            if not self.running:
                self._submit(self.suspects[0])
            return
        ready = []
        for cid in self.todo:
            if cid in self.submitted:
                continue
            deps = self.depends[cid]
            if any(d not in self.done for d in deps):
                failed = [d for d in deps if self.states.get(d, "done") != "done"]
                if failed:
                    self._not_run(cid, failed[0])
                continue
            ready.append(cid)
        ready.sort(key=self._priority)
        slots = getattr(self.executor, "slots", None)
        if slots is not None:
            slots += getattr(self.executor, "ahead", 0)
        for cid in ready:
            if slots is not None and len(self.running) >= slots:
                return
            task = self.tasks[cid]
            task.progress = self.channel
            deps = self.depends[cid]
            if deps:
                task.ident_spec = self.specs[deps[0]]
            self.submitted.add(cid)
            self._submit(cid)
            if self.suspects:
                return

    def _priority(self, cid: str) -> tuple[int, int, int]:
        """Order of the ready cells: identification cells first (each unlocks the validation
        cells of its case), then the longest first (samples x wheels x methods), so the workers
        end together; ties in the campaign's order."""
        task = self.tasks[cid]
        cost = task.total_samples() * len(task.scenario.wheels) * max(1, len(task.all_methods))
        return (task.kind != "identification", -cost, self.order[cid])

    def _not_run(self, cid: str, failed_dep: str) -> None:
        self._record(failed_outcome(self.tasks[cid], f"not run: identification cell {failed_dep} failed"))
        self.submitted.add(cid)

    # ------------------------------------------------------------------ outcomes
    def _suspect(self, cells: list[str]) -> None:
        for cid in cells:
            if cid not in self.suspects:
                self.suspects.append(cid)

    def _collect(self, fut: Any) -> bool:
        """Record a finished future's outcome; True when it shows that the pool died."""
        cid = self.running.pop(fut)
        alone = bool(self.suspects) and self.suspects[0] == cid
        try:
            out = fut.result()
        except Exception as exc:  # the worker process died or the task could not run
            if not self.executor.is_broken(exc):
                msg = f"worker failed: {type(exc).__name__}: {exc}"
            elif alone:  # it crashed running alone
                self.suspects.pop(0)
                detail = getattr(self.executor, "crash_detail", lambda: "")()
                msg = (
                    "the worker process died while running this cell alone"
                    + (f", killed by {detail}" if detail else "")
                    + f" (a crash in native code, e.g. the FMU): {exc}"
                )
            else:
                self._suspect([cid])
                return True
            self._record(failed_outcome(self.tasks[cid], msg))
            return self.executor.is_broken(exc)
        if alone:
            self.suspects.pop(0)
        self._record(out)
        return False

    def _record(self, out: CellOutcome) -> None:
        write_outcome(self.run_dir, out)
        self.states[out.cell_id] = out.state
        self.bars.finish(out.cell_id, out.state)
        if out.state == "done":
            self.done.add(out.cell_id)
            if out.metrics is not None:
                self.tables[out.cell_id] = (out.metrics, out.tracks)
            if out.ident_spec is not None:
                self.specs[out.cell_id] = out.ident_spec
