"""Plants on threads of one process: each thread steps its own instance (issue 22).

Two defects made a campaign cell on a multi-threaded Dask worker fail now and then
(``fmi3SetFloat64: invalid value reference 0``), crash, or fail to load its FMU:

* the FMI 3 ``DoStep`` closure did not hold one of the four flags whose addresses it passes,
  so every step wrote a zero into whatever Python object took the freed flag's memory (another
  plant's value reference buffer: reference 41 became 0);
* fmpy changes the process's working directory while it loads a library, so loads on two
  threads left the process in another plant's (later deleted) folder.

The first is caught deterministically (Python reuses a freed block for the next object of its
size); the threaded runs compare every thread's outputs with the same plant stepped alone.

And one of FMI 2 plants in one process, threads or not: fmpy's logging proxy keeps one host
logger per process, so a plant's FMU messages went to the plant instantiated last.
"""

from __future__ import annotations

import os
import threading
import zipfile
from pathlib import Path

import numpy as np
import pytest

from testbench.plant import FMUPlatformError, Plant
from testbench.plant.fmi_calls import vr_buffer

exporter = pytest.importorskip("testbench.exporter")

STEPS = 40
DT = 1e-3


@pytest.fixture(scope="module")
def plant_fmus() -> dict[tuple[str, str], Path]:
    """(model, FMI version) -> FMU file, for the vehicle and the dynamometer."""
    out = {}
    for name in ("Vehicle4WIDEV", "ChassisDynamometer"):
        out[name, "3.0"] = Path(exporter.ensure_fmu(name)).resolve()
        out[name, "2.0"] = Path(exporter.ensure_fmi2(name)).resolve()
    return out


def _inputs(plant: Plant, k: int) -> np.ndarray:
    """Inputs of sample ``k``: a different value per input and sample (V, N m, rad)."""
    n = len(plant.input_names)
    return 0.5 + 0.1 * np.arange(n) + 0.05 * (k % 7)


def _run(path: Path, solver: str) -> np.ndarray:
    """Outputs of ``STEPS`` samples of a fresh plant (rows: samples)."""
    with Plant.from_fmu(path, solver=solver) as plant:
        plant.reset(0.0)
        rows = []
        for k in range(STEPS):
            plant.set_input_array(_inputs(plant, k))
            plant.advance(DT)
            rows.append(plant.output_array())
    return np.array(rows)


@pytest.mark.parametrize("version", ["3.0", "2.0"])
@pytest.mark.parametrize("name", ["Vehicle4WIDEV", "ChassisDynamometer"])
def test_a_co_simulation_step_writes_into_no_object_made_after_the_plant(plant_fmus, name, version):
    """Objects made after the plant (here value reference buffers like the dynamometer's two
    inputs, 41 and 42) keep their values through its steps: the FMU writes only into objects
    the plant holds."""
    with Plant.from_fmu(plant_fmus[name, version], solver="cs") as plant:
        plant.reset(0.0)
        later = [vr_buffer([41, 42]) for _ in range(200)]
        for k in range(5):
            plant.set_input_array(_inputs(plant, k))
            plant.advance(DT)
        changed = [list(b) for b in later if list(b) != [41, 42]]
    assert not changed, f"the plant's DoStep wrote into objects it does not own: {changed[:3]}"


@pytest.mark.parametrize(
    "pair",
    [
        (("Vehicle4WIDEV", "3.0"), ("Vehicle4WIDEV", "3.0")),
        (("ChassisDynamometer", "3.0"), ("Vehicle4WIDEV", "3.0")),
        (("Vehicle4WIDEV", "2.0"), ("ChassisDynamometer", "2.0")),
        (("Vehicle4WIDEV", "3.0"), ("ChassisDynamometer", "2.0")),
    ],
    ids=["same-fmu-fmi3", "dyno-vehicle-fmi3", "vehicle-dyno-fmi2", "fmi3-fmi2"],
)
@pytest.mark.parametrize("solver", ["cs", "cvode"])
def test_two_threads_step_their_own_plants_as_one_thread_does(plant_fmus, pair, solver):
    """Two threads, each loading, stepping and closing its own plant again and again, get the
    outputs of the same plant stepped alone, and the process keeps its working directory."""
    paths = [plant_fmus[key] for key in pair]
    alone = [_run(p, solver) for p in paths]
    cwd = os.getcwd()
    rounds = 12 if solver == "cs" else 4
    results: list[list[np.ndarray]] = [[], []]
    errors: list[str] = []
    start = threading.Barrier(2)

    def work(k: int) -> None:
        start.wait()
        try:
            for _ in range(rounds):
                results[k].append(_run(paths[k], solver))
        except Exception as exc:  # reported below, with the thread
            errors.append(f"thread {k} ({paths[k].name}): {type(exc).__name__}: {exc}")

    threads = [threading.Thread(target=work, args=(k,)) for k in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors, errors
    assert os.getcwd() == cwd
    for k in range(2):
        assert len(results[k]) == rounds
        for got in results[k]:
            np.testing.assert_array_equal(got, alone[k])


def test_a_failed_library_load_leaves_the_working_directory(plant_fmus, tmp_path):
    """fmpy 0.3.32 changes the working directory to the library's folder and, when the load
    fails, not back; the plant then deleted that folder. The directory is the one before."""
    good = plant_fmus["ChassisDynamometer", "3.0"]
    bad = tmp_path / "broken.fmu"
    with zipfile.ZipFile(good) as src, zipfile.ZipFile(bad, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename.endswith(".so"):
                data = b"not a shared library"
            dst.writestr(item, data)
    cwd = os.getcwd()
    with pytest.raises(FMUPlatformError, match="cannot load its binary"):
        Plant.from_fmu(bad, solver="cs")
    assert os.getcwd() == cwd


@pytest.mark.parametrize("version", ["3.0", "2.0"])
def test_two_instances_of_one_loaded_library_step_on_two_threads_as_alone(plant_fmus, version, tmp_path):
    """Hosts that load an FMU's library once and instantiate it twice (other toolchains; fmpy
    on one extracted folder) step the two instances on two threads: our exported C keeps no
    state outside the instance, so each gets what it gets alone."""
    import fmpy
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave

    from testbench.plant.cwd_lock import library_load

    path = plant_fmus["Vehicle4WIDEV", version]
    md = fmpy.read_model_description(str(path))
    unzipdir = fmpy.extract(str(path), tmp_path / "once")
    real = ("Float64", "Real")
    vr_in = [v.valueReference for v in md.modelVariables if v.causality == "input" and v.type in real]
    vr_out = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type in real]
    fmi3 = version == "3.0"

    def load(k: int):
        token, model_id = (md.instantiationToken if fmi3 else md.guid), md.coSimulation.modelIdentifier
        with library_load():
            cls = FMU3Slave if fmi3 else FMU2Slave
            return cls(guid=token, unzipDirectory=unzipdir, modelIdentifier=model_id, instanceName=f"i{k}")

    def run(fmu, k: int, out: list) -> None:
        fmu.instantiate()
        if not fmi3:
            fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        for s in range(4 * STEPS):
            u = [1.0 + 0.5 * k + 0.1 * j + 0.05 * (s % 7) for j in range(len(vr_in))]
            (fmu.setFloat64 if fmi3 else fmu.setReal)(vr_in, u)
            fmu.doStep(currentCommunicationPoint=s * DT, communicationStepSize=DT)
            out.append(list((fmu.getFloat64 if fmi3 else fmu.getReal)(vr_out)))
        fmu.terminate()
        # the FMI function: fmpy's freeInstance also unloads the library, which the other
        # instance still runs in
        getattr(fmu, "fmi3FreeInstance" if fmi3 else "fmi2FreeInstance")(fmu.component)

    fmus = [load(0), load(1)]
    try:
        assert fmus[0].dll._handle == fmus[1].dll._handle  # one library, two instances
        alone: list[list] = [[], []]
        for k in range(2):
            run(fmus[k], k, alone[k])
        together: list[list] = [[], []]
        threads = [threading.Thread(target=run, args=(fmus[k], k, together[k])) for k in range(2)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        for fmu in fmus:
            fmu.freeLibrary()
    assert alone[0] != alone[1]  # the two instances follow different inputs
    for k in range(2):
        np.testing.assert_array_equal(np.array(together[k]), np.array(alone[k]))


def test_each_fmi2_plant_keeps_its_own_log_messages(plant_fmus):
    """fmpy's logging proxy keeps one host logger per process (the last one installed): the
    message of plant A, instantiated first, went to plant B (and, B closed and collected, to
    a freed callback). Each FMI 2 plant now names its own FMU's message in its error."""
    from ctypes import c_double

    from testbench.plant import FMIStatusError

    path = plant_fmus["ChassisDynamometer", "2.0"]
    with Plant.from_fmu(path, solver="cs") as a, Plant.from_fmu(path, solver="cs") as b:
        a.reset(0.0)
        b.reset(0.0)  # instantiated last
        with pytest.raises(FMIStatusError, match=r"FMU log: .*communication point 5 s differs"):
            a._calls.call("fmi2DoStep", c_double(5.0), c_double(DT), 1)  # not the FMU's time
        assert not b._calls.log
