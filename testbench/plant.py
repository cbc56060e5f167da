"""Load an FMU and step it in lockstep with the testbench: set inputs, advance dt, read outputs.

:class:`Plant` wraps one FMU instance (FMI 2.0 or 3.0, Model Exchange or Co-Simulation) loaded
through fmpy.  The loop calls it once per sample (typically every 1 ms for thousands of samples),
so the hot path uses value references resolved once, preallocated ctypes buffers and the raw FMI
functions of the shared library; every FMI status is checked in one place
(:meth:`testbench.fmi_calls.FmiCalls.check`) and a failure names the FMI function, its status
and the FMU's last log messages.

Model Exchange FMUs are integrated by one of

``"cvode"`` (default)
    SUNDIALS CVODE (BDF, Newton with a dense Jacobian from the FMU's directional derivatives
    when it provides them, else from difference quotients) from fmpy's bundled libraries,
    advanced sample by sample with the stop time at the next sample so it never integrates
    past an input change, and re-initialised when an input changed; state events through
    CVODE's root finding on the event indicators, time events by stopping at them, step
    events through ``CompletedIntegratorStep``.  Suited to stiff models of any kind.
``"rk4"`` / ``"euler"``
    Fixed-step explicit methods with ``substeps`` substeps per sample; cheap and deterministic,
    but stable only for ``h = dt / substeps`` below about ``2.8 / |lambda_max|`` (RK4) or
    ``2 / |lambda_max|`` (Euler).  State events are detected by a sign change of an event
    indicator at the end of a substep (not localised inside it).

Co-Simulation FMUs are advanced with ``DoStep``.

This module holds :class:`Plant`; its parts live in :mod:`testbench.plant_errors` (the
exceptions), :mod:`testbench.fmu_file` (reading and checking the FMU file),
:mod:`testbench.fmi_calls` (the status-checked FMI calls and ctypes buffers) and
:mod:`testbench.integrators` (CVODE and the fixed-step methods).  The exceptions,
:data:`SOLVERS`, :func:`read_fmu_description` and :func:`binary_platforms` are re-exported here.
"""

from __future__ import annotations

import ctypes
import difflib
import math
import shutil
from ctypes import byref, c_double
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from testbench.fmi_calls import FmiCalls, real_buffer, vr_buffer
from testbench.fmu_file import (
    binary_platforms,
    choose_interface,
    provides_directional_derivatives,
    read_fmu_description,
    require_binary,
)
from testbench.integrators import SOLVERS, CVodeIntegrator, FixedStepIntegrator
from testbench.plant_errors import (
    FMIStatusError,
    FMUFileError,
    FMUPlatformError,
    IntegrationError,
    ParameterError,
    PlantError,
    PlantStateError,
)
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


_REAL = ("Real", "Float64", "Float32")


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
        kind = choose_interface(md, interface, path)
        iface = md.modelExchange if kind == "ModelExchange" else md.coSimulation
        require_binary(path, md, iface)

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
            self._calls = FmiCalls(self._fmu, self._fmi3, self._label)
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
        self._in_vr = vr_buffer(v.valueReference for v in in_vars)
        self._out_vr = vr_buffer(v.valueReference for v in out_vars)
        self._n_in, self._n_out = len(in_vars), len(out_vars)
        self._in_buf = real_buffer(self._n_in)
        self._out_buf = real_buffer(self._n_out)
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
            and provides_directional_derivatives(self._path, self._fmi3, md)
        )
        self._nz = (md.numberOfEventIndicators or 0) if self.interface == "ModelExchange" else 0
        if self.interface == "ModelExchange":
            me = md.modelExchange
            self._needs_completed = not (
                getattr(me, "completedIntegratorStepNotNeeded", False)
            ) if fmi3 else bool(getattr(me, "needsCompletedIntegratorStep", True))
            completed = calls.completed_step(lambda: self._t)
            self._completed_step = completed if self._needs_completed else (lambda: False)

    def _nominals(self) -> np.ndarray:
        buf = real_buffer(self._nx)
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
                self._integrator = CVodeIntegrator(self, self._rtol or 1e-6, self._max_num_steps)
            else:
                self._integrator = FixedStepIntegrator(self, self.solver, self._substeps)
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
        calls = self._calls
        self._get_real, self._set_real = calls.real_accessors()
        if self.interface != "ModelExchange":
            return
        me = calls.model_exchange_functions()
        self._set_time, self._set_x, self._get_x = me.set_time, me.set_x, me.get_x
        self._get_z, self._derivatives = me.get_z, me.derivatives
        self._directional = None
        if self._provides_directional and self._nx:
            self._directional = calls.directional_derivative(self.model_description.derivatives)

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
        elif self._inputs_changed and isinstance(self._integrator, CVodeIntegrator):
            self._integrator.reinit(self._t)
        self._inputs_changed = False
        t_end = self._t + dt
        integ = self._integrator
        cvode = isinstance(integ, CVodeIntegrator)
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
