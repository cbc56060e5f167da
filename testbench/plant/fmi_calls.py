"""The FMI call layer of a plant: raw FMI functions with every status checked in one place.

:class:`FmiCalls` holds one FMU instance's functions, records the FMU's last log messages and
turns a status above Warning into :class:`~testbench.plant.errors.FMIStatusError` naming the
function, its status and the log (:meth:`FmiCalls.check`).  What differs between FMI versions
(function names and signatures, instantiation, initialisation, event mode, ``DoStep``) is
implemented by :class:`testbench.plant.fmi2.Fmi2Calls` and
:class:`testbench.plant.fmi3.Fmi3Calls`; everything else is written once here.

For the hot path (called once per right-hand side of the integrator, thousands of times per
simulated second) the classes build closures over fresh ctypes function objects with our own
argtypes, which pass preallocated ctypes buffers (:func:`real_buffer`, :func:`vr_buffer`)
straight to the shared library.
"""

from __future__ import annotations

import ctypes
import importlib
import math
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from ctypes import c_double, c_int, c_uint, c_void_p
from pathlib import Path
from typing import Any, ClassVar, NamedTuple

import numpy as np

from testbench.plant.cwd_lock import library_load
from testbench.plant.errors import FMIStatusError

__all__ = [
    "STATUS_NAMES",
    "FmiCalls",
    "DiscreteUpdate",
    "ModelExchangeFunctions",
    "real_buffer",
    "vr_buffer",
]

STATUS_NAMES = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
"""FMI status names by status value (0 to 5; Pending exists in FMI 2 only)."""


RealAccess = Callable[[Any, int, Any, int], None]
"""``f(vr, n, buf, nvalues)``: get or set the ``nvalues`` real values of ``n`` value references
(more values than references when some are FMI 3 arrays)."""


class DiscreteUpdate(NamedTuple):
    """Result of one ``UpdateDiscreteStates`` / ``NewDiscreteStates`` call.

    Attributes
    ----------
    needed : bool
        Another iteration is needed.
    terminate : bool
        The FMU asks to end the simulation.
    next_time : float
        Next time event [s], ``inf`` when none is defined.
    """

    needed: bool
    terminate: bool
    next_time: float


class ModelExchangeFunctions(NamedTuple):
    """Status-checked Model Exchange functions of one instance (buffers are ctypes arrays):
    the closures of the same names of :class:`testbench.plant.model.ModelExchangeModel`, which
    says what each does."""

    set_time: Callable[[float], None]
    set_x: Callable[[Any, int], None]
    get_x: Callable[[Any, int], None]
    get_z: Callable[[Any, int], None]
    derivatives: Callable[[float, Any, Any, int], None]


class FmiCalls:
    """Raw FMI functions of one instance with one status check (base of the per-version classes).

    Parameters
    ----------
    fmu : fmpy FMU object
        fmpy's ``FMU2Model``/``FMU2Slave``/``FMU3Model``/``FMU3Slave`` (library loaded).
    name : str
        Label of the FMU for messages.
    """

    version: ClassVar[str]
    """FMI version, ``"2.0"`` or ``"3.0"``."""
    prefix: ClassVar[str]
    """Prefix of the FMI function names, ``"fmi2"`` or ``"fmi3"``."""
    _derivatives_name: ClassVar[str]
    _flag_type: ClassVar[Any]  # ctypes type of an FMI boolean
    update_name: ClassVar[str]
    """Name of the event-iteration function (for messages)."""
    _fmpy_classes: ClassVar[tuple[str, str, str]]
    """fmpy's module and its Model Exchange and Co-Simulation classes of this version."""
    _token_attribute: ClassVar[str]
    """The model description's attribute that fmpy's classes take as ``guid``."""

    def __init__(self, fmu: Any, name: str):
        self.fmu = fmu
        self.name = name
        self.log: deque[str] = deque(maxlen=20)
        self.warnings = 0
        self.instance: Any = None

    @classmethod
    def load(cls, md: Any, unzipdir: Path, model_identifier: str, kind: str, instance_name: str) -> Any:
        """fmpy's FMU object for ``kind`` ("ModelExchange" or "CoSimulation"), library loaded."""
        module, model_class, slave_class = cls._fmpy_classes
        fmu_class = getattr(importlib.import_module(module), model_class if kind == "ModelExchange" else slave_class)
        with library_load():  # fmpy changes the working directory of the process meanwhile
            return fmu_class(
                guid=getattr(md, cls._token_attribute),
                unzipDirectory=str(unzipdir),
                modelIdentifier=model_identifier,
                instanceName=instance_name,
            )

    # ------------------------------------------------------------------ calls and status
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
        raise FMIStatusError(f"{self.name}: {fname} returned {status} ({label}){self.log_tail()}", fname, status)

    def call(self, fname: str, *args: Any) -> None:
        """Call an FMI function on the instance and check its status."""
        self.check(fname, self.raw(fname)(self.instance, *args))

    def checked(self, fname: str, argtypes: list) -> Callable[..., None]:
        """``call(*args)``: ``fname(instance, *args)`` of the current instance (a fresh function
        object with ``argtypes``), its status checked.  For the hot path the classes write
        closures of fixed arity instead (a call through ``*args`` costs about twice as much)."""
        f, inst, check = self.fresh(fname, argtypes), self.instance, self.check

        def call(*args: Any) -> None:
            st = f(inst, *args)
            if st:
                check(fname, st)

        return call

    def log_tail(self) -> str:
        """``"; FMU log: ..."`` with the last log messages, or ``""``."""
        return ("; FMU log: " + " | ".join(self.log)) if self.log else ""

    def record(self, status: int, category: Any, message: Any) -> None:
        """Keep one log message of the FMU (called by the logger callbacks)."""
        label = STATUS_NAMES[status] if 0 <= status < len(STATUS_NAMES) else str(status)
        text = message.decode("utf-8", "replace") if message else ""
        cat = category.decode("utf-8", "replace") if category else ""
        self.log.append(f"[{label}{'/' + cat if cat else ''}] {text}")

    # ------------------------------------------------------------------ per version
    def instantiate(self, visible: bool = False) -> None:
        """Create the instance (sets :attr:`instance`); raises FMIStatusError on failure."""
        raise NotImplementedError

    def initialize(self, t0: float, tolerance: float | None) -> None:
        """Enter and leave initialization mode at ``t0`` [s] (``tolerance``: experiment rtol)."""
        raise NotImplementedError

    def enter_event_mode(self) -> None:
        """Enter event mode (from continuous-time mode)."""
        self.call(f"{self.prefix}EnterEventMode")

    def update_discrete_states(self) -> DiscreteUpdate:
        """One step of the event iteration."""
        raise NotImplementedError

    def enter_continuous_time_mode(self) -> None:
        """Leave event mode."""
        self.call(f"{self.prefix}EnterContinuousTimeMode")

    def do_step_function(self) -> Callable[[float, float], None]:
        """``do_step(t, dt)`` of the current Co-Simulation instance: advance from ``t`` by
        ``dt`` [s], status checked; raises when the FMU asks to terminate or returns early."""
        raise NotImplementedError

    def set_start(self, var: Any, value: Any) -> None:
        """Set a start value (any type) before initialisation, naming the variable on failure."""
        from fmpy.fmi1 import FMICallException

        try:
            self._set_value(var, value)
        except FMICallException as exc:
            raise FMIStatusError(
                f"{self.name}: setting {var.name} = {value!r} failed: {exc}{self.log_tail()}",
                exc.function,
                exc.status,
            ) from None

    def _set_value(self, var: Any, value: Any) -> None:
        raise NotImplementedError

    def real_accessors(self) -> tuple[RealAccess, RealAccess]:
        """``get_real(vr, n, buf, nvalues)`` and ``set_real(...)`` of the current instance.

        The ``nvalues`` Float64 (FMI 3) or Real (FMI 2) values of ``n`` value references ``vr``
        (:func:`vr_buffer`; an FMI 3 array contributes all its elements, row-major) into /
        from ``buf`` (:func:`real_buffer`).  Build them after instantiation: they keep the
        instance they were built for.
        """
        raise NotImplementedError

    def directional_derivative(self, derivatives: Sequence[Any]) -> Callable[[Any, Any], None]:
        """``directional(seed, out)``: ``out = (d xdot / d x) @ seed`` of the current instance.

        Parameters
        ----------
        derivatives : sequence of fmpy Unknown
            The model description's ``derivatives`` (state derivatives, in state order);
            ``seed`` and ``out`` are :func:`real_buffer` s of that length.
        """
        dvr = vr_buffer(d.variable.valueReference for d in derivatives)
        xvr = vr_buffer(d.variable.derivative.valueReference for d in derivatives)
        return self._directional(dvr, xvr, derivatives)

    def _directional(self, dvr: Any, xvr: Any, derivatives: Sequence[Any]) -> Callable[[Any, Any], None]:
        """The version's GetDirectionalDerivative of the unknowns ``dvr`` (the derivatives)
        with respect to the knowns ``xvr`` (the states)."""
        raise NotImplementedError

    # ------------------------------------------------------------------ common
    def terminate_and_free(self) -> None:
        """Terminate (a failure is ignored: the instance may have failed) and free it."""
        fmu = self.fmu
        try:
            getattr(fmu, f"{self.prefix}Terminate")(fmu.component)
        except Exception:  # noqa: BLE001 - terminating a failed instance may fail too
            pass
        getattr(fmu, f"{self.prefix}FreeInstance")(fmu.component)
        self.instance = None

    def nominals(self, nx: int) -> np.ndarray:
        """Nominal values of the ``nx`` continuous states (non-positive ones replaced by 1)."""
        buf = real_buffer(nx)
        self.call(f"{self.prefix}GetNominalsOfContinuousStates", buf, nx)
        nom = np.ctypeslib.as_array(buf, (max(nx, 1),))[:nx].copy()
        nom[~(nom > 0)] = 1.0
        return nom

    def model_exchange_functions(self) -> ModelExchangeFunctions:
        """Time, states, event indicators and right-hand side of the current ME instance."""
        inst = self.instance
        check = self.check
        vp, sz = c_void_p, ctypes.c_size_t
        p = self.prefix
        n_time, n_setx, n_getx, n_dx, n_z = (
            f"{p}SetTime",
            f"{p}SetContinuousStates",
            f"{p}GetContinuousStates",
            self._derivatives_name,
            f"{p}GetEventIndicators",
        )
        f_time = self.fresh(n_time, [vp, c_double])
        f_setx, f_getx, f_dx, f_z = (self.fresh(n, [vp, vp, sz]) for n in (n_setx, n_getx, n_dx, n_z))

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

        set_x, get_x, get_z = (array_call(f, n) for f, n in ((f_setx, n_setx), (f_getx, n_getx), (f_z, n_z)))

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

    def completed_step(self, time_of: Callable[[], float]) -> Callable[[], bool]:
        """``completed()``: call CompletedIntegratorStep; True when it asks for event mode.

        Unlike the other builders it reads :attr:`instance` at every call, so it can be built
        before instantiation.  ``time_of()`` gives the plant time [s] for the message of the
        :class:`~testbench.plant.errors.FMIStatusError` raised when the FMU asks to terminate.
        """
        flag = self._flag_type
        cname = f"{self.prefix}CompletedIntegratorStep"
        f_completed = self.fresh(cname, [c_void_p, flag, c_void_p, c_void_p])
        ee, te = flag(False), flag(False)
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
