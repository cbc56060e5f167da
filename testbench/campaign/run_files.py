"""What a campaign writes into its run directory beside the cells: ``config.toml``, the
tables of the done cells (metrics.csv/.parquet, identification.parquet) and ``metadata.json``
(the plan while the cells run, the record of the run at the end).
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.metadata
import platform
import subprocess
import time
from pathlib import Path
from typing import Any

import pandas as pd

from ..rundir import (
    CELL_METRICS_FILE,
    METADATA_FILE,
    TUNING_FILE,
    RunDirError,
    RunMetadata,
    atomic_write_text,
    cell_dir,
    read_json,
    read_metadata,
    read_parquet,
    read_status,
    read_tuning,
    write_csv,
    write_json,
    write_parquet,
)
from ..sim.metrics import TABLE_COLUMNS
from .cell_task import CellTask
from .cells import metrics_of
from .config import CampaignConfig
from .identification import tuning_record
from .methods import method_display
from .plugins import provenance as plugin_provenance

__all__ = ["TUNING_PROCEDURE", "write_config", "write_plan", "write_tables", "run_metadata"]

TUNING_PROCEDURE = (
    "hold-out tuning on identification data only: every method's knobs are searched over their "
    "ranges ([tuning.space.<method>], shared knobs alike for every method) by the same seeded "
    "tuner (Sobol start, compass refinement) with the same budget of evaluations "
    "([tuning].budget); each point is fitted on all identification runs but the last (the "
    "identifier sees the measured force), then run as in validation on the last run (no force "
    "given) and scored by [tuning].metric against that run's measured force; the lowest score "
    "wins (ties: the first tried), and its fit is the one validated. Validation runs are never used."
)


def _versions() -> dict[str, str | None]:
    out: dict[str, str | None] = {"python": platform.python_version(), "platform": platform.platform()}
    for dist in (
        "fxbench",
        "numpy",
        "scipy",
        "pandas",
        "pyarrow",
        "fmpy",
        "casadi",
        "pymoca",
        "dask",
        "distributed",
        "tqdm",
    ):
        try:
            out[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            out[dist] = None
    return out


def _git() -> dict[str, Any]:
    root = Path(__file__).resolve().parents[2]
    try:
        commit = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10
        )
        if commit.returncode != 0:
            return {"commit": None, "dirty": None}
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=10,
        )
        return {"commit": commit.stdout.strip(), "dirty": bool(dirty.stdout.strip())}
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}


def write_tables(
    run_dir: Path,
    cfg: CampaignConfig,
    tasks: dict[str, CellTask],
    known: dict[str, tuple[pd.DataFrame, Any]] | None = None,
) -> dict[str, Any]:
    """metrics.csv/.parquet and identification.parquet from the done cells: the rows and tracks
    ``known`` from the outcomes of this run (:attr:`CellScheduler.tables`), the others (cells
    finished in an earlier run) computed from their saved files."""
    known = known or {}
    frames, tracks = [], []
    states = {}
    for cid, task in tasks.items():
        d = cell_dir(run_dir, cid)
        st = read_status(run_dir, cid)
        states[cid] = st.state if st else "missing"
        if not st or st.state != "done":
            continue
        if cid in known:
            rows, tr = known[cid]
        elif (d / CELL_METRICS_FILE).is_file():  # stored by the cell (verified on resume)
            rows = read_parquet(d / CELL_METRICS_FILE)
            tr = read_parquet(d / "eigenvalues.parquet") if task.kind in ("identification", "tracking") else None
        elif task.kind == "validation":
            rows, tr = metrics_of(task, read_parquet(d / "traces.parquet"), None), None
        else:
            tr = read_parquet(d / "eigenvalues.parquet")
            rows = metrics_of(task, None, tr)
        frames.append(rows)
        if task.kind in ("identification", "tracking"):
            tracks.append(tr)
    metrics = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(columns=list(TABLE_COLUMNS))
    write_csv(run_dir / "metrics.csv", metrics)
    write_parquet(run_dir / "metrics.parquet", metrics)
    if tracks:
        write_parquet(run_dir / "identification.parquet", pd.concat(tracks, ignore_index=True), float_dictionary=False)
    return states


def _variant_parameters(tasks: dict[str, CellTask]) -> dict[str, dict[str, Any]]:
    """variant -> plant -> scenario -> the FMU parameters its plant ran with (beyond the FMU's
    start values) and the EDWM parameters they amount to (the plant's truth)."""
    out: dict[str, dict[str, Any]] = {}
    for t in tasks.values():
        per = out.setdefault(t.variant, {}).setdefault(t.scenario.plant, {})
        if t.scenario.name not in per:
            per[t.scenario.name] = {"fmu_parameters": t.plant_parameters, "edwm": dataclasses.asdict(t.truth)}
    return out


def run_metadata(
    cfg: CampaignConfig,
    fmus: dict,
    tasks: dict[str, CellTask],
    run_dir: Path,
    start: float,
    state: str,
    executor: str,
    jobs: int,
) -> RunMetadata:
    """The run's ``metadata.json`` record (``cells`` not filled: the caller's)."""
    hyper = {}
    for cid, task in tasks.items():
        p = cell_dir(run_dir, cid) / TUNING_FILE
        if task.kind == "identification" and p.exists():
            tun = read_tuning(run_dir, cid).methods
            hyper[task.cell_id[len(task.scenario.name) + 2 :]] = {  # the id without its manoeuvre
                m: {
                    "chosen": t.chosen,
                    "score": t.chosen_score,
                    "scores": t.scores,
                    "points": len(t.points),
                    "quality": None if t.quality is None else t.quality.to_json(),
                    **tuning_record(t.to_json()),
                }
                for m, t in tun.items()
            }
    meta_path = run_dir / METADATA_FILE
    previous = read_json(meta_path) if meta_path.exists() else {}
    return RunMetadata(
        **{
            "fxbench": "fxbench run",
            "config_name": cfg.name,
            "quick": cfg.quick,
            "state": state,
            "versions": _versions(),
            "git": _git(),
            "fmus": fmus,
            "seeds": {"campaign": cfg.seed, **{cid: t.seed for cid, t in tasks.items()}},
            "methods": list(cfg.all_methods),
            **method_display(cfg.all_methods),
            "estimator_fmus": {
                k: {"fmu": v.fmu, "fmu_sha256": hashlib.sha256(Path(v.fmu).read_bytes()).hexdigest()}
                for k, v in cfg.estimator_fmus.items()
            },
            "estimators": {k: plugin_provenance(v) for k, v in cfg.plugins.items()},
            "cases": [c.name for c in cfg.cases],
            "variants": _variant_parameters(tasks),
            "repeats": cfg.repeats,
            "disturbance": {
                "level": cfg.cases[0].level if cfg.cases else None,
                "interference": vars(cfg.cases[0].interference) if cfg.cases else None,
            },
            "tuning": {
                "procedure": TUNING_PROCEDURE,
                "budget": cfg.tuning_budget,
                "space": cfg.spaces,
                "metric": cfg.tuning_metric,
                "reference": "measured force of the held-out run",
                "chosen": hyper,
            },
            "config": cfg.raw,
            "executor": {"kind": executor, "jobs": jobs},
            "runs": previous.get("runs", [])
            + [
                {
                    "start": time.strftime("%Y-%m-%dT%H:%M:%S", time.localtime(start)),
                    "end": time.strftime("%Y-%m-%dT%H:%M:%S"),
                    "wall_time_s": time.time() - start,
                    "state": state,
                }
            ],
            "start_time": previous.get("start_time", time.strftime("%Y-%m-%dT%H:%M:%S", time.localtime(start))),
            "end_time": time.strftime("%Y-%m-%dT%H:%M:%S"),
            "wall_time_s": sum(r["wall_time_s"] for r in previous.get("runs", [])) + time.time() - start,
        }
    )


def write_config(run_dir: Path, cfg: CampaignConfig) -> None:
    import tomli_w

    atomic_write_text(run_dir / "config.toml", tomli_w.dumps(cfg.raw))


def write_plan(run_dir: Path, tasks: dict[str, CellTask], done: set[str]) -> None:
    """``metadata.json`` while the cells run: state ``"running"`` and every planned cell
    (``"pending"`` or ``"done"``), so that a reader of an unfinished run (killed, still
    running) knows which cells are missing. The record of earlier runs (resume) is kept."""
    try:
        previous = read_metadata(run_dir) or RunMetadata()
    except RunDirError:
        previous = RunMetadata()
    plan = {cid: "done" if cid in done else "pending" for cid in tasks}
    write_json(run_dir / METADATA_FILE, dataclasses.replace(previous, state="running", cells=plan).to_json())
