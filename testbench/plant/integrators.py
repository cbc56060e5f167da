"""Integrators of Model Exchange plants, driven sample by sample by :class:`testbench.plant.Plant`.

``"cvode"`` (:class:`CVodeIntegrator`)
    SUNDIALS CVODE (BDF, Newton with a dense Jacobian) from fmpy's bundled libraries, with the
    stop time at the sample end and CVODE's root finding on the event indicators.
``"rk4"`` / ``"euler"`` (:class:`FixedStepIntegrator`)
    Fixed-step explicit methods with ``substeps`` substeps per sample; a state event is a sign
    change of an event indicator at the end of a substep.

Both see the FMU only through a :class:`testbench.plant.model.ModelExchangeModel` (sizes and
status-checked FMI closures); the plant handles events and time events between their calls.
"""

from __future__ import annotations

import ctypes
from ctypes import byref, c_double, c_int, c_void_p
from typing import Any

import numpy as np

from testbench.plant.errors import FMIStatusError, IntegrationError
from testbench.plant.fmi_calls import real_buffer
from testbench.plant.model import ModelExchangeModel

__all__ = ["ME_SOLVERS", "CVodeIntegrator", "FixedStepIntegrator"]

ME_SOLVERS = ("cvode", "rk4", "euler")
"""Integrators available for Model Exchange FMUs."""


def _cvode_fn(name: str, argtypes: list, restype: Any = c_int) -> Any:
    """A fresh function object of fmpy's CVODE library with our own argtypes."""
    from fmpy.sundials.libraries import sundials_cvode

    f = sundials_cvode[name]
    f.argtypes = argtypes
    f.restype = restype
    return f


class CVodeIntegrator:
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

    def __init__(self, model: ModelExchangeModel, t0: float, rtol: float, max_num_steps: int):
        from fmpy.sundials import (
            NV_DATA_S,
            SUN_COMM_NULL,
            N_VNew_Serial,
            SUNContext,
            SUNContext_Create,
            SUNContext_PushErrHandler,
        )
        from fmpy.sundials.libraries import sundials_nvecserial

        self.m = model
        self.t = t0  # time of the last restart or integration [s]
        nx = model.nx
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
        atol[:] = rtol * (model.nominals() if not self.dummy else 1.0)
        self._create_cvode(t0, rtol, max_num_steps)
        if not self.dummy:
            self._set_jacobian(np.array(atol) / rtol)
        self._ok("SUNContext_PushErrHandler", SUNContext_PushErrHandler(self.ctx, self.eh_, None))

        self._set_stop = _cvode_fn("CVodeSetStopTime", [c_void_p, c_double])
        self._reinit_fn = _cvode_fn("CVodeReInit", [c_void_p, c_double, c_void_p])
        self._cvode = _cvode_fn("CVode", [c_void_p, c_double, c_void_p, c_void_p, c_int])
        self._get_long = {
            k: _cvode_fn(f"CVodeGetNum{k}", [c_void_p, c_void_p])
            for k in ("Steps", "RhsEvals", "LinSolvSetups", "ErrTestFails")
        }
        self.totals = {k: 0 for k in self._get_long}
        self.reinits = 0
        self.tret = c_double(0.0)
        self.tret_addr = ctypes.addressof(self.tret)

    def _create_cvode(self, t0: float, rtol: float, max_num_steps: int) -> None:
        """CVODE memory (BDF), tolerances, root functions, dense linear solver, error handler."""
        from fmpy.sundials import (
            CV_BDF,
            SUNDenseMatrix,
            SUNErrHandlerFn,
            SUNLinSol_Dense,
        )

        fn, vp = _cvode_fn, c_void_p
        self.mem = fn("CVodeCreate", [c_int, c_void_p], c_void_p)(CV_BDF, self.ctx)
        if not self.mem:
            raise IntegrationError(f"{self.m.label}: CVodeCreate failed")
        rhs_type = ctypes.CFUNCTYPE(c_int, c_double, c_void_p, c_void_p, c_void_p)
        root_type = ctypes.CFUNCTYPE(c_int, c_double, c_void_p, c_void_p, c_void_p)
        self.f_ = rhs_type(self._rhs)
        self.g_ = root_type(self._roots)
        self.eh_ = SUNErrHandlerFn(self._on_error)
        self._ok(
            "CVodeInit", fn("CVodeInit", [vp, vp, c_double, vp])(self.mem, ctypes.cast(self.f_, vp), t0, self.y_addr)
        )
        self._ok(
            "CVodeSVtolerances",
            fn("CVodeSVtolerances", [vp, c_double, vp])(self.mem, rtol, ctypes.cast(self.abstol, vp)),
        )
        if self.m.nz:
            self._ok(
                "CVodeRootInit", fn("CVodeRootInit", [vp, c_int, vp])(self.mem, self.m.nz, ctypes.cast(self.g_, vp))
            )
            self._ok("CVodeSetNoInactiveRootWarn", fn("CVodeSetNoInactiveRootWarn", [vp])(self.mem))
        self.A = SUNDenseMatrix(self.nx, self.nx, self.ctx)
        self.LS = SUNLinSol_Dense(self.y, self.A, self.ctx)
        self._ok(
            "CVodeSetLinearSolver",
            fn("CVodeSetLinearSolver", [vp, vp, vp])(self.mem, ctypes.cast(self.LS, vp), ctypes.cast(self.A, vp)),
        )
        self._ok("CVodeSetMaxNumSteps", fn("CVodeSetMaxNumSteps", [vp, ctypes.c_long])(self.mem, max_num_steps))

    def _set_jacobian(self, nominal: np.ndarray) -> None:
        """Our Jacobian function and its buffers (``nominal``: state scales of the quotients)."""
        from fmpy.sundials.libraries import sundials_sunmatrixdense

        vp = c_void_p
        data_fn = sundials_sunmatrixdense["SUNDenseMatrix_Data"]
        data_fn.argtypes = [vp]
        data_fn.restype = c_void_p
        n = self.nx
        self.jac_data = np.ctypeslib.as_array((c_double * (n * n)).from_address(data_fn(ctypes.cast(self.A, vp))))
        self.jac_cache = np.zeros((n, n))  # row-major copy of the last fresh Jacobian
        self.jac_age = self.JAC_MAX_AGE + 1
        self.jac_fresh_this_sample = False
        self.jac_evals = 0
        self.jac_x = real_buffer(n)
        self.jac_xa = np.ctypeslib.as_array(self.jac_x, (n,))
        self.jac_f0 = real_buffer(n)
        self.jac_f0a = np.ctypeslib.as_array(self.jac_f0, (n,))
        self.jac_col = real_buffer(n)
        self.jac_cola = np.ctypeslib.as_array(self.jac_col, (n,))
        self.jac_seed = real_buffer(n)
        self.jac_seeda = np.ctypeslib.as_array(self.jac_seed, (n,))
        self.jac_nominal = nominal
        jac_type = ctypes.CFUNCTYPE(
            c_int, c_double, c_void_p, c_void_p, c_void_p, c_void_p, c_void_p, c_void_p, c_void_p
        )
        self.j_ = jac_type(self._jacobian)
        self._ok("CVodeSetJacFn", _cvode_fn("CVodeSetJacFn", [vp, vp])(self.mem, ctypes.cast(self.j_, vp)))

    def _ok(self, fname: str, flag: int) -> None:
        if flag < 0:
            detail = f": {self.error}" if self.error else ""
            raise IntegrationError(f"{self.m.label}: {fname} failed with flag {flag}{detail}")

    def _on_error(self, line, func, file, msg, err_code, user_data, ctx) -> None:
        self.error = f"{func.decode()} ({err_code}): {msg.decode()}"

    def load_states(self) -> None:
        if self.dummy:
            self.yarr[:] = 0.0
        else:
            self.m.get_x(self.ydata, self.m.nx)

    def _vec_data(self, vec: int) -> int:
        data = self._data.get(vec)
        if data is None:
            data = self._data[vec] = self._data_of(vec)
        return data

    def _rhs(self, t: float, y: int, ydot: int, user_data: Any) -> int:
        try:
            m = self.m
            if self.dummy:
                m.set_time(t)
                ctypes.c_double.from_address(self._vec_data(ydot)).value = 0.0
            else:
                m.derivatives(t, self._vec_data(y), self._vec_data(ydot), m.nx)
            return 0
        except FMIStatusError as exc:
            if exc.status == 2:  # Discard: ask CVODE for a smaller step
                return 1
            self.callback_exc = exc
            return -1
        except BaseException as exc:  # noqa: BLE001 - re-raised after CVODE returns
            self.callback_exc = exc
            return -1

    def _jacobian(self, t: float, y: int, fy: int, J: Any, user_data: Any, t1: Any, t2: Any, t3: Any) -> int:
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
        m, n = self.m, self.nx
        ctypes.memmove(self.jac_x, self._vec_data(y), 8 * n)
        if m.directional is not None:
            m.set_time(t)
            m.set_x(self.jac_x, n)
            for j in range(n):
                self.jac_seeda[:] = 0.0
                self.jac_seeda[j] = 1.0
                m.directional(self.jac_seed, self.jac_col)
                self.jac_cache[:, j] = self.jac_cola
        else:
            if fy:
                ctypes.memmove(self.jac_f0, self._vec_data(fy), 8 * n)
            else:
                m.derivatives(t, self.jac_x, self.jac_f0, n)
            x = self.jac_xa
            for j in range(n):
                xj = x[j]
                d = 1.5e-8 * max(abs(xj), self.jac_nominal[j])
                x[j] = xj + d
                m.derivatives(t, self.jac_x, self.jac_col, n)
                self.jac_cache[:, j] = (self.jac_cola - self.jac_f0a) / d
                x[j] = xj
        self.jac_age = 0
        self.jac_evals += 1

    def _roots(self, t: float, y: int, gout: int, user_data: Any) -> int:
        try:
            m = self.m
            m.set_time(t)
            if not self.dummy:
                m.set_x(self._vec_data(y), m.nx)
            m.get_z(gout, m.nz)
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
        self.t = t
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
                f"{self.m.label}: CVODE failed (flag {flag}) integrating from "
                f"t={self.t:.9g} s to {t_target:.9g} s{detail}"
            )
        t = self.t = self.tret.value
        self.m.set_time(t)
        if not self.dummy:
            self.m.set_x(self.ydata, self.m.nx)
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


class FixedStepIntegrator:
    """Explicit Euler or classical RK4 with ``substeps`` equal substeps per ``advance``."""

    def __init__(self, model: ModelExchangeModel, t0: float, method: str, substeps: int):
        self.m = model
        self.method = method
        self.substeps = substeps
        nx, nz = model.nx, model.nz
        n = max(nx, 1)
        self.x = real_buffer(n)
        self.xa = np.ctypeslib.as_array(self.x, (n,))[:nx]
        self.tmp = real_buffer(n)
        self.tmpa = np.ctypeslib.as_array(self.tmp, (n,))[:nx]
        self.k = [real_buffer(n) for _ in range(4)]
        self.ka = [np.ctypeslib.as_array(b, (n,))[:nx] for b in self.k]
        self.z_old = real_buffer(max(nz, 1))
        self.z_new = real_buffer(max(nz, 1))
        self.zo = np.ctypeslib.as_array(self.z_old, (max(nz, 1),))[:nz]
        self.zn = np.ctypeslib.as_array(self.z_new, (max(nz, 1),))[:nz]
        self.n_steps = 0
        self.n_rhs = 0
        self.reinit(t0)

    def reinit(self, t: float) -> None:
        """Restart from the FMU's current states (and event indicators) at time t [s]."""
        m = self.m
        if m.nx:
            m.get_x(self.x, m.nx)
        if m.nz:
            m.get_z(self.z_old, m.nz)

    def _f(self, t: float, xbuf: Any, out: Any) -> None:
        self.m.derivatives(t, xbuf, out, self.m.nx)
        self.n_rhs += 1

    def integrate_span(self, t0: float, t1: float, dt_sample: float) -> tuple[float, bool]:
        """Substeps from t0 toward t1 (h = dt_sample / substeps); stop early at a state event."""
        m = self.m
        h_nom = dt_sample / self.substeps
        t = t0
        while t1 - t > 1e-12 * max(1.0, abs(t1)):
            h = min(h_nom, t1 - t)
            if t1 - (t + h) < 1e-9 * h_nom:
                h = t1 - t
            if m.nx:
                self._substep(t, h)
            t = t + h if t1 - (t + h) > 1e-12 * max(1.0, abs(t1)) else t1
            m.set_time(t)
            if m.nx:
                m.set_x(self.x, m.nx)
            self.n_steps += 1
            if m.nz:
                m.get_z(self.z_new, m.nz)
                crossed = bool(np.any((self.zo > 0) != (self.zn > 0)))
                self.zo[:] = self.zn
                if crossed:
                    return t, True
            if m.completed_step():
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
