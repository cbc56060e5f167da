"""Minimal, independent FMI 3.0 Model Exchange stepper for the exporter's own tests.

Deliberately separate from :mod:`testbench.plant` so that the exported FMUs are checked against
theory without depending on the plant code under test elsewhere. Inputs are piecewise constant:
the solver (fmpy's SUNDIALS CVode, BDF) is re-initialised whenever an input changes, so it never
integrates across an input step.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi3 import FMU3Model
from fmpy.sundials import CVodeSolver


class _Fmi3Instance:
    """An extracted and initialised FMI 3 instance, the part both steppers share: the model
    description ``md``, value references ``vr`` by name, and set / get / close by name."""

    md: Any
    vr: dict[str, int]
    fmu: Any
    _dir: str

    def _open(
        self,
        path: Path | str,
        start_values: dict[str, float] | None,
        *,
        model_exchange: bool,
        tolerance: float | None,
    ) -> None:
        """Extract ``path``, instantiate its ME (or CS) interface, set ``start_values`` in
        initialisation mode (``tolerance`` as the experiment tolerance) and leave it."""
        from fmpy.fmi3 import FMU3Slave

        self.md = read_model_description(str(path))
        self._dir = tempfile.mkdtemp(prefix="fxb_step_" if model_exchange else "fxb_cs_")
        extract(str(path), self._dir)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        interface = self.md.modelExchange if model_exchange else self.md.coSimulation
        self.fmu = (FMU3Model if model_exchange else FMU3Slave)(
            guid=self.md.instantiationToken,
            unzipDirectory=self._dir,
            modelIdentifier=interface.modelIdentifier,
            instanceName="test" if model_exchange else "test_cs",
        )
        self.fmu.instantiate()
        self.fmu.enterInitializationMode(tolerance=tolerance, startTime=0.0)
        for name, value in (start_values or {}).items():
            self.fmu.setFloat64([self.vr[name]], [float(value)])
        self.fmu.exitInitializationMode()

    def set(self, values: dict[str, float]) -> None:
        """Set real variables by name."""
        names = list(values)
        self.fmu.setFloat64([self.vr[n] for n in names], [float(values[n]) for n in names])

    def get(self, names: list[str]) -> np.ndarray:
        return np.array(self.fmu.getFloat64([self.vr[n] for n in names], len(names)))

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()
        shutil.rmtree(self._dir, ignore_errors=True)


class Me3Stepper(_Fmi3Instance):
    """Instantiate an FMI 3 ME FMU, initialise it and integrate it sample by sample.

    Parameters
    ----------
    path
        The ``.fmu`` file.
    start_values
        Parameter / state start values by variable name, set before initialisation.
    rtol
        Relative tolerance of CVode (absolute tolerance: rtol times the state nominals).
    restart
        Re-initialise CVode at every input change (default, exact for step inputs); with False
        CVode keeps its history and only stops at each sample time (``CVodeSetStopTime``).
    """

    def __init__(
        self,
        path: Path | str,
        start_values: dict[str, float] | None = None,
        rtol: float = 1e-8,
        max_step: float = 1e-3,
        restart: bool = True,
    ):
        self._open(path, start_values, model_exchange=True, tolerance=None)
        self.fmu.updateDiscreteStates()
        self.fmu.enterContinuousTimeMode()
        self.nx = self.md.numberOfContinuousStates
        self.t = 0.0
        self._rtol = rtol
        self._max_step = max_step
        self._solver = None
        self._restart = restart
        self._stop = None
        if not restart:
            from ctypes import c_double, c_int, c_void_p

            from fmpy.sundials.libraries import sundials_cvode

            self._stop = sundials_cvode["CVodeSetStopTime"]
            self._stop.argtypes = [c_void_p, c_double]
            self._stop.restype = c_int

    def _make_solver(self):
        class _NoInput:
            def apply(self, t):
                return None

        self._solver = CVodeSolver(
            nx=self.nx,
            nz=0,
            get_x=self.fmu.getContinuousStates,
            set_x=self.fmu.setContinuousStates,
            get_dx=self.fmu.getContinuousStateDerivatives,
            get_z=self.fmu.getEventIndicators,
            get_nominals=self.fmu.getNominalsOfContinuousStates,
            set_time=self.fmu.setTime,
            input=_NoInput(),
            startTime=self.t,
            maxStep=self._max_step,
            relativeTolerance=self._rtol,
            maxNumSteps=100000,
        )

    def set(self, values: dict[str, float]) -> None:
        """Set inputs; the solver restarts at the current time."""
        super().set(values)
        if self._solver is not None and self._restart:
            self._solver.reset(self.t)

    def advance(self, t_next: float) -> None:
        """Integrate to ``t_next`` [s]."""
        if self._solver is None:
            self._make_solver()
        if self._stop is not None:
            self._stop(self._solver.cvode_mem, t_next)
        _, _, t = self._solver.step(self.t, t_next)
        self.fmu.setTime(t_next)
        self.fmu.completedIntegratorStep()
        self.t = t_next


class Cs3Stepper(_Fmi3Instance):
    """The FMU's own FMI 3 Co-Simulation interface (embedded Dormand-Prince 5(4)), one
    ``doStep`` per sample; ``tolerance`` is handed to it as the experiment tolerance."""

    def __init__(self, path: Path | str, start_values: dict[str, float] | None = None, tolerance: float | None = None):
        self._open(path, start_values, model_exchange=False, tolerance=tolerance)
        self.t = 0.0

    def advance(self, t_next: float) -> None:
        self.fmu.doStep(currentCommunicationPoint=self.t, communicationStepSize=t_next - self.t)
        self.t = t_next
