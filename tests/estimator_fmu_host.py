"""Steps an estimator FMU with fmpy's own FMI classes (FMU3Slave / FMU2Slave): the host the
exported FMUs are checked in, independent of the testbench's Plant runtime."""

from __future__ import annotations

import shutil
import tempfile
from ctypes import byref
from pathlib import Path

import numpy as np
from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.fmi3 import FMU3Slave
from fmpy.logging import addLoggerProxy


class FmuStepError(RuntimeError):
    """An FMI call failed; the message holds the FMU's log."""


def run_estimator_fmu(
    path: Path | str, U, i, w, start: dict[str, float] | None = None, step: float | None = None
) -> np.ndarray:
    """Fx_hat after each step of ``Ts`` (or ``step``) with inputs ``U[k], i[k], w[k]``, from a
    fresh instance initialised with ``start`` (variable name -> value)."""
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    h = float(step if step is not None else md.defaultExperiment.stepSize)
    log: list[str] = []
    tmp = tempfile.mkdtemp(prefix="estfmu-host-")
    fmu = None
    try:
        unzipped = extract(str(path), tmp)
        fmi3 = md.fmiVersion.startswith("3")
        cls = FMU3Slave if fmi3 else FMU2Slave
        fmu = cls(
            guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier, instanceName="check"
        )
        if fmi3:
            fmu.instantiate(logMessage=lambda env, status, cat, msg: log.append(msg.decode()))
            fmu.enterInitializationMode(startTime=0.0)
            setr, getr = fmu.setFloat64, fmu.getFloat64
        else:
            callbacks = fmi2CallbackFunctions()
            callbacks.logger = fmi2CallbackLoggerTYPE(lambda c, name, status, cat, msg: log.append(msg.decode()))
            callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            addLoggerProxy(byref(callbacks))
            fmu.instantiate(callbacks=callbacks)
            fmu.setupExperiment(startTime=0.0)
            fmu.enterInitializationMode()
            setr, getr = fmu.setReal, fmu.getReal
        for name, value in (start or {}).items():
            setr([vr[name]], [float(value)])
        fmu.exitInitializationMode()
        ins = [vr["U"], vr["i"], vr["w"]]
        out = [vr["Fx_hat"]]
        fx = np.empty(len(U))
        t = 0.0
        for k in range(len(U)):
            setr(ins, [float(U[k]), float(i[k]), float(w[k])])
            fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            t += h
            fx[k] = getr(out)[0]
        fmu.terminate()
        return fx
    except Exception as exc:
        if isinstance(exc, FmuStepError):
            raise
        raise FmuStepError(f"{exc}: {' | '.join(log)}") from exc
    finally:
        if fmu is not None:
            try:
                fmu.freeInstance()
            except Exception:
                pass
        shutil.rmtree(tmp, ignore_errors=True)
