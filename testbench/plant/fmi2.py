"""FMI 2.0 calls of a plant: what differs from FMI 3.0 (see :mod:`testbench.plant.fmi_calls`)."""

from __future__ import annotations

import ctypes
import itertools
import math
import weakref
from collections.abc import Callable, Sequence
from ctypes import byref, c_double, c_int, c_void_p
from typing import Any

from testbench.plant.errors import FMIStatusError
from testbench.plant.fmi_calls import DiscreteUpdate, FmiCalls, RealAccess

__all__ = ["Fmi2Calls"]

# fmpy 0.3.32's logging proxy (fmpy.logging.addLoggerProxy, C) formats an FMU's printf-style
# message and hands it to ONE host logger per process, a static variable set to the logger of
# the last instance it was given. So every FMI 2 instance of the process gets the same logger,
# this module's, which hands the message to the instance's calls by the component environment
# the instance was created with (a per-instance logger sent plant A's messages to plant B,
# and, B closed and collected, to a freed callback).
_INSTANCES: weakref.WeakValueDictionary[int, Fmi2Calls] = weakref.WeakValueDictionary()
_KEYS = itertools.count(1)
_LOGGER: list[Any] = []  # the process's logger callback, made at the first instantiation


def _register(calls: Fmi2Calls) -> int:
    """The component environment of a new instance of ``calls`` (a key of :data:`_INSTANCES`)."""
    key = next(_KEYS)
    _INSTANCES[key] = calls
    return key


def _dispatch(env: Any, instance: Any, status: int, category: Any, message: Any) -> None:
    calls = _INSTANCES.get(env or 0)
    if calls is not None:  # an instance whose plant is gone: nothing to tell
        calls.record(status, category, message)


def _process_logger() -> Any:
    """The one FMI 2 logger callback of the process (kept alive for its whole life)."""
    if not _LOGGER:
        from fmpy.fmi2 import fmi2CallbackLoggerTYPE

        _LOGGER.append(fmi2CallbackLoggerTYPE(_dispatch))
    return _LOGGER[0]


class Fmi2Calls(FmiCalls):
    """FMI 2.0 functions of one instance (Model Exchange or Co-Simulation)."""

    version = "2.0"
    prefix = "fmi2"
    _derivatives_name = "fmi2GetDerivatives"
    _flag_type = c_int
    update_name = "fmi2NewDiscreteStates"

    _fmpy_classes = ("fmpy.fmi2", "FMU2Model", "FMU2Slave")
    _token_attribute = "guid"

    def instantiate(self, visible: bool = False) -> None:
        from fmpy import calloc, free
        from fmpy.fmi2 import (
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
        )
        from fmpy.logging import addLoggerProxy

        try:
            cb = fmi2CallbackFunctions()
            cb.logger = _process_logger()
            cb.componentEnvironment = _register(self)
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
        self.call(
            "fmi2SetupExperiment",
            int(given),
            c_double(tolerance if tolerance is not None else 0.0),
            c_double(t0),
            0,
            c_double(0.0),
        )
        self.call("fmi2EnterInitializationMode")
        self.call("fmi2ExitInitializationMode")

    def update_discrete_states(self) -> DiscreteUpdate:
        from fmpy.fmi2 import fmi2EventInfo

        info = fmi2EventInfo()
        self.call("fmi2NewDiscreteStates", byref(info))
        nxt = info.nextEventTime if info.nextEventTimeDefined else math.inf
        return DiscreteUpdate(bool(info.newDiscreteStatesNeeded), bool(info.terminateSimulation), nxt)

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
        return self._real_access("fmi2GetReal"), self._real_access("fmi2SetReal")

    def _real_access(self, fname: str) -> RealAccess:
        inst, check = self.instance, self.check
        f = self.fresh(fname, [c_void_p, c_void_p, ctypes.c_size_t, c_void_p])

        def access(vr: Any, n: int, buf: Any, nvalues: int) -> None:  # FMI 2: nvalues == n
            st = f(inst, vr, n, buf)
            if st:
                check(fname, st)

        return access

    def _directional(self, dvr: Any, xvr: Any, derivatives: Sequence[Any]) -> Callable[[Any, Any], None]:
        vp, sz = c_void_p, ctypes.c_size_t
        nx = len(derivatives)
        dd = self.checked("fmi2GetDirectionalDerivative", [vp, vp, sz, vp, sz, vp, vp])
        return lambda seed, out: dd(dvr, nx, xvr, nx, seed, out)
