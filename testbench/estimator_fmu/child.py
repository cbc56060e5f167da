"""The process that steps estimator FMUs for :mod:`testbench.estimator_fmu.external`.

``python -m testbench.estimator_fmu.child WORKDIR`` reads ``job.json`` (the FMUs' table
entries, the sample time, the (FMU, wheel) jobs to run in order), ``inputs.npy`` (wheels x
[U, i, w] x samples), ``starts.npy`` (first sample of every run) and ``t.npy`` (time of every
sample [s]). It writes the estimates into ``out.npy`` and the samples finished per job into
``done.npy`` (both memory-mapped, so the parent sees how far it got if this process dies),
each failure as one line of ``failures.jsonl`` as soon as it happens, and the file
``finished`` at the end. Per job and run a fresh instance is reset at t = 0; a failing step or
a non-finite estimate ends that run for that wheel (NaN from there) and the next run starts
afresh, as for a built-in method in the lockstep loop.
"""

from __future__ import annotations

import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class _Timeline:
    """The samples every job steps through: ``bounds`` (first sample of each run, then the
    sample count), the step ``dt`` [s] and the time ``t`` [s] of every sample."""

    bounds: list[int]
    dt: float
    t: np.ndarray


class _Job:
    """One FMU on one wheel: its instance, the wheel's measurements and the output rows."""

    def __init__(self, fmu, u: np.ndarray, est: np.ndarray, done: np.ndarray, at: tuple) -> None:
        self.fmu, self.u, self.est, self.done, self.at = fmu, u, est, done, at
        names = list(fmu.input_names)
        self.order = [(c, names.index(s)) for c, s in enumerate(("U", "i", "w")) if s in names]
        self.buf = np.zeros(len(names))

    def run(self, a: int, b: int, timeline: _Timeline, run: int) -> str | None:
        """Samples a..b-1 (one run) from a fresh instance; the failure, or None."""
        dt, t = timeline.dt, timeline.t
        try:
            self.fmu.reset(0.0)
        except Exception as exc:
            return f"could not start run {run}: {type(exc).__name__}: {exc}"
        for j in range(a, b):
            for c, pos in self.order:
                self.buf[pos] = self.u[c, j]
            try:
                self.fmu.set_input_array(self.buf)
                self.fmu.advance(dt)
                fx = float(self.fmu.output_array()[0])
            except Exception as exc:
                return f"{type(exc).__name__}: {exc} at t = {t[j]:.3f} s (run {run})"
            if not math.isfinite(fx):
                return f"non-finite Fx estimate ({fx!r}) at t = {t[j]:.3f} s (run {run})"
            self.est[j] = fx
            self.done[self.at] = j + 1
        return None


def _open(spec, wheel: str):
    from testbench.plant import Plant
    from testbench.plant.fmu_file import read_fmu_description

    from .external import signal_map

    md = read_fmu_description(spec.fmu)
    smap = signal_map(spec.signals, md)
    return Plant.from_fmu(
        spec.fmu,
        signals=smap,
        parameters=spec.parameters,
        solver=spec.solver,
        interface=spec.interface,
        instance_name=f"{spec.id}_{wheel}",
        rtol=tolerance(spec, md),
    )


def tolerance(spec, md) -> float | None:
    """The relative tolerance the FMU runs at: the table's ``rtol``; else, in Co-Simulation,
    the tolerance of the FMU's default experiment (as fmpy passes it: three OpenModelica FMUs
    were 2e-4 to 8e-4 off fmpy's results without it); else None (CVODE's 1e-6 in Model
    Exchange, the FMU's own choice in Co-Simulation)."""
    if spec.rtol is not None:
        return float(spec.rtol)
    de = getattr(md, "defaultExperiment", None)
    tol = getattr(de, "tolerance", None) if de is not None else None
    if spec.interface == "CoSimulation" and tol not in (None, ""):
        try:
            value = float(tol)
        except ValueError:
            return None
        return value if 0.0 < value < 1.0 else None
    return None


def main(work: Path) -> int:
    from ..lifeline import die_with_parent_from_env
    from .external import EstimatorFmuSpec

    die_with_parent_from_env()

    job = json.loads((work / "job.json").read_text())
    specs = [EstimatorFmuSpec(**s) for s in job["specs"]]
    inputs = np.load(work / "inputs.npy")
    starts = [int(s) for s in np.load(work / "starts.npy")]
    t = np.load(work / "t.npy")
    out = np.load(work / "out.npy", mmap_mode="r+")
    done = np.load(work / "done.npy", mmap_mode="r+")
    timeline = _Timeline(starts + [t.size], float(job["dt"]), t)
    with open(work / "failures.jsonl", "a", encoding="utf-8") as log:
        for f, k in job["jobs"]:
            done[f, k] = 0
            first = _run_job(specs[f], job["wheels"][k], inputs[k], out[f, k], done, (f, k), timeline)
            done[f, k] = t.size
            if first is not None:  # written at once: it survives a crash of a later job
                log.write(json.dumps([f, k, first]) + "\n")
                log.flush()
    out.flush()
    done.flush()
    (work / "finished").write_text("")
    return 0


def _run_job(
    spec,
    wheel: str,
    u: np.ndarray,
    est: np.ndarray,
    done: np.ndarray,
    at: tuple,
    timeline: _Timeline,
) -> str | None:
    """Every run of one FMU on one wheel; the first failure, or None."""
    try:
        fmu = _open(spec, wheel)
    except Exception as exc:
        return f"could not be loaded: {type(exc).__name__}: {exc}"
    first = None
    try:
        runner = _Job(fmu, u, est, done, at)
        bounds = timeline.bounds
        for r in range(len(bounds) - 1):
            why = runner.run(bounds[r], bounds[r + 1], timeline, r + 1)
            first = first or why
            done[at] = bounds[r + 1]
    finally:
        fmu.close()
    return first


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1])))
