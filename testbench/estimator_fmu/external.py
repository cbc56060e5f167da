"""Estimator FMUs built elsewhere, run as methods of a campaign (``[estimator_fmus.<id>]``).

Campaign table (paths relative to the campaign file)::

    [estimator_fmus.simulink_pio]
    fmu = "fmus/pio_obs.fmu"        # required: FMI 2.0 or 3.0, Co-Simulation or Model Exchange
    signals = "pio_obs_map.toml"    # optional mapping file ([inputs] U, i, w; [outputs] Fx_hat)
    parameters = { "obs.Kp" = 0.1 } # optional start values by FMU variable name
    interface = "cs"                # optional: "cs" or "me" (default: Co-Simulation if it has it)
    solver = "cvode"                # optional: integrator of a Model Exchange FMU
    timeout_s = 30.0                # optional: seconds without a finished sample before it is stopped

The FMU estimates every wheel of every validation cell: per wheel and run (segment), a fresh
instance receives the cell's measured ``U`` [V], ``i`` [A], ``w`` [rad/s] of each sample,
advances one sample time, and its ``Fx_hat`` [N] is the estimate of that sample (for a
discrete FMU that steps at the sample time this is one ``update(U, i, w)``). These are the
measurements the built-in methods received; since no estimate feeds back into the plant or
the driver, the FMU runs on them after the lockstep loop, in a separate process
(:mod:`testbench.estimator_fmu.child`), so a native crash or a hang of the FMU fails that
method on that wheel and nothing else. Its trace columns are ``fx_<id>_<w>``; it is scored
and reported like the built-in methods.

:func:`read_estimator_fmus` validates the table before any cell runs; :func:`run_estimator_fmus`
runs the FMUs of one cell.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field

from ..lifeline import lifeline_env
from ..plant.inspection import SOLVERS
from ..schema import Table, existing_path, quantity

__all__ = ["EstimatorFmuSpec", "EstimatorFmuTable", "INPUTS", "OUTPUT", "read_estimator_fmus", "run_estimator_fmus"]

#: testbench signals an estimator FMU may take, and the one it must give
INPUTS = ("U", "i", "w")
OUTPUT = "Fx_hat"


@dataclass(frozen=True)
class EstimatorFmuSpec:
    """One ``[estimator_fmus.<id>]`` entry, validated (absolute paths; picklable).

    Attributes
    ----------
    id : str
        Method id in the run (trace columns ``fx_<id>_<w>``, metrics).
    fmu : str
        Path of the FMU.
    signals : str or None
        Mapping file; None: the FMU's variables ``U``, ``i``, ``w``, ``Fx_hat``.
    parameters : dict
        Start values by FMU variable name.
    interface : str
        ``"CoSimulation"`` or ``"ModelExchange"``.
    solver : str
        Integrator of a Model Exchange FMU.
    timeout_s : float
        Seconds without a finished sample after which the FMU's process is stopped (before a
        job's first sample at least ``STARTUP_S``, 30 s: start-up and instantiation).
    rtol : float or None
        Relative tolerance [-]: of CVODE for a Model Exchange FMU (None: 1e-6), handed to a
        Co-Simulation FMU's own integrator (None: the tolerance its default experiment
        declares, as fmpy passes it; none when it declares none).
    """

    id: str
    fmu: str
    signals: str | None = None
    parameters: dict[str, Any] = field(default_factory=dict)
    interface: str = "CoSimulation"
    solver: str = "cvode"
    timeout_s: float = 30.0
    rtol: float | None = None

    def resolved(self) -> dict[str, Any]:
        """The entry as written to the run's ``config.toml`` (absolute paths)."""
        out = {k: v for k, v in asdict(self).items() if k != "id" and v not in (None, {})}
        out["interface"] = "cs" if self.interface == "CoSimulation" else "me"
        return out


# --------------------------------------------------------------------------- validation
class EstimatorFmuTable(Table):
    """One ``[estimator_fmus.<id>]`` table (paths relative to the campaign file, read as absolute
    ones; the id is checked with the campaign's other method ids, ``ConfigFile``)."""

    fmu: Annotated[str, existing_path("FMU file")] = Field(..., description="the FMU file")
    signals: Annotated[str, existing_path("mapping file")] | None = Field(None, description="the signal mapping file")
    parameters: dict[str, Any] = Field({}, description="of FMU variable = value")
    interface: Literal["cs", "me"] | None = None
    solver: Literal[SOLVERS] = Field("cvode", description="the integrator of a Model Exchange FMU")  # type: ignore[valid-type]
    timeout_s: float = quantity(30.0, unit="s", gt=0, help="without a finished sample, the FMU is stopped")
    rtol: float | None = quantity(None, gt=0, lt=1, help="a relative tolerance, e.g. 1e-8")


def read_estimator_fmus(
    tables: Mapping[str, EstimatorFmuTable], where: str, problems: list[str]
) -> dict[str, EstimatorFmuSpec]:
    """The ``[estimator_fmus.<id>]`` tables, checked by the campaign file's declaration
    (:class:`testbench.campaign.config_tables.ConfigFile`), against their FMUs; every problem is
    appended to ``problems`` (one line each, ``where`` the campaign file and the key)."""
    out = {}
    for ident, table in tables.items():
        interface = {"cs": "CoSimulation", "me": "ModelExchange", None: ""}[table.interface]
        spec = EstimatorFmuSpec(ident, interface=interface, **table.model_dump(exclude={"interface"}))
        kind = _check_fmu(spec, f"{where} [estimator_fmus.{ident}]", problems)
        if kind is not None:
            out[ident] = replace(spec, interface=kind)
    return out


def _check_fmu(spec: EstimatorFmuSpec, key: str, problems: list[str]) -> str | None:
    """The FMU against the table: file, interface, binary, signal map, parameters; the
    interface to use, or None after appending the problem."""
    from ..plant import FMUFileError, MappingError, ParameterError, PlantError
    from ..plant.fmu_file import choose_interface, read_fmu_description, require_binary
    from ..plant.parameters import validate_start_values

    path = Path(spec.fmu)
    try:
        md = read_fmu_description(path)
        kind = spec.interface or ("CoSimulation" if md.coSimulation is not None else None)
        kind = choose_interface(md, kind, path)
        require_binary(path, md, md.coSimulation if kind == "CoSimulation" else md.modelExchange)
        smap = signal_map(spec.signals, md)
        validate_start_values(md, spec.parameters, f"FMU {path.name}")
        _check_inputs(md, smap, spec.parameters)
    except (OSError, FMUFileError, MappingError, ParameterError, PlantError, ValueError) as exc:
        problems.append(f"{key}: " + " ".join(str(exc).split()))
        return None
    return kind


def signal_map(signals: str | None, md: Any) -> Any:
    """The estimator's signal map: the mapping file, or the FMU's ``U``, ``i``, ``w``,
    ``Fx_hat``; checked against the FMU (MappingError listing every problem)."""
    from ..plant.signal_map import MappingError, SignalBinding, SignalMap, load_mapping, resolve

    if signals is None:
        names = {v.name: v for v in md.modelVariables}
        ins = tuple(SignalBinding(s, s) for s in INPUTS if s in names and names[s].causality == "input")
        if OUTPUT not in names:
            raise MappingError(
                f"the FMU has no variable {OUTPUT!r}; give signals = a mapping "
                f'file with [outputs] {OUTPUT} = "<its force output>"'
            )
        smap = SignalMap(ins, (SignalBinding(OUTPUT, OUTPUT),), None, "U, i, w, Fx_hat by name")
    else:
        smap = load_mapping(signals, (INPUTS, (OUTPUT,)), "an estimator FMU")
        if OUTPUT not in smap.output_signals:
            raise MappingError(f'{signals}: an estimator FMU\'s map binds its force: [outputs] {OUTPUT} = "..."')
    if not smap.inputs:
        raise MappingError(f"no input of the FMU is mapped to {', '.join(INPUTS)}")
    resolve(smap, md)
    return smap


def _check_inputs(md: Any, smap: Any, parameters: Mapping[str, Any]) -> None:
    """Every input of the FMU without a start value is fed: mapped (a whole variable, or
    elements ``u[1]`` of an FMI 3 array) or given a value in ``parameters``. An input with a
    start value keeps it when nothing feeds it (was: every input had to be fed, so an FMU with
    a Binary input could not be used at all, and an array mapped element by element was
    "fed by nothing")."""
    from ..plant.signal_map import MappingError

    fed = {b.variable.partition("[")[0] for b in smap.inputs} | set(parameters)
    loose = [v.name for v in md.modelVariables if v.causality == "input" and v.name not in fed and v.start is None]
    if loose:
        raise MappingError(
            f"FMU input(s) {', '.join(loose)} are fed by nothing and have no "
            f"start value: map them to {', '.join(INPUTS)} in the signals file, "
            "or give them a value in parameters"
        )


# ------------------------------------------------------------------------------ running
def run_estimator_fmus(
    specs: Mapping[str, EstimatorFmuSpec], traces: Any, wheels: Sequence[str], dt: float
) -> dict[str, str]:
    """Run every estimator FMU of a validation cell on its recorded measurements.

    Adds the columns ``fx_<id>_<w>`` to ``traces`` (NaN where the FMU failed) and returns the
    failures as ``{"<id>/<wheel>": message}`` (the first per wheel). The FMUs run one wheel
    after the other in a child process; a process that dies or hangs fails the FMU on the
    wheel it was on, and the remaining (FMU, wheel) pairs go on in a new process.
    """
    if not specs:
        return {}
    ids = list(specs)
    seg = traces["segment"].to_numpy()
    starts = np.flatnonzero(np.r_[True, seg[1:] != seg[:-1]])
    inputs = np.stack([traces[[f"{s}_{w}" for s in INPUTS]].to_numpy(dtype=float).T for w in wheels])  # (wheels, 3, N)
    t = traces["t"].to_numpy(dtype=float)
    jobs = [(f, w) for f in range(len(ids)) for w in range(len(wheels))]
    with tempfile.TemporaryDirectory(prefix="fxbench-estfmu-") as tmp:
        work = Path(tmp)
        for name, arr in (("inputs", inputs), ("starts", starts), ("t", t)):
            np.save(work / f"{name}.npy", arr)
        out = np.lib.format.open_memmap(work / "out.npy", "w+", np.float64, (len(ids), len(wheels), t.size))
        out[:] = math.nan
        done = np.lib.format.open_memmap(work / "done.npy", "w+", np.int64, (len(ids), len(wheels)))
        done[:] = -1  # -1 not started; k >= 0 samples finished
        failures = _supervise_jobs(work, [specs[i] for i in ids], jobs, dt, list(wheels), done)
        est = np.array(out)
    for f, ident in enumerate(ids):
        for k, w in enumerate(wheels):
            traces[f"fx_{ident}_{w}"] = est[f, k]
    return {f"{ids[f]}/{wheels[k]}": msg for (f, k), msg in failures.items()}


def _supervise_jobs(
    work: Path,
    specs: list[EstimatorFmuSpec],
    jobs: list[tuple[int, int]],
    dt: float,
    wheels: list[str],
    done: np.ndarray,
) -> dict[tuple[int, int], str]:
    """Run the jobs (FMU index, wheel index) in child processes until all are done."""
    n = int(np.load(work / "t.npy", mmap_mode="r").shape[0])
    t = np.load(work / "t.npy")
    starts = np.load(work / "starts.npy")
    failures: dict[tuple[int, int], str] = {}
    while jobs:
        job = {"specs": [asdict(s) for s in specs], "dt": dt, "jobs": jobs, "wheels": wheels}
        (work / "job.json").write_text(json.dumps(job))
        why = _run_child(work, jobs, [s.timeout_s for s in specs], done)
        failures.update(_read_failures(work))
        if why is None:
            break
        current = _current(jobs, done)
        k = max(int(done[current]), 0)
        where = (
            f"at t = {t[k]:.3f} s (run {int(np.searchsorted(starts, k, 'right'))})"
            if k < n
            else "after its last sample"
        )
        failures.setdefault(current, f"{why} {where}")
        jobs = jobs[jobs.index(current) + 1 :]
    return failures


def _current(jobs: list[tuple[int, int]], done: np.ndarray) -> tuple[int, int]:
    """The job the child is on: the last one it started."""
    started = [j for j in jobs if done[j] >= 0]
    return started[-1] if started else jobs[0]


#: seconds a job may take to its first finished sample (the child's start-up, the FMU's
#: extraction and instantiation) when its ``timeout_s`` is shorter [s]
STARTUP_S = 30.0


def _run_child(work: Path, jobs: list[tuple[int, int]], timeouts: list[float], done: np.ndarray) -> str | None:
    """Run the child on ``work`` until it exits; None when it finished normally, else why not
    (it is stopped when the job it is on finishes no sample for that FMU's ``timeout_s``; before
    its first sample, for at least :data:`STARTUP_S`)."""
    cmd = [sys.executable, "-m", "testbench.estimator_fmu.child", str(work)]
    tmp = work / "tmp"  # the FMU's extracted folder goes here: removed with work, after any end
    tmp.mkdir(exist_ok=True)
    env = {**os.environ, "TMPDIR": str(tmp), **lifeline_env()}
    with open(work / "child.log", "wb") as log:
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env)
        last, since = done.copy(), time.monotonic()
        while True:
            try:
                code = proc.wait(timeout=0.05)
                break
            except subprocess.TimeoutExpired:
                pass
            current = _current(jobs, done)
            timeout_s = timeouts[current[0]]
            # before the job's first finished sample the child may still be starting (Python,
            # its imports, extracting and instantiating the FMU): at least STARTUP_S for that
            limit = timeout_s if done[current] > 0 else max(timeout_s, STARTUP_S)
            if not np.array_equal(done, last):
                last, since = done.copy(), time.monotonic()
            elif time.monotonic() - since > limit:
                proc.kill()
                proc.wait()
                return f"the estimator FMU made no progress for {limit:g} s (stopped)"
    if code == 0 and (work / "finished").is_file():
        return None
    if code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        return f"the estimator FMU crashed the process running it ({name})"
    tail = (work / "child.log").read_text(errors="replace").strip().splitlines()[-1:]
    return f"the process running the estimator FMU exited with status {code}" + (
        f" ({tail[0].strip()})" if tail else ""
    )


def _read_failures(work: Path) -> dict[tuple[int, int], str]:
    """The failures the child wrote (one JSON line each), removed once read."""
    p = work / "failures.jsonl"
    if not p.is_file():
        return {}
    lines = p.read_text(encoding="utf-8").splitlines()
    p.unlink()
    out = {}
    for line in lines:
        try:
            f, w, msg = json.loads(line)
        except (ValueError, TypeError):  # a line cut short by a crash
            continue
        out[(int(f), int(w))] = msg
    return out
