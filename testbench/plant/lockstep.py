"""Load an FMU and step it in lockstep with the testbench: set inputs, advance dt, read outputs.

:class:`Plant` wraps one FMU instance (FMI 2.0 or 3.0, Model Exchange or Co-Simulation) loaded
through fmpy.  The loop calls it once per sample (typically every 1 ms for thousands of samples),
so the hot path uses value references resolved once, preallocated ctypes buffers and the raw FMI
functions of the shared library; every FMI status is checked in one place
(:meth:`testbench.plant.fmi_calls.FmiCalls.check`) and a failure names the FMI function, its
status and the FMU's last log messages.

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

Co-Simulation FMUs are advanced with ``DoStep``; ``solver="cs"`` picks the Co-Simulation
interface of an FMU that has both (the default of the campaign: our FMUs integrate there with
an adaptive Dormand-Prince 5(4) in C).

The version-specific FMI calls are :mod:`testbench.plant.fmi2` and :mod:`testbench.plant.fmi3`;
the integrators (:mod:`testbench.plant.integrators`) see the Model Exchange model through a
:class:`testbench.plant.model.ModelExchangeModel`; what is checked before the binary loads is
:mod:`testbench.plant.inspection`, where the signals sit in the FMI buffers
:mod:`testbench.plant.buffer_layout`.
"""

from __future__ import annotations

import difflib
import math
import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from testbench.plant.buffer_layout import BufferLayout
from testbench.plant.errors import FMIStatusError, FMUPlatformError, IntegrationError, PlantStateError
from testbench.plant.fmi2 import Fmi2Calls
from testbench.plant.fmi3 import Fmi3Calls
from testbench.plant.fmi_calls import FmiCalls, real_buffer
from testbench.plant.fmu_file import provides_directional_derivatives
from testbench.plant.inspection import PlantOptions, check_options, fmu_label, inspect_fmu
from testbench.plant.integrators import CVodeIntegrator, FixedStepIntegrator
from testbench.plant.model import ModelExchangeModel
from testbench.plant.signal_map import SignalMap, VariableElement
from testbench.plant.variables import n_elements

__all__ = ["Plant"]

_CALLS: dict[str, type[FmiCalls]] = {"2.0": Fmi2Calls, "3.0": Fmi3Calls}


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
    ) -> Plant:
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
        solver : {"cvode", "rk4", "euler", "cs"}
            Integrator for Model Exchange (ignored for Co-Simulation), or ``"cs"``: use the
            FMU's Co-Simulation interface, its own integrator (an error for an FMU without
            one).  Our plant FMUs integrate there with an adaptive Dormand-Prince 5(4) in C
            (error per step below ``rtol``, default 1e-6): about 8 times faster than CVODE
            driven from Python and far more accurate (docs/fmu-exchange.md).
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
        opts = PlantOptions(solver, rtol, substeps, max_num_steps, bool(directional_derivatives))
        check_options(opts)
        path = Path(path)
        md, kind, smap, variables, params = inspect_fmu(path, signals, parameters, interface, solver)
        iface = md.modelExchange if kind == "ModelExchange" else md.coSimulation
        self = cls()
        self._setup(path, md, kind, smap, opts, params)
        self._load(iface.modelIdentifier, instance_name or iface.modelIdentifier)
        try:
            self._bind(smap, variables)
        except BaseException:
            self.close()
            raise
        return self

    @staticmethod
    def inspect(
        path: str | Path,
        signals: SignalMap | str | Path | None = None,
        parameters: Mapping[str, Any] | None = None,
        interface: str | None = None,
        solver: str = "cvode",
    ) -> tuple[Any, SignalMap]:
        """What :meth:`from_fmu` checks before it loads the FMU's binary, without loading it
        (no native code runs): the file, the interface, a binary for this platform, the
        signal map and the start values.

        Returns
        -------
        (fmpy ModelDescription, SignalMap)

        Raises
        ------
        FMUFileError, FMUPlatformError, MappingError, ParameterError
            As :meth:`from_fmu`.
        """
        md, _, smap, _, _ = inspect_fmu(Path(path), signals, parameters, interface, solver)
        return md, smap

    def _setup(self, path: Path, md: Any, kind: str, smap: SignalMap, opts: PlantOptions, params: Any) -> None:
        self._path = path
        self._params = params  # the start values applied at every reset (inspect_fmu)
        self.model_description = md
        self.fmi_version = md.fmiVersion
        self.interface = kind
        self.solver = opts.solver if kind == "ModelExchange" else None
        self.signal_map = smap
        self._opts = opts
        self.use_directional_derivatives = opts.directional_derivatives
        self._label = fmu_label(path, md)
        self._t = 0.0
        self._next_event = math.inf
        self._integrator: Any = None
        self._model: ModelExchangeModel | None = None
        self._cs_dt: float | None = None

    def _load(self, model_identifier: str, instance_name: str) -> None:
        """Extract the FMU and load its library (the files are removed again on failure)."""
        import fmpy

        unzipdir = Path(fmpy.extract(str(self._path)))
        self._unzipdir: Path | None = unzipdir
        calls_cls = _CALLS[self.fmi_version]
        try:
            fmu = calls_cls.load(self.model_description, unzipdir, model_identifier, self.interface, instance_name)
        except Exception as exc:  # fmpy: missing library or missing FMI function
            self._remove_files()
            raise FMUPlatformError(f"{self._label}: cannot load its binary: {exc}") from None
        self._fmu = fmu
        self._calls = calls_cls(fmu, self._label)
        self._closed = False

    def _bind(self, smap: SignalMap, variables: Mapping[str, VariableElement]) -> None:
        """Value references, buffers and scalings of the mapped signals; ME sizes."""
        md = self.model_description
        self.input_names = smap.input_signals
        self.output_names = smap.output_signals
        self._in_index = {s: k for k, s in enumerate(self.input_names)}
        ins = BufferLayout.of([variables[b.variable] for b in smap.inputs], self._label)
        outs = BufferLayout.of([variables[b.variable] for b in smap.outputs], self._label)
        self._ins, self._outs = ins, outs
        self._in_vr, self._out_vr = ins.vr, outs.vr
        self._n_in, self._n_out = len(smap.inputs), len(smap.outputs)
        self._in_buf, self._out_buf = real_buffer(ins.n_values), real_buffer(outs.n_values)
        self._in_all = np.ctypeslib.as_array(self._in_buf, (max(ins.n_values, 1),))[: ins.n_values]
        self._out_all = np.ctypeslib.as_array(self._out_buf, (max(outs.n_values, 1),))[: outs.n_values]
        self._in_all[:] = ins.starts  # elements no signal is bound to keep their start values
        # direct layouts (scalars, each bound once, in order): the buffers are the signals
        self._in_arr = self._in_all if ins.direct else np.zeros(self._n_in)
        self._out_arr = self._out_all
        self._in_scale = np.array([b.scale for b in smap.inputs])
        self._in_offset = np.array([b.offset for b in smap.inputs])
        self._out_scale = np.array([b.scale for b in smap.outputs])
        self._out_offset = np.array([b.offset for b in smap.outputs])
        self._in_identity = all(b.is_identity for b in smap.inputs)
        self._out_identity = all(b.is_identity for b in smap.outputs)
        self._in_discrete = any(v.variability == "discrete" for v in ins.variables)
        self._in_written: list[float] = [math.nan] * self._n_in  # the values last written (none yet)
        self._inputs_changed = False
        self._inputs_dirty = False
        starts = ins.starts[ins.positions] if self._n_in else np.zeros(0)
        self._in_signal = np.array([s * b.scale + b.offset for s, b in zip(starts, smap.inputs)], dtype=float)
        me = self.interface == "ModelExchange"
        self._nx = sum(n_elements(d.variable) for d in md.derivatives) if me else 0
        self._nz = (md.numberOfEventIndicators or 0) if me else 0
        self._provides_directional = (
            me
            and self.use_directional_derivatives
            and (provides_directional_derivatives(self._path, self.fmi_version == "3.0", md))
        )
        self._completed_step = (
            self._calls.completed_step(lambda: self._t) if me and self._needs_completed_step() else (lambda: False)
        )

    def _needs_completed_step(self) -> bool:
        me = self.model_description.modelExchange
        if self.fmi_version == "3.0":
            return not getattr(me, "completedIntegratorStepNotNeeded", False)
        return bool(getattr(me, "needsCompletedIntegratorStep", True))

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
        for p in self._params:
            self._calls.set_start(p.variable, p.value)
        self._write_inputs()
        # the tolerance is handed to a co-simulation FMU's own integrator (when given)
        cs_tol = self._opts.rtol if self.interface == "CoSimulation" else None
        self._calls.initialize(float(t0), cs_tol)
        self._t = float(t0)
        self._next_event = math.inf
        self._cs_dt = None
        if self.interface == "ModelExchange":
            self._event_iteration(initial=True)
            self._integrator = self._new_integrator()
        self._inputs_dirty = False
        self._inputs_changed = False

    def _instantiate(self) -> None:
        self._calls.instantiate()
        self._instance_alive = True
        self._make_hot_path()

    def _make_hot_path(self) -> None:
        """Closures over the raw FMI functions of this instance, one status check each."""
        calls = self._calls
        self._get_real, self._set_real = calls.real_accessors()
        if self.interface != "ModelExchange":
            self._do_step_fn = calls.do_step_function()
            return
        fns = calls.model_exchange_functions()
        directional = None
        if self._provides_directional and self._nx:
            directional = calls.directional_derivative(self.model_description.derivatives)
        nx = self._nx
        self._model = ModelExchangeModel(
            label=self._label,
            nx=nx,
            nz=self._nz,
            set_time=fns.set_time,
            set_x=fns.set_x,
            get_x=fns.get_x,
            get_z=fns.get_z,
            derivatives=fns.derivatives,
            directional=directional,
            completed_step=self._completed_step,
            nominals=lambda: calls.nominals(nx),
        )

    def _event_iteration(self, initial: bool = False) -> None:
        """Event mode: iterate discrete states, go back to continuous time, reinit if needed."""
        calls = self._calls
        if not initial:
            calls.enter_event_mode()
        for _ in range(1000):
            update = calls.update_discrete_states()
            if update.terminate:
                raise FMIStatusError(
                    f"{self._label}: {calls.update_name} asked to terminate at t={self._t:.9g} s", calls.update_name
                )
            if not update.needed:
                break
        else:
            raise IntegrationError(f"{self._label}: event iteration did not converge at t={self._t:.9g} s")
        self._next_event = update.next_time
        calls.enter_continuous_time_mode()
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
        arr = self._in_arr
        if self._in_identity:
            arr[:] = self._in_signal
        else:
            np.subtract(self._in_signal, self._in_offset, out=arr)
            np.divide(arr, self._in_scale, out=arr)
        # Python floats: for the few inputs of a plant, cheaper than two numpy reductions
        values = arr.tolist()
        if not all(map(math.isfinite, values)):
            bad = [n for n, v in zip(self.input_names, self._in_signal) if not math.isfinite(v)]
            raise ValueError(f"{self._label}: non-finite input value for {', '.join(bad)}")
        if values != self._in_written:  # elementwise ==, as np.array_equal: -0.0 == 0.0
            self._inputs_changed = True
            self._in_written = values
        ins = self._ins
        if not ins.direct:
            self._in_all[ins.positions] = self._in_arr
        self._set_real(self._in_vr, ins.n_refs, self._in_buf, ins.n_values)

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
        if not self._instance_alive:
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
        if not self._instance_alive:
            self._require_instance()
        if self._cs_dt is None:
            self._cs_dt = dt
        elif (
            dt != self._cs_dt
            and abs(dt - self._cs_dt) > 1e-12 * dt
            and not (self.model_description.coSimulation.canHandleVariableCommunicationStepSize)
        ):
            raise ValueError(
                f"{self._label}: this co-simulation FMU cannot handle a variable step size; "
                f"it was stepped with dt={self._cs_dt!r} s, now {dt!r} s"
            )
        self._do_step_fn(self._t, dt)
        self._t += dt

    def outputs(self) -> dict[str, float]:
        """Current output signals (testbench names and units)."""
        return dict(zip(self.output_names, self.output_array().tolist()))

    def output_array(self) -> np.ndarray:
        """Current outputs as a new array ordered as :attr:`output_names`."""
        if not self._instance_alive:
            self._require_instance()
        outs = self._outs
        if self._n_out:
            self._get_real(self._out_vr, outs.n_refs, self._out_buf, outs.n_values)
        values = self._out_all if outs.direct else self._out_all[outs.positions]
        if self._out_identity:
            return values.copy()
        return values * self._out_scale + self._out_offset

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
            self._calls.terminate_and_free()

    def _new_integrator(self) -> CVodeIntegrator | FixedStepIntegrator:
        """The integrator of a Model Exchange plant, started at the current time."""
        model, solver = self._model, self.solver
        if model is None or solver is None:  # _bind sets both for Model Exchange
            raise RuntimeError(f"{self._label}: a Model Exchange plant without its model or solver")
        if solver == "cvode":
            return CVodeIntegrator(model, self._t, self._opts.rtol or 1e-6, self._opts.max_num_steps)
        return FixedStepIntegrator(model, self._t, solver, self._opts.substeps)

    def _remove_files(self) -> None:
        unzipdir = getattr(self, "_unzipdir", None)
        if unzipdir is not None:
            shutil.rmtree(unzipdir, ignore_errors=True)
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

    def __enter__(self) -> Plant:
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
        return f"Plant({self._label}, FMI {self.fmi_version} {self.interface}, solver={self.solver}, t={self._t:g} s)"
