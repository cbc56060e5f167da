"""FMI 2.0 calls of a plant: what differs from FMI 3.0 (see :mod:`testbench.plant.fmi_calls`)."""

from __future__ import annotations

import ctypes
import math
from ctypes import byref, c_double, c_int, c_void_p
from pathlib import Path
from typing import Any, Callable, Sequence

from testbench.plant.errors import FMIStatusError
from testbench.plant.fmi_calls import DiscreteUpdate, FmiCalls, RealAccess, vr_buffer

__all__ = ["Fmi2Calls"]


class Fmi2Calls(FmiCalls):
    """FMI 2.0 functions of one instance (Model Exchange or Co-Simulation)."""

    version = "2.0"
    prefix = "fmi2"
    _derivatives_name = "fmi2GetDerivatives"
    _flag_type = c_int
    update_name = "fmi2NewDiscreteStates"

    @staticmethod
    def load(md: Any, unzipdir: Path, model_identifier: str, kind: str,
             instance_name: str) -> Any:
        """fmpy's FMU object for ``kind`` ("ModelExchange" or "CoSimulation"), library loaded."""
        from fmpy.fmi2 import FMU2Model, FMU2Slave

        cls = FMU2Model if kind == "ModelExchange" else FMU2Slave
        return cls(guid=md.guid, unzipDirectory=str(unzipdir),
                   modelIdentifier=model_identifier, instanceName=instance_name)

    def _log(self, env: Any, instance: Any, status: int, category: Any, message: Any) -> None:
        self.record(status, category, message)

    def instantiate(self, visible: bool = False) -> None:
        from fmpy import calloc, free
        from fmpy.fmi2 import (
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )
        from fmpy.logging import addLoggerProxy

        try:
            cb = fmi2CallbackFunctions()
            cb.logger = fmi2CallbackLoggerTYPE(self._log)
            cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            addLoggerProxy(byref(cb))
            self._callbacks = cb  # kept alive as long as the instance
            self.fmu.instantiate(visible=visible, callbacks=cb, loggingOn=False)
        except Exception as exc:
            raise FMIStatusError(
                f"{self.name}: instantiation failed ({exc}){self.log_tail()}", "fmi2Instantiate"
            ) from None
        self.instance = self.fmu.component

    def initialize(self, t0: float, tolerance: float | None) -> None:
        given = tolerance is not None
        self.call("fmi2SetupExperiment", int(given), c_double(tolerance if given else 0.0),
                  c_double(t0), 0, c_double(0.0))
        self.call("fmi2EnterInitializationMode")
        self.call("fmi2ExitInitializationMode")

    def update_discrete_states(self) -> DiscreteUpdate:
        from fmpy.fmi2 import fmi2EventInfo

        info = fmi2EventInfo()
        self.call("fmi2NewDiscreteStates", byref(info))
        nxt = info.nextEventTime if info.nextEventTimeDefined else math.inf
        return DiscreteUpdate(bool(info.newDiscreteStatesNeeded),
                              bool(info.terminateSimulation), nxt)

    def do_step_function(self) -> Callable[[float, float], None]:
        inst, check = self.instance, self.check
        f = self.fresh("fmi2DoStep", [c_void_p, c_double, c_double, c_int])

        def do_step(t: float, dt: float) -> None:
            st = f(inst, t, dt, 1)
            if st:
                check("fmi2DoStep", st)

        return do_step

    def _set_value(self, var: Any, value: Any) -> None:
        fmu, vr, t = self.fmu, [var.valueReference], var.type
        if t == "Real":
            fmu.setReal(vr, [value])
        elif t in ("Boolean", "String"):
            getattr(fmu, f"set{t}")(vr, [value])
        else:  # Integer, Enumeration
            fmu.setInteger(vr, [value])

    def real_accessors(self) -> tuple[RealAccess, RealAccess]:
        inst, check = self.instance, self.check
        vp, sz = c_void_p, ctypes.c_size_t
        get = self.fresh("fmi2GetReal", [vp, vp, sz, vp])
        set_ = self.fresh("fmi2SetReal", [vp, vp, sz, vp])

        def get_real(vr: Any, n: int, buf: Any, nvalues: int) -> None:  # FMI 2: nvalues == n
            st = get(inst, vr, n, buf)
            if st:
                check("fmi2GetReal", st)

        def set_real(vr: Any, n: int, buf: Any, nvalues: int) -> None:
            st = set_(inst, vr, n, buf)
            if st:
                check("fmi2SetReal", st)

        return get_real, set_real

    def directional_derivative(self, derivatives: Sequence[Any]) -> Callable[[Any, Any], None]:
        inst, check = self.instance, self.check
        vp, sz = c_void_p, ctypes.c_size_t
        dvr = vr_buffer(d.variable.valueReference for d in derivatives)
        xvr = vr_buffer(d.variable.derivative.valueReference for d in derivatives)
        nx = len(derivatives)
        f_dd = self.fresh("fmi2GetDirectionalDerivative", [vp, vp, sz, vp, sz, vp, vp])

        def directional(seed: Any, out: Any) -> None:
            st = f_dd(inst, dvr, nx, xvr, nx, seed, out)
            if st:
                check("fmi2GetDirectionalDerivative", st)

        return directional
