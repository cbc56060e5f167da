"""``run_campaign``: cells of a campaign, scheduled on an executor, written to a run directory.

Order: the identification cell of each disturbance case first (dynamometer runs with measured
Fx, hyperparameter tuning, identification); as soon as it is done, the validation cells of the
same case (every manoeuvre) are submitted with what it fitted. A failed identification cell
fails the validation cells of its case (recorded with the reason); any other failure stays in
its cell.

Cells: every scenario x disturbance case x plant variant x repeat (``[campaign] variants``,
``repeats``; the
deviated plant runs with the parameters of ``[variants.deviated]``, the methods are still given
the nominal ones).

Seeds: every cell of a manoeuvre uses ``SeedSequence([campaign seed, scenario seed])`` in
repeat 0 (the seed of a campaign without repeats) and ``SeedSequence([campaign seed, scenario
seed, r])`` in repeat r > 0, so the three cases of a manoeuvre in one repeat drive the same
trajectory (same PRBS, same driver) and differ only in the disturbance added to the
measurements (its streams are keyed by the case and the channel), both plant variants get the
same seeds, and every repeat has its own disturbance realisations, excitation sequences and
interference, with its own identification and tuning.

What the run directory holds beside the cells (config.toml, the tables, metadata.json) is
written by :mod:`testbench.campaign.run_files`.
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import os
import shutil
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from estimators.edwm import EDWMParams

from ..rundir import (
    METADATA_FILE,
    TUNING_FILE,
    cell_dir,
    keeps_traces,
    new_run_dir,
    read_parquet,
    read_status,
    read_tuning,
    run_dir_lock,
    write_json,
)
from ..scenarios import Scenario
from ..sim.disturbances import DisturbanceCase
from .cell_task import CellTask, cell_id_of
from .cells import NUMERIC_THREADS, ident_spec_of, numeric_threads, replay_training, training_hash
from .config import CampaignConfig, ConfigError, load_config
from .executors import make_executor
from .methods import nominal_params, start_values, variant_parameters
from .preflight import PreflightError, check_config, check_plants, check_tasks
from .progress import CellProgress
from .resume import check_same_campaign, verify_finished
from .run_files import run_metadata, write_config, write_plan, write_tables
from .scheduler import CellScheduler

__all__ = ["CampaignError", "CampaignInterrupted", "run_campaign", "cell_seed"]


class CampaignError(RuntimeError):
    """The campaign cannot start (missing FMU, unreadable run directory, ...)."""


class CampaignInterrupted(KeyboardInterrupt):
    """Ctrl-C during a campaign; finished cells are kept in :attr:`run_dir`."""

    def __init__(self, run_dir: Path) -> None:
        super().__init__(str(run_dir))
        self.run_dir = run_dir


def cell_seed(campaign_seed: int, scenario_seed: int, repeat: int = 0) -> int:
    """Seed of the cells of one manoeuvre in one repeat (see the module docstring): repeat 0
    has the seed of a campaign without repeats, repeat r > 0 ``SeedSequence([campaign seed,
    scenario seed, r])``."""
    entropy = [int(campaign_seed), int(scenario_seed)] + ([int(repeat)] if repeat else [])
    return int(np.random.SeedSequence(entropy).generate_state(1)[0])


def _resolve_fmus(cfg: CampaignConfig) -> dict[str, dict[str, Any]]:
    from ..exporter import FmuFileError, ensure_fmu, fmu_source_hash

    plants = sorted({cfg.identification.plant, *(s.plant for s in cfg.manoeuvres)})
    out = {}
    for name in plants:
        override = cfg.plants.get(name)
        if override is not None:
            path = Path(override["fmu"])
            if not path.is_file():
                raise CampaignError(f"plant {name}: FMU file {str(path)!r} does not exist")
            signals = override.get("signals")
        else:
            try:
                path = Path(ensure_fmu(name))
            except Exception as exc:
                raise CampaignError(f"cannot build the {name} FMU: {exc}") from exc
            signals = None
        try:
            src_hash = fmu_source_hash(path)
        except FmuFileError:  # not a zip: the plant reports it when the cell loads it
            src_hash = None
        out[name] = {
            "path": str(path),
            "signals": signals,
            "modelica_sha256": src_hash,
            "fmu_sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
        }
    return out


class _TaskFactory:
    """The cells of a campaign as tasks: scenario x case x plant variant, with what each needs
    (FMU, seeds, the nominal parameters the methods get, the parameters the plant runs with)."""

    def __init__(self, cfg: CampaignConfig, fmus: dict[str, dict[str, Any]]) -> None:
        self.cfg, self.fmus = cfg, fmus
        self._params: dict[tuple, EDWMParams] = {}
        self._check_variant_parameters()

    def _check_variant_parameters(self) -> None:
        """Every parameter a variant changes must be a parameter of one of the campaign's plants."""
        known: set[str] = set()
        for scen in (self.cfg.identification, *self.cfg.manoeuvres):
            known |= set(start_values(self.fmus[scen.plant]["path"])) | set(scen.plant_parameters)
        for variant, factors in self.cfg.variant_factors.items():
            for name in factors:
                if name not in known:
                    close = difflib.get_close_matches(name, sorted(known), n=3)
                    raise CampaignError(
                        f"[variants.{variant}].{name}: no plant of this campaign has a parameter "
                        f"{name!r}" + (f"; did you mean {close}?" if close else "")
                    )

    def cell_id(self, scen: Scenario, case: DisturbanceCase, variant: str, repeat: int) -> str:
        return cell_id_of(
            scen.name,
            case.name,
            variant if len(self.cfg.variants) > 1 else None,
            repeat if self.cfg.repeats > 1 else None,
        )

    def edwm(self, scen: Scenario, parameters: dict[str, float]) -> EDWMParams:
        """EDWM parameters of ``scen``'s plant FMU with these parameter values (cached)."""
        key = (scen.plant, tuple(sorted(parameters.items())))
        if key not in self._params:
            try:
                self._params[key] = nominal_params(self.fmus[scen.plant]["path"], parameters)
            except ValueError as exc:
                raise CampaignError(str(exc)) from None
        return self._params[key]

    def task(self, scen: Scenario, case: DisturbanceCase, variant: str, repeat: int) -> CellTask:
        cfg, fmu = self.cfg, self.fmus[scen.plant]
        plant_params = variant_parameters(fmu["path"], scen.plant_parameters, cfg.variant_factors.get(variant, {}))
        ident = scen.kind == "identification"
        return CellTask(
            cell_id=self.cell_id(scen, case, variant, repeat),
            scenario=scen,
            case=case,
            methods=cfg.methods,
            seed=cell_seed(cfg.seed, scen.seed, repeat),
            fmu_path=fmu["path"],
            signals=fmu["signals"],
            repeat=repeat,
            solver=cfg.solver,
            params=self.edwm(scen, scen.plant_parameters),
            spaces={m: cfg.tuning_spec(m) for m in cfg.methods} if ident else {},
            tuning_budget=cfg.tuning_budget,
            tuning_metric=cfg.tuning_metric,
            variant=variant,
            plant_parameters=plant_params,
            true_params=self.edwm(scen, plant_params),
            estimator_fmus={} if ident else cfg.estimator_fmus,
            plugins=cfg.plugins,
            keep_traces=keeps_traces(cfg.traces, repeat),
            trace_precision=cfg.trace_precision,
        )


def _tasks(cfg: CampaignConfig, fmus: dict[str, dict[str, Any]]) -> tuple[dict[str, CellTask], dict[str, list[str]]]:
    """Every cell (per variant, repeat and case, the identification cell first, then the
    validation cells that need it) and what each depends on."""
    make = _TaskFactory(cfg, fmus)
    tasks: dict[str, CellTask] = {}
    depends: dict[str, list[str]] = {}
    for variant in cfg.variants:
        for repeat in range(cfg.repeats):
            for case in cfg.cases:
                ident = make.task(cfg.identification, case, variant, repeat)
                tasks[ident.cell_id], depends[ident.cell_id] = ident, []
                for scen in cfg.manoeuvres:
                    t = make.task(scen, case, variant, repeat)
                    tasks[t.cell_id], depends[t.cell_id] = t, [ident.cell_id]
                for scen in cfg.tracking if variant == cfg.variants[0] else ():  # first variant only
                    t = make.task(scen, case, variant, repeat)
                    tasks[t.cell_id], depends[t.cell_id] = t, [ident.cell_id]
    return tasks, depends


def _spec_from_files(task: CellTask, run_dir: Path) -> dict[str, Any]:
    """``ident_spec`` of an identification cell finished earlier (resume), from its saved
    traces (or, when it kept none, its training data simulated again) and tuning record.

    Raises
    ------
    CampaignError
        The training data cannot be simulated again, or differ from the ones the cell recorded.
    """
    d = cell_dir(run_dir, task.cell_id)
    kept = d / "traces.parquet"
    if kept.is_file():
        traces = read_parquet(kept)
    else:  # [campaign] traces: simulated again, checked against the recorded content hash
        try:
            traces = replay_training(task)
        except Exception as exc:  # the plant or an FMU failed: the cell runs again, and says why
            raise CampaignError(f"cannot simulate its training data again ({type(exc).__name__}: {exc})") from exc
        status = read_status(run_dir, task.cell_id)
        recorded = None if status is None else status.training_hash
        if training_hash(traces) != recorded:
            raise CampaignError(
                "its training data simulated again differ from the ones it recorded (training_hash in status.json)"
            )
    tuning = read_tuning(run_dir, task.cell_id).methods
    missing = [m for m in task.methods if m not in tuning]
    if missing:
        raise CampaignError(f"{d / TUNING_FILE}: no entry for method(s) {missing}")
    failed = {m: "every tuning point failed (see tuning.json)" for m in task.methods if tuning[m].chosen is None}
    return ident_spec_of(traces, {m: tuning[m] for m in task.methods}, failed)


def _kept_specs(
    run_dir: Path, tasks: dict[str, CellTask], depends: dict[str, list[str]], done: set[str]
) -> dict[str, dict[str, Any]]:
    """``ident_spec`` of every kept identification cell a cell still to run depends on; one
    whose training data cannot be had again (:func:`_spec_from_files`) leaves ``done`` and runs
    again, with a line on stderr."""
    needed = {dep for cid in tasks if cid not in done for dep in depends[cid]}
    specs = {}
    for cid in [c for c in tasks if c in done and c in needed]:
        try:
            specs[cid] = _spec_from_files(tasks[cid], run_dir)
        except CampaignError as exc:
            print(f"fxbench run: cell {cid} of {run_dir}: {exc}; it runs again", file=sys.stderr)
            done.discard(cid)
    return specs


def run_campaign(
    cfg: CampaignConfig | None,
    reports_dir: Path | str = Path("reports"),
    jobs: int | None = None,
    scheduler: str | None = None,
    resume: Path | str | None = None,
    progress: bool = True,
) -> Path:
    """Run (or resume) a campaign and return its run directory.

    Parameters
    ----------
    cfg : CampaignConfig or None
        The configuration; with ``resume`` and None, the run directory's ``config.toml``.
    reports_dir : Path
        Parent of new run directories.
    jobs : int, optional
        Local worker processes (default: the machine's cores; 1 is one worker process too,
        unless ``FXBENCH_CELLS_IN_PROCESS=1``: then in this process).
    scheduler : str, optional
        Address of a dask.distributed scheduler; cells are submitted there instead.
    resume : Path, optional
        Run directory of an interrupted run: its finished cells are kept, the rest are run.
    progress : bool
        Show a progress bar per cell on stderr.

    Raises
    ------
    CampaignError
        The campaign cannot start.
    CampaignInterrupted
        On Ctrl-C (finished cells are kept; resume with ``resume=run_dir``).

    The numeric libraries of this process run single-threaded throughout, as in a cell
    (:data:`testbench.campaign.cells.NUMERIC_THREADS`): the campaign's own numerics are tiny
    (the checks build every method's model once per tuning point), and idle BLAS threads
    spinning beside the workers cost them CPU (the checks took 0.36 s, 0.10 s single-threaded).
    """
    with numeric_threads(NUMERIC_THREADS):
        return _run_campaign(cfg, reports_dir, jobs, scheduler, resume, progress)


def _run_campaign(
    cfg: CampaignConfig | None,
    reports_dir: Path | str,
    jobs: int | None,
    scheduler: str | None,
    resume: Path | str | None,
    progress: bool,
) -> Path:
    """:func:`run_campaign`."""
    start = time.time()
    early = make_executor(1, scheduler) if scheduler else None  # fail before creating a run dir
    try:
        cfg = _config_for(cfg, resume)
        jobs = int(jobs) if jobs else (os.cpu_count() or 1)
        if jobs < 1:
            raise CampaignError(f"jobs must be >= 1, got {jobs}")
        # everything that can be checked is checked before a run directory is made
        try:
            check_config(cfg)
            fmus = _resolve_fmus(cfg)
            check_plants(cfg, fmus)
            tasks, depends = _tasks(cfg, fmus)
            if early is None and resume is None:
                # a new run runs every cell: its workers start (and warm up) now, while the
                # campaign checks the tasks and makes its run directory
                early = make_executor(min(jobs, len(tasks)), None)
                getattr(early, "start", lambda: None)()
            check_tasks(cfg, tasks)
        except PreflightError as exc:
            raise CampaignError(str(exc)) from None
        run_dir = _open_run_dir(cfg, reports_dir, resume)
        if resume is not None:
            try:
                check_same_campaign(run_dir, cfg.raw, tasks)
            except ValueError as exc:
                raise CampaignError(str(exc)) from None
        stale = run_dir_lock.stale(run_dir)
        if stale is not None:
            print(
                f"fxbench run: {run_dir / '.lock'} is stale (left by {stale}, a run that did not "
                "end; nobody holds it): taken over",
                file=sys.stderr,
            )
        lock = run_dir_lock(run_dir)
        lock.__enter__()
    except BaseException:
        if early is not None:
            early.shutdown(cancel=True)
        raise
    try:
        return _run_cells(cfg, run_dir, fmus, tasks, depends, jobs, early, progress, start)
    finally:
        lock.__exit__(None, None, None)


def _run_cells(
    cfg: CampaignConfig,
    run_dir: Path,
    fmus: dict[str, dict[str, Any]],
    tasks: dict[str, CellTask],
    depends: dict[str, list[str]],
    jobs: int,
    early: Any,
    progress: bool,
    start: float,
) -> Path:
    """The cells not yet done (damaged finished cells again), then the tables and metadata."""
    done, damaged = verify_finished(run_dir, tasks)
    for cid, why in damaged.items():
        print(f"fxbench run: cell {cid} of {run_dir} is damaged ({why}); it runs again", file=sys.stderr)
        shutil.rmtree(cell_dir(run_dir, cid))
    try:
        specs = _kept_specs(run_dir, tasks, depends, done)
    except BaseException:
        if early is not None:
            early.shutdown(cancel=True)
        raise
    write_plan(run_dir, tasks, done)
    todo = [cid for cid in tasks if cid not in done]
    executor = early or make_executor(min(jobs, max(1, len(todo))), None)
    bars = CellProgress({cid: t.total_samples() for cid, t in tasks.items()}, done, progress)
    sched = None
    try:
        sched = CellScheduler(tasks, depends, done, specs, executor, run_dir, bars)
        sched.run()
    except KeyboardInterrupt:
        executor.shutdown(cancel=True)
        bars.close()
        states = write_tables(run_dir, cfg, tasks, sched.tables if sched else None)
        meta = run_metadata(cfg, fmus, tasks, run_dir, start, "interrupted", executor.name, jobs)
        write_json(run_dir / METADATA_FILE, dataclasses.replace(meta, cells=states).to_json())
        raise CampaignInterrupted(run_dir) from None
    except BaseException:
        executor.shutdown(cancel=True)
        bars.close()
        raise
    executor.shutdown()
    bars.close()
    states = write_tables(run_dir, cfg, tasks, sched.tables)
    state = "done" if all(s == "done" for s in states.values()) else "failed"
    meta = run_metadata(cfg, fmus, tasks, run_dir, start, state, executor.name, jobs)
    write_json(run_dir / METADATA_FILE, dataclasses.replace(meta, cells=states).to_json())
    return run_dir


def _config_for(cfg: CampaignConfig | None, resume: Path | str | None) -> CampaignConfig:
    """The configuration to run: ``cfg``, or the one of the run directory to resume."""
    if resume is not None:
        run_dir = Path(resume)
        if not (run_dir / "config.toml").is_file():
            raise CampaignError(f"{run_dir} is not a run directory (no config.toml)")
        if cfg is None:
            try:
                cfg = load_config(run_dir / "config.toml")
            except ConfigError as exc:
                raise CampaignError(f"cannot resume {run_dir}: {exc}") from None
        return cfg
    if cfg is None:
        raise CampaignError("run_campaign needs a configuration (or resume=RUN_DIR)")
    return cfg


def _open_run_dir(cfg: CampaignConfig, reports_dir: Path | str, resume: Path | str | None) -> Path:
    """The run directory: the one to resume, or a new one with its config.toml written."""
    if resume is not None:
        return Path(resume)
    run_dir = new_run_dir(Path(reports_dir), cfg.name + ("-quick" if cfg.quick else ""))
    write_config(run_dir, cfg)
    return run_dir
