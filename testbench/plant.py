"""Load an FMU and step it in lockstep with the testbench: set inputs, advance dt, read outputs.

:class:`Plant` wraps one FMU instance (FMI 2.0 or 3.0, Model Exchange or Co-Simulation) loaded
through fmpy.  The loop calls it once per sample (typically every 1 ms for thousands of samples),
so the hot path uses value references resolved once, preallocated ctypes buffers and the raw FMI
functions of the shared library; every FMI status is checked in one place
(:meth:`_FmiCalls.check`) and a failure names the FMI function, its status and the FMU's last
log messages.

Model Exchange FMUs are integrated by one of

``"cvode"`` (default)
    SUNDIALS CVODE (BDF, Newton with dense difference-quotient Jacobian) from fmpy's bundled
    libraries, continued from sample to sample with the stop time set to the next sample so it
    never integrates past an input change; state events through CVODE's root finding on the
    event indicators, time events by stopping at them, step events through
    ``CompletedIntegratorStep``.  Suited to the stiff tire (eigenvalues near -1e4 1/s).
``"rk4"`` / ``"euler"``
    Fixed-step explicit methods with ``substeps`` substeps per sample; cheap and deterministic,
    but stable only for ``h = dt / substeps`` below about ``2.8 / |lambda_max|`` (RK4) or
    ``2 / |lambda_max|`` (Euler).  State events are detected by a sign change of an event
    indicator at the end of a substep (not localised inside it).

Co-Simulation FMUs are advanced with ``DoStep``.
"""

from __future__ import annotations

import ctypes
import difflib
import math
import shutil
import zipfile
from collections import deque
from ctypes import byref, c_double, c_int, c_uint, c_void_p
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

from testbench.signals import (
    MappingError,
    SignalMap,
    default_map,
    load_mapping,
    resolve,
)

__all__ = [
    "Plant",
    "PlantError",
    "FMUFileError",
    "FMUPlatformError",
    "FMIStatusError",
    "ParameterError",
    "IntegrationError",
    "PlantStateError",
    "SOLVERS",
    "read_fmu_description",
    "binary_platforms",
]

SOLVERS = ("cvode", "rk4", "euler")
"""Integrators available for Model Exchange FMUs."""

_STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
_REAL = ("Real", "Float64", "Float32")


class PlantError(RuntimeError):
    """Base class of the runtime failures of a plant."""


class FMUFileError(ValueError):
    """The FMU file is missing, not a zip archive, or has no valid modelDescription.xml."""


class FMUPlatformError(FMUFileError):
    """The FMU has no binary for this platform (or for the requested interface)."""


class ParameterError(ValueError):
    """A parameter name, type or value does not fit the FMU."""


class FMIStatusError(PlantError):
    """An FMI function returned Discard, Error or Fatal (or asked to terminate)."""

    def __init__(self, message: str, function: str = "", status: int = 0):
        super().__init__(message)
        self.function = function
        self.status = status


class IntegrationError(PlantError):
    """The Model Exchange integrator failed (e.g. CVODE could not reach the next sample)."""


class PlantStateError(PlantError):
    """A plant method was called in the wrong state (e.g. ``advance`` before ``reset``)."""


# --------------------------------------------------------------------------------------------
# FMU file inspection (no binary loaded)
# --------------------------------------------------------------------------------------------


def read_fmu_description(path: str | Path) -> Any:
    """Read and parse the ``modelDescription.xml`` of an FMU, with clear errors.

    Parameters
    ----------
    path : str or Path
        The ``.fmu`` file.

    Returns
    -------
    fmpy.model_description.ModelDescription

    Raises
    ------
    FMUFileError
        Missing file, not a zip archive, no or unparsable ``modelDescription.xml``,
        FMI version other than 2.0 / 3.0.
    """
    import fmpy

    path = Path(path)
    if not path.is_file():
        raise FMUFileError(f"FMU not found: {path}")
    if not zipfile.is_zipfile(path):
        raise FMUFileError(f"{path} is not an FMU: not a zip archive (corrupt or wrong file?)")
    try:
        with zipfile.ZipFile(path) as zf:
            names = zf.namelist()
            bad = zf.testzip()
    except (zipfile.BadZipFile, OSError) as exc:
        raise FMUFileError(f"{path} is a corrupt zip archive: {exc}") from None
    if bad is not None:
        raise FMUFileError(f"{path} is a corrupt zip archive: member {bad!r} fails its CRC check")
    if "modelDescription.xml" not in names:
        raise FMUFileError(f"{path} is not an FMU: it has no modelDescription.xml at its root")
    try:
        md = fmpy.read_model_description(str(path), validate=False)
    except Exception as exc:  # fmpy raises bare Exception for XML problems
        raise FMUFileError(f"{path}: cannot parse modelDescription.xml: {exc}") from None
    if md.fmiVersion not in ("2.0", "3.0"):
        raise FMUFileError(
            f"{path}: FMI version {md.fmiVersion!r} is not supported; expected 2.0 or 3.0"
        )
    return md


def binary_platforms(path: str | Path) -> list[str]:
    """Platforms the FMU has binaries for (``binaries/<platform>/``), plus ``"c-code"``."""
    import fmpy

    return list(fmpy.supported_platforms(str(path)))


def _this_platform(fmi_version: str) -> str:
    import fmpy

    return fmpy.platform if fmi_version == "2.0" else fmpy.platform_tuple


def _interface_of(md: Any, interface: str | None, path: Path) -> str:
    available = [
        name
        for name, attr in (("ModelExchange", md.modelExchange), ("CoSimulation", md.coSimulation))
        if attr is not None
    ]
    if not available:
        raise FMUFileError(f"{path}: declares neither Model Exchange nor Co-Simulation")
    if interface is None:
        return available[0]
    aliases = {"me": "ModelExchange", "cs": "CoSimulation"}
    wanted = aliases.get(interface.lower(), interface)
    if wanted not in ("ModelExchange", "CoSimulation"):
        raise ValueError(
            f"interface must be 'ModelExchange' ('me') or 'CoSimulation' ('cs'), got {interface!r}"
        )
    if wanted not in available:
        raise FMUFileError(f"{path}: has no {wanted} interface (it offers {', '.join(available)})")
    return wanted


# --------------------------------------------------------------------------------------------
# FMI calls: status checks in one place, raw functions for the hot path
# --------------------------------------------------------------------------------------------


class _FmiCalls:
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
        label = _STATUS[status] if 0 <= status < len(_STATUS) else "illegal status"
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
        label = _STATUS[status] if 0 <= status < len(_STATUS) else str(status)
        text = message.decode("utf-8", "replace") if message else ""
        cat = category.decode("utf-8", "replace") if category else ""
        self.log.append(f"[{label}{'/' + cat if cat else ''}] {text}")


def _realbuf(n: int) -> Any:
    return (c_double * max(n, 1))()


def _vrbuf(vrs: Iterable[int]) -> Any:
    vrs = list(vrs)
    return (c_uint * max(len(vrs), 1))(*vrs)


# --------------------------------------------------------------------------------------------
# Model Exchange integrators
# --------------------------------------------------------------------------------------------


class _CVode:
    """CVODE (BDF + dense Newton) over the FMU's state vector, driven sample by sample.

    Every sample is a fresh initial-value problem: the inputs are held constant over it
    (zero-order hold) and jump between samples, so CVODE is re-initialised (``CVodeReInit``)
    whenever the inputs changed.  Continuing the BDF history across an input jump was
    measured to be ~100x less accurate at the same tolerance on a stiff test system (the
    history carries the pre-jump derivative); CVODE's own first-step estimate
    after the restart did better than reusing the last step size.  The stop time is set to
    the sample end, so CVODE never integrates past an input change.

    The Newton Jacobian comes from the FMU's directional derivatives when it provides them,
    else from difference quotients computed here, and is reused across restarts for up to
    ``JAC_MAX_AGE`` samples: CVODE asks for one after every restart, but the dynamics change
    little over a few milliseconds and a modified Newton iteration only needs an
    approximation.  A second request within one sample (a convergence failure) always gets a
    fresh Jacobian.  This removes ``nx`` right-hand-side evaluations per sample.
    """

    JAC_MAX_AGE = 10

    def __init__(self, plant: "Plant", rtol: float, max_num_steps: int):
        from fmpy.sundials import (
            CV_BDF,
            N_VNew_Serial,
            NV_DATA_S,
            SUN_COMM_NULL,
            SUNContext,
            SUNContext_Create,
            SUNContext_PushErrHandler,
            SUNDenseMatrix,
            SUNErrHandlerFn,
            SUNLinSol_Dense,
        )
        from fmpy.sundials.libraries import sundials_cvode, sundials_nvecserial

        def fn(name: str, argtypes: list, restype: Any = c_int) -> Any:
            f = sundials_cvode[name]  # a fresh function object: our own argtypes
            f.argtypes = argtypes
            f.restype = restype
            return f

        self.p = plant
        nx = plant._nx
        self.nx = max(nx, 1)
        self.dummy = nx == 0
        self.error: str | None = None
        self.callback_exc: BaseException | None = None
        self.mem: Any = None

        self.ctx = SUNContext()
        self._ok("SUNContext_Create", SUNContext_Create(SUN_COMM_NULL, byref(self.ctx)))
        self.y = N_VNew_Serial(self.nx, self.ctx)
        self.abstol = N_VNew_Serial(self.nx, self.ctx)
        self.y_addr = ctypes.cast(self.y, c_void_p).value
        data_of = sundials_nvecserial["N_VGetArrayPointer_Serial"]
        data_of.argtypes = [c_void_p]
        data_of.restype = c_void_p
        self._data_of = data_of
        self._data: dict[int, int] = {}
        self.ydata = data_of(self.y_addr)
        self.yarr = np.ctypeslib.as_array(NV_DATA_S(self.y), (self.nx,))
        atol = np.ctypeslib.as_array(NV_DATA_S(self.abstol), (self.nx,))
        self.load_states()
        atol[:] = rtol * (plant._nominals() if not self.dummy else 1.0)

        create = fn("CVodeCreate", [c_int, c_void_p], c_void_p)
        self.mem = create(CV_BDF, self.ctx)
        if not self.mem:
            raise IntegrationError(f"{plant._label}: CVodeCreate failed")
        rhs_type = ctypes.CFUNCTYPE(c_int, c_double, c_void_p, c_void_p, c_void_p)
        root_type = ctypes.CFUNCTYPE(c_int, c_double, c_void_p, c_void_p, c_void_p)
        self.f_ = rhs_type(self._rhs)
        self.g_ = root_type(self._roots)
        self.eh_ = SUNErrHandlerFn(self._on_error)
        vp = c_void_p
        self._ok("CVodeInit", fn("CVodeInit", [vp, vp, c_double, vp])(
            self.mem, ctypes.cast(self.f_, vp), plant._t, self.y_addr))
        self._ok("CVodeSVtolerances", fn("CVodeSVtolerances", [vp, c_double, vp])(
            self.mem, rtol, ctypes.cast(self.abstol, vp)))
        if plant._nz:
            self._ok("CVodeRootInit", fn("CVodeRootInit", [vp, c_int, vp])(
                self.mem, plant._nz, ctypes.cast(self.g_, vp)))
            self._ok("CVodeSetNoInactiveRootWarn", fn("CVodeSetNoInactiveRootWarn", [vp])(self.mem))
        self.A = SUNDenseMatrix(self.nx, self.nx, self.ctx)
        self.LS = SUNLinSol_Dense(self.y, self.A, self.ctx)
        self._ok("CVodeSetLinearSolver", fn("CVodeSetLinearSolver", [vp, vp, vp])(
            self.mem, ctypes.cast(self.LS, vp), ctypes.cast(self.A, vp)))
        self._ok("CVodeSetMaxNumSteps", fn("CVodeSetMaxNumSteps", [vp, ctypes.c_long])(
            self.mem, max_num_steps))
        if not self.dummy:
            from fmpy.sundials.libraries import sundials_sunmatrixdense

            data_fn = sundials_sunmatrixdense["SUNDenseMatrix_Data"]
            data_fn.argtypes = [vp]
            data_fn.restype = c_void_p
            n = self.nx
            self.jac_data = np.ctypeslib.as_array(
                (c_double * (n * n)).from_address(data_fn(ctypes.cast(self.A, vp))))
            self.jac_cache = np.zeros((n, n))  # row-major copy of the last fresh Jacobian
            self.jac_age = self.JAC_MAX_AGE + 1
            self.jac_fresh_this_sample = False
            self.jac_evals = 0
            self.jac_x = _realbuf(n)
            self.jac_xa = np.ctypeslib.as_array(self.jac_x, (n,))
            self.jac_f0 = _realbuf(n)
            self.jac_f0a = np.ctypeslib.as_array(self.jac_f0, (n,))
            self.jac_col = _realbuf(n)
            self.jac_cola = np.ctypeslib.as_array(self.jac_col, (n,))
            self.jac_seed = _realbuf(n)
            self.jac_seeda = np.ctypeslib.as_array(self.jac_seed, (n,))
            self.jac_nominal = np.array(atol) / rtol
            jac_type = ctypes.CFUNCTYPE(c_int, c_double, c_void_p, c_void_p, c_void_p, c_void_p,
                                        c_void_p, c_void_p, c_void_p)
            self.j_ = jac_type(self._jacobian)
            self._ok("CVodeSetJacFn", fn("CVodeSetJacFn", [vp, vp])(
                self.mem, ctypes.cast(self.j_, vp)))
        self._ok("SUNContext_PushErrHandler", SUNContext_PushErrHandler(self.ctx, self.eh_, None))

        self._set_stop = fn("CVodeSetStopTime", [vp, c_double])
        self._reinit_fn = fn("CVodeReInit", [vp, c_double, vp])
        self._cvode = fn("CVode", [vp, c_double, vp, vp, c_int])
        self._get_long = {
            k: fn(f"CVodeGetNum{k}", [vp, vp])
            for k in ("Steps", "RhsEvals", "LinSolvSetups", "ErrTestFails")
        }
        self.totals = {k: 0 for k in self._get_long}
        self.reinits = 0
        self.tret = c_double(0.0)
        self.tret_addr = ctypes.addressof(self.tret)

    def _ok(self, fname: str, flag: int) -> None:
        if flag < 0:
            detail = f": {self.error}" if self.error else ""
            raise IntegrationError(f"{self.p._label}: {fname} failed with flag {flag}{detail}")

    def _on_error(self, line, func, file, msg, err_code, user_data, ctx) -> None:
        self.error = f"{func.decode()} ({err_code}): {msg.decode()}"

    def load_states(self) -> None:
        if self.dummy:
            self.yarr[:] = 0.0
        else:
            self.p._get_x(self.ydata, self.p._nx)

    def _vec_data(self, vec: int) -> int:
        data = self._data.get(vec)
        if data is None:
            data = self._data[vec] = self._data_of(vec)
        return data

    def _rhs(self, t: float, y: int, ydot: int, user_data: Any) -> int:
        try:
            p = self.p
            if self.dummy:
                p._set_time(t)
                ctypes.c_double.from_address(self._vec_data(ydot)).value = 0.0
            else:
                p._derivatives(t, self._vec_data(y), self._vec_data(ydot), p._nx)
            return 0
        except FMIStatusError as exc:
            if exc.status == 2:  # Discard: ask CVODE for a smaller step
                return 1
            self.callback_exc = exc
            return -1
        except BaseException as exc:  # noqa: BLE001 - re-raised after CVODE returns
            self.callback_exc = exc
            return -1

    def _jacobian(self, t: float, y: int, fy: int, J: Any, user_data: Any,
                  t1: Any, t2: Any, t3: Any) -> int:
        try:
            if self.jac_fresh_this_sample or self.jac_age >= self.JAC_MAX_AGE:
                self._fresh_jacobian(t, y, fy)
            # SUNDIALS dense matrices are column-major
            self.jac_data[:] = self.jac_cache.T.ravel()
            self.jac_fresh_this_sample = True
            return 0
        except BaseException as exc:  # noqa: BLE001 - re-raised after CVODE returns
            self.callback_exc = exc
            return -1

    def _fresh_jacobian(self, t: float, y: int, fy: int | None) -> None:
        """Jacobian at (t, y) into ``jac_cache``; ``fy`` = f(t, y) if known (else evaluated)."""
        p, n = self.p, self.nx
        ctypes.memmove(self.jac_x, self._vec_data(y), 8 * n)
        if p._directional is not None:
            p._set_time(t)
            p._set_x(self.jac_x, n)
            for j in range(n):
                self.jac_seeda[:] = 0.0
                self.jac_seeda[j] = 1.0
                p._directional(self.jac_seed, self.jac_col)
                self.jac_cache[:, j] = self.jac_cola
        else:
            if fy:
                ctypes.memmove(self.jac_f0, self._vec_data(fy), 8 * n)
            else:
                p._derivatives(t, self.jac_x, self.jac_f0, n)
            x = self.jac_xa
            for j in range(n):
                xj = x[j]
                d = 1.5e-8 * max(abs(xj), self.jac_nominal[j])
                x[j] = xj + d
                p._derivatives(t, self.jac_x, self.jac_col, n)
                self.jac_cache[:, j] = (self.jac_cola - self.jac_f0a) / d
                x[j] = xj
        self.jac_age = 0
        self.jac_evals += 1

    def _roots(self, t: float, y: int, gout: int, user_data: Any) -> int:
        try:
            p = self.p
            p._set_time(t)
            if not self.dummy:
                p._set_x(self._vec_data(y), p._nx)
            p._get_z(gout, p._nz)
            return 0
        except BaseException as exc:  # noqa: BLE001
            self.callback_exc = exc
            return -1

    def _counters(self) -> dict[str, int]:
        n = ctypes.c_long()
        out = {}
        for k, f in self._get_long.items():
            f(self.mem, byref(n))
            out[k] = n.value
        return out

    def _accumulate(self) -> None:
        for k, v in self._counters().items():
            self.totals[k] += v

    def reinit(self, t: float) -> None:
        """Restart from the FMU's current states at time t (after an event or input jump)."""
        self._accumulate()
        self.load_states()
        self._ok("CVodeReInit", self._reinit_fn(self.mem, t, self.y_addr))
        self.reinits += 1
        if not self.dummy:
            self.jac_age += 1
            self.jac_fresh_this_sample = False

    def integrate(self, t_target: float) -> tuple[float, bool]:
        """Integrate to ``t_target`` or to the first root; return (time reached, root found)."""
        self._set_stop(self.mem, t_target)
        flag = self._cvode(self.mem, t_target, self.y_addr, self.tret_addr, 1)
        if self.callback_exc is not None:
            exc, self.callback_exc = self.callback_exc, None
            raise exc
        if flag < 0:
            detail = f": {self.error}" if self.error else ""
            raise IntegrationError(
                f"{self.p._label}: CVODE failed (flag {flag}) integrating from "
                f"t={self.p._t:.9g} s to {t_target:.9g} s{detail}"
            )
        t = self.tret.value
        p = self.p
        p._set_time(t)
        if not self.dummy:
            p._set_x(self.ydata, p._nx)
        return t, flag == 2  # CV_ROOT_RETURN

    def stats(self) -> dict[str, int]:
        live = self._counters()  # CVODE's counters restart at every CVodeReInit
        out = {k: self.totals[k] + live[k] for k in live}
        return {
            "steps": out["Steps"],
            "rhs_evaluations": out["RhsEvals"],
            "jacobian_setups": out["LinSolvSetups"],
            "error_test_failures": out["ErrTestFails"],
            "reinits": self.reinits,
            "jacobian_evaluations": 0 if self.dummy else self.jac_evals,
        }

    def free(self) -> None:
        from fmpy.sundials import CVodeFree

        if self.mem:
            CVodeFree(byref(c_void_p(self.mem)))
            self.mem = None


class _FixedStep:
    """Explicit Euler or classical RK4 with ``substeps`` equal substeps per ``advance``."""

    def __init__(self, plant: "Plant", method: str, substeps: int):
        self.p = plant
        self.method = method
        self.substeps = substeps
        n = max(plant._nx, 1)
        self.x = _realbuf(n)
        self.xa = np.ctypeslib.as_array(self.x, (n,))[: plant._nx]
        self.tmp = _realbuf(n)
        self.tmpa = np.ctypeslib.as_array(self.tmp, (n,))[: plant._nx]
        self.k = [_realbuf(n) for _ in range(4)]
        self.ka = [np.ctypeslib.as_array(b, (n,))[: plant._nx] for b in self.k]
        self.z_old = _realbuf(max(plant._nz, 1))
        self.z_new = _realbuf(max(plant._nz, 1))
        self.zo = np.ctypeslib.as_array(self.z_old, (max(plant._nz, 1),))[: plant._nz]
        self.zn = np.ctypeslib.as_array(self.z_new, (max(plant._nz, 1),))[: plant._nz]
        self.n_steps = 0
        self.n_rhs = 0
        self.reinit(plant._t)

    def reinit(self, t: float) -> None:
        p = self.p
        if p._nx:
            p._get_x(self.x, p._nx)
        if p._nz:
            p._get_z(self.z_old, p._nz)

    def _f(self, t: float, xbuf: Any, out: Any) -> None:
        self.p._derivatives(t, xbuf, out, self.p._nx)
        self.n_rhs += 1

    def integrate_span(self, t0: float, t1: float, dt_sample: float) -> tuple[float, bool]:
        """Substeps from t0 toward t1 (h = dt_sample / substeps); stop early at a state event."""
        p = self.p
        h_nom = dt_sample / self.substeps
        t = t0
        while t1 - t > 1e-12 * max(1.0, abs(t1)):
            h = min(h_nom, t1 - t)
            if t1 - (t + h) < 1e-9 * h_nom:
                h = t1 - t
            if p._nx:
                self._substep(t, h)
            t = t + h if t1 - (t + h) > 1e-12 * max(1.0, abs(t1)) else t1
            p._set_time(t)
            if p._nx:
                p._set_x(self.x, p._nx)
            self.n_steps += 1
            if p._nz:
                p._get_z(self.z_new, p._nz)
                crossed = bool(np.any((self.zo > 0) != (self.zn > 0)))
                self.zo[:] = self.zn
                if crossed:
                    return t, True
            if p._completed_step():
                return t, True
        return t, False

    def _substep(self, t: float, h: float) -> None:
        x, k = self.xa, self.ka
        if self.method == "euler":
            self._f(t, self.x, self.k[0])
            x += h * k[0]
            return
        self._f(t, self.x, self.k[0])
        self.tmpa[:] = x + 0.5 * h * k[0]
        self._f(t + 0.5 * h, self.tmp, self.k[1])
        self.tmpa[:] = x + 0.5 * h * k[1]
        self._f(t + 0.5 * h, self.tmp, self.k[2])
        self.tmpa[:] = x + h * k[2]
        self._f(t + h, self.tmp, self.k[3])
        x += (h / 6.0) * (k[0] + 2.0 * k[1] + 2.0 * k[2] + k[3])

    def stats(self) -> dict[str, int]:
        return {"steps": self.n_steps, "rhs_evaluations": self.n_rhs}

    def free(self) -> None:
        pass


# --------------------------------------------------------------------------------------------
# The plant
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Param:
    variable: Any
    value: Any


class Plant:
    """One FMU instance stepped in lockstep with the testbench.

    Build it with :meth:`from_fmu`; then ``reset(t0)``, and per sample
    ``set_inputs({...})``, ``advance(dt)``, ``outputs()``.  Use it as a context manager or
    call :meth:`close` to free the instance and the extracted files.

    Attributes
    ----------
    input_names, output_names : tuple of str
        Testbench signal names, in the order of :meth:`set_input_array` /
        :meth:`output_array`.
    model_description : fmpy ModelDescription
    fmi_version : str
        ``"2.0"`` or ``"3.0"``.
    interface : str
        ``"ModelExchange"`` or ``"CoSimulation"``.
    solver : str or None
        Integrator of a Model Exchange plant (``None`` for Co-Simulation).
    """

    def __init__(self) -> None:  # use Plant.from_fmu
        self._closed = True
        self._instance_alive = False

    # ---------------------------------------------------------------- construction
    @classmethod
    def from_fmu(
        cls,
        path: str | Path,
        signals: SignalMap | str | Path | None = None,
        parameters: Mapping[str, Any] | None = None,
        solver: str = "cvode",
        *,
        interface: str | None = None,
        rtol: float | None = None,
        substeps: int = 10,
        max_num_steps: int = 5000,
        instance_name: str | None = None,
        directional_derivatives: bool = True,
    ) -> "Plant":
        """Load an FMU and prepare it for lockstep stepping (call :meth:`reset` next).

        Parameters
        ----------
        path : str or Path
            The ``.fmu`` file (FMI 2.0 or 3.0).
        signals : SignalMap, str, Path or None
            Signal map, or the path of a TOML mapping file; ``None`` uses the built-in map of
            our plants (identified by the FMU's ``modelName``).
        parameters : mapping of str to value, optional
            Start values by FMU variable name (parameters, or states with an exact start),
            validated against the model description; applied at every :meth:`reset`.
        solver : {"cvode", "rk4", "euler"}
            Integrator for Model Exchange (ignored for Co-Simulation).
        interface : {"ModelExchange", "CoSimulation", "me", "cs"} or None
            Which interface to use when the FMU has both; default Model Exchange.
        rtol : float, optional
            Relative tolerance [-] of CVODE (default 1e-6; absolute tolerance is
            ``rtol * nominal`` per state).  For a Co-Simulation FMU it is passed as the
            experiment tolerance (only when given), for the FMU's own integrator.
        substeps : int
            Substeps per ``advance`` for ``"rk4"``/``"euler"`` (h = dt / substeps).
        max_num_steps : int
            CVODE's limit of internal steps per ``advance``.
        instance_name : str, optional
            FMU instance name (default: the model identifier).
        directional_derivatives : bool
            Let CVODE's Jacobian come from the FMU's directional derivatives when the FMU
            declares them (else, or when False, from difference quotients).

        Raises
        ------
        FMUFileError, FMUPlatformError, MappingError, ParameterError, ValueError
        """
        import fmpy
        from fmpy.fmi2 import FMU2Model, FMU2Slave
        from fmpy.fmi3 import FMU3Model, FMU3Slave

        path = Path(path)
        if solver not in SOLVERS:
            raise ValueError(f"solver must be one of {', '.join(SOLVERS)}, got {solver!r}")
        if not (isinstance(substeps, int) and substeps >= 1):
            raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
        if rtol is not None and not (0.0 < rtol < 1.0):
            raise ValueError(f"rtol must be in (0, 1), got {rtol!r}")

        md = read_fmu_description(path)
        kind = _interface_of(md, interface, path)
        iface = md.modelExchange if kind == "ModelExchange" else md.coSimulation
        platform = _this_platform(md.fmiVersion)
        with zipfile.ZipFile(path) as zf:
            names = set(zf.namelist())
        lib = f"binaries/{platform}/{iface.modelIdentifier}{fmpy.sharedLibraryExtension}"
        if lib not in names:
            have = [p for p in binary_platforms(path) if p != "c-code"]
            has_src = any(n.startswith("sources/") and n.endswith(".c") for n in names)
            hint = (
                f" It carries C sources: build a binary with `python -m fmpy compile {path}`."
                if has_src
                else ""
            )
            raise FMUPlatformError(
                f"{path}: no binary for this platform ({platform}; expected {lib}); "
                f"it has binaries for: {', '.join(have) or 'none'}.{hint}"
            )

        if signals is None:
            smap = default_map(md)
        elif isinstance(signals, SignalMap):
            smap = signals
        else:
            smap = load_mapping(signals)
        variables = resolve(smap, md)

        self = cls()
        self._path = path
        self.model_description = md
        self.fmi_version = md.fmiVersion
        self.interface = kind
        self.solver = solver if kind == "ModelExchange" else None
        self.signal_map = smap
        self._fmi3 = md.fmiVersion == "3.0"
        self._rtol = rtol
        self._substeps = substeps
        self._max_num_steps = max_num_steps
        self._label = f"FMU {path.name} ({md.modelName})"
        self.use_directional_derivatives = bool(directional_derivatives)
        self._params = self._validate_parameters(parameters or {})

        self._unzipdir = Path(fmpy.extract(str(path)))
        self._closed = False
        try:
            cls_ = {
                (False, "ModelExchange"): FMU2Model,
                (False, "CoSimulation"): FMU2Slave,
                (True, "ModelExchange"): FMU3Model,
                (True, "CoSimulation"): FMU3Slave,
            }[(self._fmi3, kind)]
            guid = md.instantiationToken if self._fmi3 else md.guid
            try:
                self._fmu = cls_(
                    guid=guid,
                    unzipDirectory=str(self._unzipdir),
                    modelIdentifier=iface.modelIdentifier,
                    instanceName=instance_name or iface.modelIdentifier,
                )
            except Exception as exc:  # fmpy: missing library or missing FMI function
                raise FMUPlatformError(f"{self._label}: cannot load its binary: {exc}") from None
            self._calls = _FmiCalls(self._fmu, self._fmi3, self._label)
            self._bind(smap, variables)
        except BaseException:
            self._remove_files()
            raise
        self._t = 0.0
        self._integrator: Any = None
        self._cs_dt: float | None = None
        return self

    def _validate_parameters(self, parameters: Mapping[str, Any]) -> tuple[_Param, ...]:
        md = self.model_description
        variables = {v.name: v for v in md.modelVariables}
        settable = [
            v.name
            for v in md.modelVariables
            if v.causality in ("parameter", "input")
            or (v.initial in ("exact", "approx") and v.variability != "constant")
        ]
        problems: list[str] = []
        out: list[_Param] = []
        for name, value in parameters.items():
            var = variables.get(name)
            if var is None:
                close = difflib.get_close_matches(name, settable, n=5, cutoff=0.6)
                hint = f" Close matches: {', '.join(close)}." if close else ""
                problems.append(f"unknown parameter {name!r}.{hint}")
                continue
            if (
                var.variability == "constant"
                or var.causality in ("calculatedParameter", "independent")
                or var.initial == "calculated"
                or (var.causality in ("output", "local") and var.initial not in ("exact", "approx"))
            ):
                problems.append(
                    f"{name!r} (causality {var.causality}, variability {var.variability}, "
                    f"initial {var.initial}) cannot be given a start value"
                )
                continue
            try:
                converted = _convert(var, value)
            except ParameterError as exc:
                problems.append(str(exc))
                continue
            out.append(_Param(var, converted))
        if problems:
            raise ParameterError(
                f"{self._label if hasattr(self, '_label') else md.modelName}: bad parameters:\n  - "
                + "\n  - ".join(problems)
            )
        return tuple(out)

    def _bind(self, smap: SignalMap, variables: Mapping[str, Any]) -> None:
        calls, md = self._calls, self.model_description
        fmi3 = self._fmi3
        self.input_names = smap.input_signals
        self.output_names = smap.output_signals
        self._in_index = {s: k for k, s in enumerate(self.input_names)}

        def floats(bindings):
            vars_ = [variables[b.variable] for b in bindings]
            if any(v.type == "Float32" for v in vars_):
                raise MappingError(
                    f"{self._label}: Float32 signals are not supported; map Float64 variables"
                )
            return vars_

        in_vars = floats(smap.inputs)
        out_vars = floats(smap.outputs)
        self._in_vr = _vrbuf(v.valueReference for v in in_vars)
        self._out_vr = _vrbuf(v.valueReference for v in out_vars)
        self._n_in, self._n_out = len(in_vars), len(out_vars)
        self._in_buf = _realbuf(self._n_in)
        self._out_buf = _realbuf(self._n_out)
        self._in_arr = np.ctypeslib.as_array(self._in_buf, (max(self._n_in, 1),))[: self._n_in]
        self._out_arr = np.ctypeslib.as_array(self._out_buf, (max(self._n_out, 1),))[: self._n_out]
        self._in_scale = np.array([b.scale for b in smap.inputs])
        self._in_offset = np.array([b.offset for b in smap.inputs])
        self._out_scale = np.array([b.scale for b in smap.outputs])
        self._out_offset = np.array([b.offset for b in smap.outputs])
        self._in_identity = all(b.is_identity for b in smap.inputs)
        self._out_identity = all(b.is_identity for b in smap.outputs)
        self._in_discrete = any(v.variability == "discrete" for v in in_vars)
        self._in_written = np.full(self._n_in, np.nan)
        self._inputs_changed = False
        self._inputs_dirty = False
        starts = [float(v.start) if v.start is not None else 0.0 for v in in_vars]
        self._in_signal = np.array(
            [s * b.scale + b.offset for s, b in zip(starts, smap.inputs)], dtype=float
        )

        self._nx = len(md.derivatives) if self.interface == "ModelExchange" else 0
        self._provides_directional = (
            self.interface == "ModelExchange" and self.use_directional_derivatives
            and _provides_directional_derivatives(self._path, self._fmi3, md)
        )
        self._nz = (md.numberOfEventIndicators or 0) if self.interface == "ModelExchange" else 0
        if self.interface == "ModelExchange":
            me = md.modelExchange
            self._needs_completed = not (
                getattr(me, "completedIntegratorStepNotNeeded", False)
            ) if fmi3 else bool(getattr(me, "needsCompletedIntegratorStep", True))
            self._enter_event = c_int(0)
            self._terminate = c_int(0)
            cname = "fmi3CompletedIntegratorStep" if fmi3 else "fmi2CompletedIntegratorStep"
            f_completed = calls.fresh(cname, [c_void_p, ctypes.c_bool if fmi3 else c_int,
                                              c_void_p, c_void_p])
            if fmi3:
                self._enter_event = ctypes.c_bool(False)
                self._terminate = ctypes.c_bool(False)
            ee, te = self._enter_event, self._terminate
            ee_addr, te_addr = ctypes.addressof(ee), ctypes.addressof(te)
            check = calls.check

            def completed() -> bool:
                ee.value = False
                te.value = False
                st = f_completed(calls.instance, True, ee_addr, te_addr)
                if st:
                    check(cname, st)
                if te.value:
                    raise FMIStatusError(
                        f"{self._label}: {cname} asked to terminate at t={self._t:.9g} s",
                        cname,
                    )
                return bool(ee.value)

            self._completed_step = completed if self._needs_completed else (lambda: False)

    def _nominals(self) -> np.ndarray:
        buf = _realbuf(self._nx)
        name = (
            "fmi3GetNominalsOfContinuousStates" if self._fmi3
            else "fmi2GetNominalsOfContinuousStates"
        )
        self._calls.call(name, buf, self._nx)
        nom = np.ctypeslib.as_array(buf, (max(self._nx, 1),))[: self._nx].copy()
        nom[~(nom > 0)] = 1.0
        return nom

    # ---------------------------------------------------------------- life cycle
    def reset(self, t0: float = 0.0, inputs: Mapping[str, float] | None = None) -> None:
        """(Re)instantiate and initialise the FMU at time ``t0`` [s].

        Parameters
        ----------
        t0 : float
            Start time [s].
        inputs : mapping of signal to value, optional
            Input values applied during initialisation (otherwise the last values set, or the
            FMU's start values).
        """
        self._require_open()
        if not math.isfinite(t0):
            raise ValueError(f"t0 must be finite, got {t0!r}")
        if inputs:
            self._store_inputs(inputs)
        self._free_instance()
        self._instantiate()
        calls = self._calls
        for p in self._params:
            self._set_start(p.variable, p.value)
        self._write_inputs()
        # the tolerance is handed to a co-simulation FMU's own integrator (when given)
        tol_given = self.interface == "CoSimulation" and self._rtol is not None
        tol = c_double(self._rtol if tol_given else 0.0)
        if self._fmi3:
            calls.call("fmi3EnterInitializationMode", tol_given, tol, c_double(t0),
                       False, c_double(0.0))
            calls.call("fmi3ExitInitializationMode")
        else:
            calls.call("fmi2SetupExperiment", int(tol_given), tol, c_double(t0), 0, c_double(0.0))
            calls.call("fmi2EnterInitializationMode")
            calls.call("fmi2ExitInitializationMode")
        self._t = float(t0)
        self._next_event = math.inf
        self._cs_dt = None
        if self.interface == "ModelExchange":
            self._event_iteration(initial=True)
            if self.solver == "cvode":
                self._integrator = _CVode(self, self._rtol or 1e-6, self._max_num_steps)
            else:
                self._integrator = _FixedStep(self, self.solver, self._substeps)
        self._inputs_dirty = False
        self._inputs_changed = False

    def _instantiate(self) -> None:
        from fmpy import calloc, free
        from fmpy.logging import addLoggerProxy

        calls, fmu = self._calls, self._fmu
        try:
            if self._fmi3:
                fmu.instantiate(visible=False, loggingOn=False, logMessage=calls.log3)
            else:
                from fmpy.fmi2 import (
                    fmi2CallbackAllocateMemoryTYPE,
                    fmi2CallbackFreeMemoryTYPE,
                    fmi2CallbackFunctions,
                    fmi2CallbackLoggerTYPE,
                )

                cb = fmi2CallbackFunctions()
                cb.logger = fmi2CallbackLoggerTYPE(calls.log2)
                cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
                cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
                addLoggerProxy(byref(cb))
                self._callbacks = cb
                fmu.instantiate(visible=False, callbacks=cb, loggingOn=False)
        except Exception as exc:
            tail = ("; FMU log: " + " | ".join(calls.log)) if calls.log else ""
            raise FMIStatusError(
                f"{self._label}: instantiation failed ({exc}){tail}",
                "fmi3Instantiate" if self._fmi3 else "fmi2Instantiate",
            ) from None
        calls.instance = fmu.component
        self._instance_alive = True
        self._make_hot_path()

    def _make_hot_path(self) -> None:
        """Closures over the raw FMI functions of this instance, one status check each."""
        calls, fmi3 = self._calls, self._fmi3
        inst = calls.instance
        check = calls.check
        vp, sz = c_void_p, ctypes.c_size_t
        if fmi3:
            gname, sname = "fmi3GetFloat64", "fmi3SetFloat64"
            get = calls.fresh(gname, [vp, vp, sz, vp, sz])
            set_ = calls.fresh(sname, [vp, vp, sz, vp, sz])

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
            get = calls.fresh(gname, [vp, vp, sz, vp])
            set_ = calls.fresh(sname, [vp, vp, sz, vp])

            def get_real(vr: Any, n: int, buf: Any) -> None:
                st = get(inst, vr, n, buf)
                if st:
                    check(gname, st)

            def set_real(vr: Any, n: int, buf: Any) -> None:
                st = set_(inst, vr, n, buf)
                if st:
                    check(sname, st)

        self._get_real, self._set_real = get_real, set_real
        if self.interface != "ModelExchange":
            return
        p = "fmi3" if fmi3 else "fmi2"
        n_time, n_setx, n_getx, n_dx, n_z = (
            f"{p}SetTime", f"{p}SetContinuousStates", f"{p}GetContinuousStates",
            f"{p}GetContinuousStateDerivatives" if fmi3 else "fmi2GetDerivatives",
            f"{p}GetEventIndicators",
        )
        f_time = calls.fresh(n_time, [vp, c_double])
        f_setx, f_getx, f_dx, f_z = (
            calls.fresh(n, [vp, vp, sz]) for n in (n_setx, n_getx, n_dx, n_z)
        )

        def set_time(t: float) -> None:
            st = f_time(inst, t)
            if st:
                check(n_time, st)

        def set_x(buf: Any, n: int) -> None:
            st = f_setx(inst, buf, n)
            if st:
                check(n_setx, st)

        def get_x(buf: Any, n: int) -> None:
            st = f_getx(inst, buf, n)
            if st:
                check(n_getx, st)

        def get_dx(buf: Any, n: int) -> None:
            st = f_dx(inst, buf, n)
            if st:
                check(n_dx, st)

        def get_z(buf: Any, n: int) -> None:
            st = f_z(inst, buf, n)
            if st:
                check(n_z, st)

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

        self._set_time, self._set_x, self._get_x = set_time_tracked, set_x, get_x
        self._get_dx, self._get_z, self._derivatives = get_dx, get_z, derivatives
        self._directional = None
        if self._provides_directional and self._nx:
            md = self.model_description
            dvr = _vrbuf(d.variable.valueReference for d in md.derivatives)
            xvr = _vrbuf(d.variable.derivative.valueReference for d in md.derivatives)
            nx = self._nx
            n_dd = f"{p}GetDirectionalDerivative"
            if fmi3:
                f_dd = calls.fresh(n_dd, [vp, vp, sz, vp, sz, vp, sz, vp, sz])

                def directional(seed: Any, out: Any) -> None:
                    st = f_dd(inst, dvr, nx, xvr, nx, seed, nx, out, nx)
                    if st:
                        check(n_dd, st)
            else:
                f_dd = calls.fresh(n_dd, [vp, vp, sz, vp, sz, vp, vp])

                def directional(seed: Any, out: Any) -> None:
                    st = f_dd(inst, dvr, nx, xvr, nx, seed, out)
                    if st:
                        check(n_dd, st)

            self._directional = directional

    def _set_start(self, var: Any, value: Any) -> None:
        from fmpy.fmi1 import FMICallException

        fmu = self._fmu
        vr = [var.valueReference]
        t = var.type
        try:
            if t in _REAL:
                (fmu.setReal if not self._fmi3 else
                 (fmu.setFloat64 if t == "Float64" else fmu.setFloat32))(vr, [value])
            elif t == "Boolean":
                fmu.setBoolean(vr, [value])
            elif t == "String":
                fmu.setString(vr, [value])
            elif not self._fmi3:
                fmu.setInteger(vr, [value])
            else:
                setter = "setInt64" if t == "Enumeration" else f"set{t}"
                getattr(fmu, setter)(vr, [value])
        except FMICallException as exc:
            tail = ("; FMU log: " + " | ".join(self._calls.log)) if self._calls.log else ""
            raise FMIStatusError(
                f"{self._label}: setting {var.name} = {value!r} failed: {exc}{tail}",
                exc.function, exc.status,
            ) from None

    def _event_iteration(self, initial: bool = False) -> None:
        """Event mode: iterate discrete states, go back to continuous time, reinit if needed."""
        calls = self._calls
        changed = False
        if self._fmi3:
            b = [ctypes.c_bool(False) for _ in range(5)]
            nxt = c_double(0.0)
            if not initial:
                calls.call("fmi3EnterEventMode")
            f = calls.raw("fmi3UpdateDiscreteStates")
            for _ in range(1000):
                for x in b:
                    x.value = False
                status = f(calls.instance, *(byref(x) for x in b), byref(nxt))
                calls.check("fmi3UpdateDiscreteStates", status)
                need, term, _nominals, values, defined = (x.value for x in b)
                changed |= values
                if term:
                    raise FMIStatusError(
                        f"{self._label}: fmi3UpdateDiscreteStates asked to terminate at "
                        f"t={self._t:.9g} s", "fmi3UpdateDiscreteStates")
                if not need:
                    break
            else:
                raise IntegrationError(
                    f"{self._label}: event iteration did not converge at t={self._t:.9g} s")
            self._next_event = nxt.value if defined else math.inf
            calls.call("fmi3EnterContinuousTimeMode")
        else:
            from fmpy.fmi2 import fmi2EventInfo

            info = fmi2EventInfo()
            if not initial:
                calls.call("fmi2EnterEventMode")
            info.newDiscreteStatesNeeded = 1
            for _ in range(1000):
                if not info.newDiscreteStatesNeeded:
                    break
                calls.call("fmi2NewDiscreteStates", byref(info))
                changed |= bool(info.valuesOfContinuousStatesChanged)
                if info.terminateSimulation:
                    raise FMIStatusError(
                        f"{self._label}: fmi2NewDiscreteStates asked to terminate at "
                        f"t={self._t:.9g} s", "fmi2NewDiscreteStates")
            else:
                raise IntegrationError(
                    f"{self._label}: event iteration did not converge at t={self._t:.9g} s")
            self._next_event = info.nextEventTime if info.nextEventTimeDefined else math.inf
            calls.call("fmi2EnterContinuousTimeMode")
        # the equations may have changed at the event: restart the integrator from here
        # (CVODE's history would otherwise carry the pre-event dynamics)
        if not initial and self._integrator is not None:
            self._integrator.reinit(self._t)

    # ---------------------------------------------------------------- stepping
    @property
    def time(self) -> float:
        """Current plant time [s]."""
        return self._t

    def _store_inputs(self, values: Mapping[str, float]) -> None:
        idx = self._in_index
        arr = self._in_signal
        for name, value in values.items():
            k = idx.get(name)
            if k is None:
                close = difflib.get_close_matches(name, self.input_names, n=5, cutoff=0.6)
                hint = f" Close matches: {', '.join(close)}." if close else ""
                raise KeyError(
                    f"{self._label}: {name!r} is not an input signal of this plant "
                    f"(inputs: {', '.join(self.input_names)}).{hint}"
                )
            arr[k] = value

    def _write_inputs(self) -> None:
        if not self._n_in:
            return
        if self._in_identity:
            self._in_arr[:] = self._in_signal
        else:
            self._in_arr[:] = (self._in_signal - self._in_offset) / self._in_scale
        if not np.all(np.isfinite(self._in_arr)):
            bad = [n for n, v in zip(self.input_names, self._in_signal) if not math.isfinite(v)]
            raise ValueError(f"{self._label}: non-finite input value for {', '.join(bad)}")
        if not np.array_equal(self._in_arr, self._in_written):
            self._inputs_changed = True
            self._in_written[:] = self._in_arr
        self._set_real(self._in_vr, self._n_in, self._in_buf)

    def set_inputs(self, values: Mapping[str, float]) -> None:
        """Set input signals (testbench names and units); unnamed inputs keep their values.

        Raises
        ------
        KeyError
            For a name that is not an input signal (with close matches).
        ValueError
            For a non-finite value.
        """
        self._require_instance()
        self._store_inputs(values)
        self._write_inputs()
        self._inputs_dirty = self._in_discrete

    def set_input_array(self, values: Any) -> None:
        """Set all inputs at once, ordered as :attr:`input_names` (faster than a dict)."""
        self._require_instance()
        self._in_signal[:] = values
        self._write_inputs()
        self._inputs_dirty = self._in_discrete

    def advance(self, dt: float) -> None:
        """Integrate (ME) or ``DoStep`` (CS) from :attr:`time` to ``time + dt`` [s]."""
        if self._integrator is None and self.interface == "ModelExchange":
            self._require_instance()
        if not dt > 0.0:
            raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
        if self.interface == "CoSimulation":
            self._do_step(dt)
            return
        if self._inputs_dirty:
            self._event_iteration()  # discrete inputs changed: includes a restart
            self._inputs_dirty = False
        elif self._inputs_changed and isinstance(self._integrator, _CVode):
            self._integrator.reinit(self._t)
        self._inputs_changed = False
        t_end = self._t + dt
        integ = self._integrator
        cvode = isinstance(integ, _CVode)
        while self._t < t_end:
            target = t_end
            time_event = self._t < self._next_event <= t_end + 1e-12 * max(1.0, abs(t_end))
            if time_event:
                target = min(self._next_event, t_end)
            if cvode:
                t, root = integ.integrate(target)
                step_event = self._completed_step()
            else:
                t, root = integ.integrate_span(self._t, target, dt)
                step_event = False
            self._t = t
            reached = t >= target - 1e-12 * max(1.0, abs(target))
            if reached:
                self._t = target
            if root or step_event or (time_event and reached):
                self._event_iteration()
            if reached and target == t_end:
                break
        self._t = t_end

    def _do_step(self, dt: float) -> None:
        cs = self.model_description.coSimulation
        if self._cs_dt is None:
            self._cs_dt = dt
        elif not cs.canHandleVariableCommunicationStepSize and abs(dt - self._cs_dt) > 1e-12 * dt:
            raise ValueError(
                f"{self._label}: this co-simulation FMU cannot handle a variable step size; "
                f"it was stepped with dt={self._cs_dt!r} s, now {dt!r} s"
            )
        calls = self._calls
        if self._fmi3:
            if not hasattr(self, "_cs_flags"):
                self._cs_flags = [ctypes.c_bool(False) for _ in range(3)]
                self._cs_last = c_double(0.0)
                self._f_do_step = calls.raw("fmi3DoStep")
            fl = self._cs_flags
            self._calls.check(
                "fmi3DoStep",
                self._f_do_step(calls.instance, c_double(self._t), c_double(dt), True,
                                byref(fl[0]), byref(fl[1]), byref(fl[2]), byref(self._cs_last)),
            )
            if fl[1].value:
                raise FMIStatusError(
                    f"{self._label}: fmi3DoStep asked to terminate at t={self._t:.9g} s",
                    "fmi3DoStep")
            if fl[2].value:
                raise FMIStatusError(
                    f"{self._label}: fmi3DoStep returned early at t={self._cs_last.value:.9g} s "
                    f"(requested {self._t + dt:.9g} s)", "fmi3DoStep")
        else:
            if not hasattr(self, "_f_do_step"):
                self._f_do_step = calls.raw("fmi2DoStep")
            status = self._f_do_step(calls.instance, c_double(self._t), c_double(dt), 1)
            calls.check("fmi2DoStep", status)
        self._t += dt

    def outputs(self) -> dict[str, float]:
        """Current output signals (testbench names and units)."""
        return dict(zip(self.output_names, self.output_array().tolist()))

    def output_array(self) -> np.ndarray:
        """Current outputs as a new array ordered as :attr:`output_names`."""
        self._require_instance()
        if self._n_out:
            self._get_real(self._out_vr, self._n_out, self._out_buf)
        if self._out_identity:
            return self._out_arr.copy()
        return self._out_arr * self._out_scale + self._out_offset

    def stats(self) -> dict[str, Any]:
        """Integrator counters since the last reset and the number of FMU warnings."""
        s = self._integrator.stats() if self._integrator is not None else {}
        s["fmu_warnings"] = self._calls.warnings
        return s

    # ---------------------------------------------------------------- teardown
    def _require_open(self) -> None:
        if self._closed:
            raise PlantStateError("the plant is closed")

    def _require_instance(self) -> None:
        self._require_open()
        if not self._instance_alive:
            raise PlantStateError(f"{self._label}: call reset(t0) before stepping the plant")

    def _free_instance(self) -> None:
        if self._integrator is not None:
            self._integrator.free()
            self._integrator = None
        if self._instance_alive:
            self._instance_alive = False
            try:
                self._fmu.fmi3Terminate(self._fmu.component) if self._fmi3 else \
                    self._fmu.fmi2Terminate(self._fmu.component)
            except Exception:  # noqa: BLE001 - terminating a failed instance may fail too
                pass
            if self._fmi3:
                self._fmu.fmi3FreeInstance(self._fmu.component)
            else:
                self._fmu.fmi2FreeInstance(self._fmu.component)
            self._calls.instance = None

    def _remove_files(self) -> None:
        if getattr(self, "_unzipdir", None) is not None:
            shutil.rmtree(self._unzipdir, ignore_errors=True)
            self._unzipdir = None

    def close(self) -> None:
        """Free the FMU instance, unload its library and delete the extracted files."""
        if self._closed:
            return
        self._closed = True
        try:
            self._free_instance()
            try:
                self._fmu.freeLibrary()
            except Exception:  # noqa: BLE001
                pass
        finally:
            self._remove_files()

    def __enter__(self) -> "Plant":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # noqa: BLE001
            pass

    def __repr__(self) -> str:
        if not hasattr(self, "_label"):
            return "Plant(<unloaded>)"
        return (
            f"Plant({self._label}, FMI {self.fmi_version} {self.interface}, "
            f"solver={self.solver}, t={self._t:g} s)"
        )


def _provides_directional_derivatives(path: Path, fmi3: bool, md: Any) -> bool:
    """Whether the ME interface declares directional derivatives (fmpy reads only FMI 2's)."""
    if not fmi3:
        return bool(md.modelExchange.providesDirectionalDerivative)
    import xml.etree.ElementTree as ET

    with zipfile.ZipFile(path) as zf:
        root = ET.fromstring(zf.read("modelDescription.xml"))
    me = root.find("ModelExchange")
    return me is not None and me.get("providesDirectionalDerivatives") in ("true", "1")


def _convert(var: Any, value: Any) -> Any:
    """Convert a parameter value to the FMU variable's type, checking min/max."""
    t = var.type
    name = var.name
    if t in _REAL:
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
            raise ParameterError(f"{name!r} expects a real number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ParameterError(f"{name!r} must be finite, got {value!r}")
    elif t == "Boolean":
        if not isinstance(value, (bool, np.bool_)):
            raise ParameterError(f"{name!r} expects a boolean, got {value!r}")
        value = bool(value)
    elif t == "String":
        if not isinstance(value, str):
            raise ParameterError(f"{name!r} expects a string, got {value!r}")
        return value
    elif t in ("Binary", "Clock"):
        raise ParameterError(f"{name!r} is of type {t}, which cannot be set as a parameter")
    else:
        if isinstance(value, (bool, np.bool_)) or not (
            isinstance(value, (int, np.integer))
            or (isinstance(value, float) and value.is_integer())
        ):
            raise ParameterError(f"{name!r} expects an integer ({t}), got {value!r}")
        value = int(value)
    for bound, op in (("min", lambda v, b: v < b), ("max", lambda v, b: v > b)):
        limit = getattr(var, bound, None)
        if limit is not None and t != "Boolean":
            try:
                b = float(limit)
            except (TypeError, ValueError):
                continue
            if op(value, b):
                raise ParameterError(f"{name!r} = {value!r} is outside [{var.min}, {var.max}]")
    return value
