"""The FMI call layer of a plant: raw FMI 2/3 functions with every status checked in one place.

:class:`FmiCalls` holds one FMU instance's functions, records the FMU's last log messages and
turns a status above Warning into :class:`~testbench.plant_errors.FMIStatusError` naming the
function, its status and the log (:meth:`FmiCalls.check`).  For the hot path (called once per
right-hand side of the integrator, thousands of times per simulated second) it builds closures
over fresh ctypes function objects with our own argtypes, which pass preallocated ctypes
buffers (:func:`real_buffer`, :func:`vr_buffer`) straight to the shared library.
"""

from __future__ import annotations

import ctypes
import math
from collections import deque
from ctypes import c_double, c_int, c_uint, c_void_p
from typing import Any, Callable, Iterable, NamedTuple, Sequence

from testbench.plant_errors import FMIStatusError

__all__ = [
    "STATUS_NAMES",
    "FmiCalls",
    "ModelExchangeFunctions",
    "real_buffer",
    "vr_buffer",
]

STATUS_NAMES = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
"""FMI status names by status value (0 to 5; Pending exists in FMI 2 only)."""


RealAccess = Callable[[Any, int, Any], None]
"""``f(vr, n, buf)``: get or set ``n`` real values by value reference."""


class ModelExchangeFunctions(NamedTuple):
    """Status-checked Model Exchange functions of one instance (buffers are ctypes arrays).

    Attributes
    ----------
    set_time : callable ``(t)``
        Set the time [s].
    set_x, get_x : callable ``(buf, n)``
        Set / read the ``n`` continuous states.
    get_z : callable ``(buf, n)``
        Read the ``n`` event indicators.
    derivatives : callable ``(t, x, dx, n)``
        Right-hand side: set the time (only when it changed since the last call of this or of
        ``set_time``) and the states ``x``, read the state derivatives into ``dx``.
    """

    set_time: Callable[[float], None]
    set_x: Callable[[Any, int], None]
    get_x: Callable[[Any, int], None]
    get_z: Callable[[Any, int], None]
    derivatives: Callable[[float, Any, Any, int], None]


class FmiCalls:
    """Raw FMI 2/3 functions of one instance with one status check."""

    def __init__(self, fmu: Any, fmi3: bool, name: str):
        self.fmu = fmu
        self.fmi3 = fmi3
        self.name = name
        self.log: deque[str] = deque(maxlen=20)
        self.warnings = 0
        self.instance: Any = None

    def raw(self, fname: str) -> Any:
        """fmpy's function object (argtypes as fmpy declared them)."""
        return getattr(self.fmu.dll, fname)

    def fresh(self, fname: str, argtypes: list) -> Any:
        """A new function object for ``fname`` with our own argtypes (fmpy's stays as is)."""
        f = self.fmu.dll[fname]
        f.argtypes = argtypes
        f.restype = c_int
        return f

    def check(self, fname: str, status: int) -> None:
        """Raise :class:`FMIStatusError` naming ``fname`` when ``status`` is above Warning."""
        if status == 0:
            return
        if status == 1:
            self.warnings += 1
            return
        label = STATUS_NAMES[status] if 0 <= status < len(STATUS_NAMES) else "illegal status"
        tail = ("; FMU log: " + " | ".join(self.log)) if self.log else ""
        raise FMIStatusError(
            f"{self.name}: {fname} returned {status} ({label}){tail}", fname, status
        )

    def call(self, fname: str, *args: Any) -> None:
        """Call an FMI function on the instance and check its status."""
        self.check(fname, self.raw(fname)(self.instance, *args))

    # logger callbacks -----------------------------------------------------------------
    def log2(self, env: Any, instance: Any, status: int, category: Any, message: Any) -> None:
        self._record(status, category, message)

    def log3(self, env: Any, status: int, category: Any, message: Any) -> None:
        self._record(status, category, message)

    def _record(self, status: int, category: Any, message: Any) -> None:
        label = STATUS_NAMES[status] if 0 <= status < len(STATUS_NAMES) else str(status)
        text = message.decode("utf-8", "replace") if message else ""
        cat = category.decode("utf-8", "replace") if category else ""
        self.log.append(f"[{label}{'/' + cat if cat else ''}] {text}")

    # hot path: closures over fresh function objects of the current instance ----------
    def real_accessors(self) -> tuple[RealAccess, RealAccess]:
        """``get_real(vr, n, buf)`` and ``set_real(vr, n, buf)`` of the current instance.

        Float64 (FMI 3) or Real (FMI 2) values of ``n`` value references ``vr``
        (:func:`vr_buffer`) into / from ``buf`` (:func:`real_buffer`).  Build them after
        instantiation: they keep the instance they were built for.
        """
        inst = self.instance
        check = self.check
        vp, sz = c_void_p, ctypes.c_size_t
        if self.fmi3:
            gname, sname = "fmi3GetFloat64", "fmi3SetFloat64"
            get = self.fresh(gname, [vp, vp, sz, vp, sz])
            set_ = self.fresh(sname, [vp, vp, sz, vp, sz])

            def get_real(vr: Any, n: int, buf: Any) -> None:
                st = get(inst, vr, n, buf, n)
                if st:
                    check(gname, st)

            def set_real(vr: Any, n: int, buf: Any) -> None:
                st = set_(inst, vr, n, buf, n)
                if st:
                    check(sname, st)
        else:
            gname, sname = "fmi2GetReal", "fmi2SetReal"
            get = self.fresh(gname, [vp, vp, sz, vp])
            set_ = self.fresh(sname, [vp, vp, sz, vp])

            def get_real(vr: Any, n: int, buf: Any) -> None:
                st = get(inst, vr, n, buf)
                if st:
                    check(gname, st)

            def set_real(vr: Any, n: int, buf: Any) -> None:
                st = set_(inst, vr, n, buf)
                if st:
                    check(sname, st)

        return get_real, set_real

    def model_exchange_functions(self) -> ModelExchangeFunctions:
        """Time, states, event indicators and right-hand side of the current ME instance."""
        inst = self.instance
        check = self.check
        vp, sz = c_void_p, ctypes.c_size_t
        p = "fmi3" if self.fmi3 else "fmi2"
        n_time, n_setx, n_getx, n_dx, n_z = (
            f"{p}SetTime", f"{p}SetContinuousStates", f"{p}GetContinuousStates",
            f"{p}GetContinuousStateDerivatives" if self.fmi3 else "fmi2GetDerivatives",
            f"{p}GetEventIndicators",
        )
        f_time = self.fresh(n_time, [vp, c_double])
        f_setx, f_getx, f_dx, f_z = (
            self.fresh(n, [vp, vp, sz]) for n in (n_setx, n_getx, n_dx, n_z)
        )

        def set_time(t: float) -> None:
            st = f_time(inst, t)
            if st:
                check(n_time, st)

        def array_call(f: Any, fname: str) -> Callable[[Any, int], None]:
            """``call(buf, n)``: ``f(instance, buf, n)`` with its status checked."""

            def call(buf: Any, n: int) -> None:
                st = f(inst, buf, n)
                if st:
                    check(fname, st)

            return call

        set_x, get_x, get_z = (
            array_call(f, n) for f, n in ((f_setx, n_setx), (f_getx, n_getx), (f_z, n_z))
        )

        last_t = [math.nan]

        def derivatives(t: float, x: Any, dx: Any, n: int) -> None:
            # one frame per right-hand side: time (only when it changed), states, derivatives
            if t != last_t[0]:
                st = f_time(inst, t)
                if st:
                    check(n_time, st)
                last_t[0] = t
            st = f_setx(inst, x, n)
            if st:
                check(n_setx, st)
            st = f_dx(inst, dx, n)
            if st:
                check(n_dx, st)

        def set_time_tracked(t: float) -> None:
            set_time(t)
            last_t[0] = t

        return ModelExchangeFunctions(set_time_tracked, set_x, get_x, get_z, derivatives)

    def directional_derivative(self, derivatives: Sequence[Any]) -> Callable[[Any, Any], None]:
        """``directional(seed, out)``: ``out = (d xdot / d x) @ seed`` of the current instance.

        Parameters
        ----------
        derivatives : sequence of fmpy Unknown
            The model description's ``derivatives`` (state derivatives, in state order);
            ``seed`` and ``out`` are :func:`real_buffer` s of that length.
        """
        inst = self.instance
        check = self.check
        vp, sz = c_void_p, ctypes.c_size_t
        dvr = vr_buffer(d.variable.valueReference for d in derivatives)
        xvr = vr_buffer(d.variable.derivative.valueReference for d in derivatives)
        nx = len(derivatives)
        n_dd = "fmi3GetDirectionalDerivative" if self.fmi3 else "fmi2GetDirectionalDerivative"
        if self.fmi3:
            f_dd = self.fresh(n_dd, [vp, vp, sz, vp, sz, vp, sz, vp, sz])

            def directional(seed: Any, out: Any) -> None:
                st = f_dd(inst, dvr, nx, xvr, nx, seed, nx, out, nx)
                if st:
                    check(n_dd, st)
        else:
            f_dd = self.fresh(n_dd, [vp, vp, sz, vp, sz, vp, vp])

            def directional(seed: Any, out: Any) -> None:
                st = f_dd(inst, dvr, nx, xvr, nx, seed, out)
                if st:
                    check(n_dd, st)

        return directional

    def completed_step(self, time_of: Callable[[], float]) -> Callable[[], bool]:
        """``completed()``: call CompletedIntegratorStep; True when it asks for event mode.

        Unlike the other builders it reads :attr:`instance` at every call, so it can be built
        before instantiation.  ``time_of()`` gives the plant time [s] for the message of the
        :class:`~testbench.plant_errors.FMIStatusError` raised when the FMU asks to terminate.
        """
        fmi3 = self.fmi3
        cname = "fmi3CompletedIntegratorStep" if fmi3 else "fmi2CompletedIntegratorStep"
        f_completed = self.fresh(cname, [c_void_p, ctypes.c_bool if fmi3 else c_int,
                                         c_void_p, c_void_p])
        ee, te = (ctypes.c_bool(False), ctypes.c_bool(False)) if fmi3 else (c_int(0), c_int(0))
        ee_addr, te_addr = ctypes.addressof(ee), ctypes.addressof(te)
        check = self.check

        def completed() -> bool:
            ee.value = False
            te.value = False
            st = f_completed(self.instance, True, ee_addr, te_addr)
            if st:
                check(cname, st)
            if te.value:
                raise FMIStatusError(
                    f"{self.name}: {cname} asked to terminate at t={time_of():.9g} s",
                    cname,
                )
            return bool(ee.value)

        return completed


def real_buffer(n: int) -> Any:
    """A zeroed ctypes ``double`` array of length ``n`` (at least 1, for ``n = 0``)."""
    return (c_double * max(n, 1))()


def vr_buffer(vrs: Iterable[int]) -> Any:
    """A ctypes ``unsigned int`` array of value references (length at least 1)."""
    vrs = list(vrs)
    return (c_uint * max(len(vrs), 1))(*vrs)
