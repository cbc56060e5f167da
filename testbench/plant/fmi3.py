"""FMI 3.0 calls of a plant: what differs from FMI 2.0 (see :mod:`testbench.plant.fmi_calls`)."""

from __future__ import annotations

import ctypes
import math
from collections.abc import Callable, Sequence
from ctypes import byref, c_bool, c_double, c_void_p
from typing import Any

from testbench.plant.errors import FMIStatusError
from testbench.plant.fmi_calls import DiscreteUpdate, FmiCalls, RealAccess
from testbench.plant.variables import n_elements

__all__ = ["Fmi3Calls"]

_REAL = ("Float64", "Float32")


class Fmi3Calls(FmiCalls):
    """FMI 3.0 functions of one instance (Model Exchange or Co-Simulation)."""

    version = "3.0"
    prefix = "fmi3"
    _derivatives_name = "fmi3GetContinuousStateDerivatives"
    _flag_type = c_bool
    update_name = "fmi3UpdateDiscreteStates"

    _fmpy_classes = ("fmpy.fmi3", "FMU3Model", "FMU3Slave")
    _token_attribute = "instantiationToken"

    def _log(self, env: Any, status: int, category: Any, message: Any) -> None:
        self.record(status, category, message)

    def instantiate(self, visible: bool = False) -> None:
        try:
            self.fmu.instantiate(visible=visible, loggingOn=False, logMessage=self._log)
        except Exception as exc:
            raise FMIStatusError(
                f"{self.name}: instantiation failed ({exc}){self.log_tail()}", "fmi3Instantiate"
            ) from None
        self.instance = self.fmu.component

    def initialize(self, t0: float, tolerance: float | None) -> None:
        given = tolerance is not None
        self.call(
            "fmi3EnterInitializationMode",
            given,
            c_double(tolerance if tolerance is not None else 0.0),
            c_double(t0),
            False,
            c_double(0.0),
        )
        self.call("fmi3ExitInitializationMode")

    def update_discrete_states(self) -> DiscreteUpdate:
        if not hasattr(self, "_update_flags"):
            self._update_flags = [c_bool(False) for _ in range(5)]
            self._update_next = c_double(0.0)
        flags, nxt = self._update_flags, self._update_next
        for x in flags:
            x.value = False
        status = self.raw("fmi3UpdateDiscreteStates")(self.instance, *(byref(x) for x in flags), byref(nxt))
        self.check("fmi3UpdateDiscreteStates", status)
        need, term, _nominals, _values, defined = (x.value for x in flags)
        return DiscreteUpdate(bool(need), bool(term), nxt.value if defined else math.inf)

    def do_step_function(self) -> Callable[[float, float], None]:
        inst, check, name = self.instance, self.check, self.name
        vp = c_void_p
        f = self.fresh("fmi3DoStep", [vp, c_double, c_double, c_bool, vp, vp, vp, vp])
        # The FMU writes all four outputs through these addresses at every step, so the closure
        # must hold all four objects: one it does not name is freed when this builder returns,
        # its memory goes to the next Python object of that size (e.g. another plant's value
        # reference buffer), and every DoStep then writes a zero into that object.
        flags = (c_bool(False), c_bool(False), c_bool(False), c_double(0.0))
        refs = [ctypes.addressof(x) for x in flags]

        def do_step(t: float, dt: float) -> None:
            st = f(inst, t, dt, True, *refs)
            if st:
                check("fmi3DoStep", st)
            _event, terminate, early, last = flags
            if terminate.value:
                raise FMIStatusError(f"{name}: fmi3DoStep asked to terminate at t={t:.9g} s", "fmi3DoStep")
            if early.value:
                raise FMIStatusError(
                    f"{name}: fmi3DoStep returned early at t={last.value:.9g} s (requested {t + dt:.9g} s)",
                    "fmi3DoStep",
                )

        return do_step

    def _set_value(self, var: Any, value: Any) -> None:
        fmu, vr, t = self.fmu, [var.valueReference], var.type
        values = list(value) if isinstance(value, list) else [value]  # a list: all elements
        if t in _REAL:
            (fmu.setFloat64 if t == "Float64" else fmu.setFloat32)(vr, values)
        elif t in ("Boolean", "String"):
            getattr(fmu, f"set{t}")(vr, values)
        else:
            getattr(fmu, "setInt64" if t == "Enumeration" else f"set{t}")(vr, values)

    def real_accessors(self) -> tuple[RealAccess, RealAccess]:
        return self._real_access("fmi3GetFloat64"), self._real_access("fmi3SetFloat64")

    def _real_access(self, fname: str) -> RealAccess:
        inst, check = self.instance, self.check
        vp, sz = c_void_p, ctypes.c_size_t
        f = self.fresh(fname, [vp, vp, sz, vp, sz])

        def access(vr: Any, n: int, buf: Any, nvalues: int) -> None:
            st = f(inst, vr, n, buf, nvalues)
            if st:
                check(fname, st)

        return access

    def _directional(self, dvr: Any, xvr: Any, derivatives: Sequence[Any]) -> Callable[[Any, Any], None]:
        vp, sz = c_void_p, ctypes.c_size_t
        nv = len(derivatives)  # variables (arrays count once) ...
        nx = sum(n_elements(d.variable) for d in derivatives)  # ... and their elements
        dd = self.checked("fmi3GetDirectionalDerivative", [vp, vp, sz, vp, sz, vp, sz, vp, sz])
        return lambda seed, out: dd(dvr, nv, xvr, nv, seed, nx, out, nx)
