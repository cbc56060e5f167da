"""Python estimator plug-ins: a user's own estimator class run as a method of a campaign.

Campaign table (``[estimators.<id>]``; paths relative to the campaign file)::

    [estimators.my_obs]
    class = "my_package.observer:MyObserver"   # module:attribute (or entry_point = "name")
    path = "plugins"                           # optional folder put on the import path
    options = { gain = 2.0 }                   # optional constructor keywords
    timeout_s = 30.0                           # optional: seconds one call may take

``entry_point = "name"`` instead of ``class`` takes the class from the entry point ``name`` of
the group ``fxbench.estimators`` of an installed package.

The protocol (what the testbench calls; units SI):

* ``cls(Ts=..., params=..., **options)``: once per wheel and run of a cell (a validation
  cell's wheels, the identification cell's held-out run), with the sample time ``Ts`` [s] and
  the nominal EDWM parameters ``params`` (:class:`estimators.edwm.EDWMParams`: ``R`` [Ohm],
  ``L`` [H], ``Ka`` [V s/rad], ``Kt`` [N m/A], ``J`` [kg m^2], ``b`` [N m s/rad], ``r`` [m]),
  the values the model-based methods get; a class may accept ``**kwargs``;
* optional ``fit(U=..., Fx=..., i=..., w=..., segment=...)`` before the first ``update``: the
  identification data the identified methods get (the training runs of the identification
  cell: measured voltage [V], measured dynamometer force [N], current [A], wheel speed [rad/s],
  run index), as float arrays;
* ``update(U, i, w) -> float`` per sample: measured voltage [V], current [A], wheel speed
  [rad/s] -> the force estimate [N];
* optional ``eigenvalues()`` -> the discrete eigenvalues of its model (two, the EDWM's
  order), or None;
* optional class attribute ``search_space``: knob -> ``{"low": float, "high": float, "scale":
  "log" | "linear", "integer": bool}`` (:func:`plugin_search_space`): the tuner searches it
  on the identification cell's held-out run with the campaign's budget, like every method's
  space (a knob arrives as the constructor keyword of its name; a knob that ``options`` gives
  a value is fixed there and not searched; without a space the plug-in runs with its
  ``options``, one evaluation).

A construction, ``fit`` or ``update`` that raises, returns a non-finite or non-numeric
estimate, or takes longer than ``timeout_s`` fails the method on that wheel (NaN from there,
the message in the cell's ``method_failures``), not the cell. The timeout is an interval timer
(``SIGALRM``, whose handler is installed once in the cell's process when no other is) around
every call, about 1.5 us per ``update``; it needs the cell to run in a process's main thread
(``--jobs`` in this process or in local worker processes): on a Dask worker's threads, or
where another handler owns ``SIGALRM``, it is not enforced.
"""

from __future__ import annotations

import contextlib
import contextvars
import importlib
import inspect
import re
import signal
import sys
import threading
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import Field, model_validator

from estimators.edwm import EDWMParams

from ..schema import Table, exactly_one, existing_path, quantity
from .search_space import SpaceError, check_space

__all__ = [
    "ENTRY_POINT_GROUP",
    "PluginError",
    "PluginSpec",
    "PluginTable",
    "PluginTimeout",
    "PluginEstimator",
    "read_plugins",
    "load_class",
    "plugin_context",
    "is_plugin",
    "build_plugin",
    "plugin_search_space",
    "check_search_space",
    "provenance",
]

ENTRY_POINT_GROUP = "fxbench.estimators"
#: keywords the testbench passes to every plug-in's constructor
PROTOCOL_KEYWORDS = ("Ts", "params")
#: the interval timer of the per-sample path (absent where the OS has none)
_setitimer = getattr(signal, "setitimer", None)
_ITIMER_REAL = getattr(signal, "ITIMER_REAL", 0)


def _set_timer(seconds: float) -> None:
    """Arm the real-time interval timer for ``seconds`` [s] (0 disarms it); a no-op where the
    platform has none (callers check :meth:`_Alarm.usable` first)."""
    if _setitimer is not None:
        _setitimer(_ITIMER_REAL, seconds)


_TARGET = re.compile(r"^[A-Za-z_][\w.]*:[A-Za-z_][\w.]*$")


class PluginError(ValueError):
    """A plug-in cannot be loaded or does not follow the protocol (a user error)."""


class PluginTimeout(TimeoutError):
    """A plug-in call took longer than its ``timeout_s``."""


@dataclass(frozen=True)
class PluginSpec:
    """One ``[estimators.<id>]`` entry, validated (picklable).

    Attributes
    ----------
    id : str
        Method id in the run (trace columns ``fx_<id>_<w>``, metrics).
    target : str
        ``module:attribute`` of the class.
    path : str or None
        Folder put first on ``sys.path`` before the import (absolute).
    options : dict
        Constructor keywords.
    timeout_s : float
        Seconds one call (construction, ``fit``, ``update``) may take.
    search_space : dict
        The class's ``search_space``, validated (empty: none).
    entry_point : str or None
        The entry point it came from, if any.
    """

    id: str
    target: str
    path: str | None = None
    options: dict[str, Any] = field(default_factory=dict)
    timeout_s: float = 30.0
    search_space: dict[str, dict[str, Any]] = field(default_factory=dict)
    entry_point: str | None = None

    def resolved(self) -> dict[str, Any]:
        """The entry as written to the run's ``config.toml`` (absolute path; read back by
        ``--resume`` to the same spec)."""
        out: dict[str, Any] = {"entry_point": self.entry_point} if self.entry_point else {"class": self.target}
        out["timeout_s"] = self.timeout_s
        if self.path:
            out["path"] = self.path
        if self.options:
            out["options"] = dict(self.options)
        return out


# --------------------------------------------------------------------------- loading
def load_class(target: str, path: str | None, what: str) -> Any:
    """The attribute ``target`` (``module:attribute``), ``path`` first on the import path.

    Raises
    ------
    PluginError
        Naming ``what`` (the plug-in and its file) and why.
    """
    if not _TARGET.match(target):
        raise PluginError(
            f"{what}: class must be 'module:attribute' (e.g. 'my_package.observer:MyObserver'), got {target!r}"
        )
    if path is not None and path not in sys.path:
        sys.path.insert(0, path)
    module_name, attr = target.split(":")
    try:
        obj: Any = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        where = f" (searched {path!r} first)" if path else ""
        raise PluginError(f"{what}: cannot import module {module_name!r}{where}: {exc}") from None
    except Exception as exc:  # the user's module failed while it was imported
        raise PluginError(f"{what}: importing {module_name!r} raised {type(exc).__name__}: {exc}") from None
    for part in attr.split("."):
        if not hasattr(obj, part):
            names = sorted(n for n in dir(obj) if not n.startswith("_"))
            raise PluginError(f"{what}: module {module_name!r} has no attribute {attr!r}; it has {names}")
        obj = getattr(obj, part)
    return obj


def _entry_point(name: str, what: str) -> tuple[str, str | None]:
    """``module:attribute`` and the folder of the entry point ``name`` of :data:`ENTRY_POINT_GROUP`."""
    from importlib.metadata import entry_points

    found = [ep for ep in entry_points(group=ENTRY_POINT_GROUP) if ep.name == name]
    if not found:
        known = sorted({ep.name for ep in entry_points(group=ENTRY_POINT_GROUP)})
        raise PluginError(
            f"{what}.entry_point: no entry point {name!r} in group {ENTRY_POINT_GROUP!r}; installed: {known}"
        )
    ep = found[0]
    folder = None
    dist = getattr(ep, "dist", None)
    if dist is not None:
        try:
            folder = str(Path(dist.locate_file("")).resolve())
        except Exception:  # a distribution without files on disk: importable as it is
            folder = None
    return ep.value.replace(" ", ""), folder


def check_search_space(space: Any, what: str) -> dict[str, dict[str, Any]]:
    """A ``search_space`` validated (:func:`testbench.campaign.search_space.check_space`, with
    both ends of every range given): knob -> ``{"low", "high", "scale", "integer"}``.

    Raises
    ------
    PluginError
        With every problem, naming ``what`` and the knob.
    """
    if not isinstance(space, Mapping):
        raise PluginError(
            f"{what}.search_space: expected a mapping knob -> {{low, high, scale, integer}}, got {type(space).__name__}"
        )
    problems = [f"{what}.search_space[{k!r}]: a knob must be a keyword name" for k in space if not _keyword(k)]
    problems += [
        f"{what} search_space: knob {k!r}: missing {end!r} (a plug-in's knob gives its range)"
        for k, spec in space.items()
        for end in ("low", "high")
        if isinstance(spec, Mapping) and end not in spec
    ]
    filled = {
        k: dict({"scale": "linear", "integer": False}, **v) if isinstance(v, Mapping) else v for k, v in space.items()
    }
    try:
        knobs = check_space("", filled, f"{what} search_space:") if not problems else {}
    except SpaceError as exc:
        problems.append(str(exc))
    if problems:
        raise PluginError("; ".join(problems))
    return {k: kn.as_dict() for k, kn in knobs.items()}


def _keyword(name: Any) -> bool:
    return isinstance(name, str) and name.isidentifier()


def _check_class(cls: Any, options: Mapping[str, Any], what: str) -> dict[str, dict[str, Any]]:
    """The class against the protocol; its validated search space."""
    if not callable(cls):
        raise PluginError(f"{what}: {cls!r} is not a class (not callable)")
    if not callable(getattr(cls, "update", None)):
        raise PluginError(f"{what}: {getattr(cls, '__name__', cls)!r} has no method update(U, i, w) -> float")
    fit = getattr(cls, "fit", None)
    if fit is not None and not callable(fit):
        raise PluginError(f"{what}: its 'fit' is not a method")
    try:
        sig = inspect.signature(cls)
    except (TypeError, ValueError):  # a builtin or C class: checked when it is built
        sig = None
    if sig is not None:
        try:
            sig.bind(Ts=1e-3, params=EDWMParams(), **dict(options))
        except TypeError as exc:
            raise PluginError(
                f"{what}: the constructor must accept the keywords "
                f"{', '.join(PROTOCOL_KEYWORDS)} and the options "
                f"{sorted(options)} (or **kwargs): {exc}"
            ) from None
    space = check_search_space(getattr(cls, "search_space", None) or {}, what)
    if sig is not None and not any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values()):
        bad = [k for k in space if k not in sig.parameters]
        if bad:
            raise PluginError(
                f"{what}.search_space: knob(s) {bad} are not keywords of the constructor ({', '.join(sig.parameters)})"
            )
    return space


def read_plugins(tables: Mapping[str, PluginTable], where: str, problems: list[str]) -> dict[str, PluginSpec]:
    """The ``[estimators.<id>]`` tables, checked by the campaign file's declaration
    (:class:`testbench.campaign.config_tables.ConfigFile`), with their classes loaded and
    checked against the protocol; every problem is appended to ``problems`` (``where``: the
    campaign file)."""
    out = {}
    for ident, table in tables.items():
        try:
            out[ident] = _read_entry(ident, table, f"{where} [estimators.{ident}]")
        except PluginError as exc:
            problems.append(str(exc))
    return out


class PluginTable(Table):
    """One ``[estimators.<id>]`` table (``path`` relative to the campaign file, read as an
    absolute one; the id is checked with the campaign's other method ids, ``ConfigFile``)."""

    class_: str | None = Field(None, alias="class", description='"module:attribute" of the class')
    entry_point: str | None = Field(None, description=f"a name of the entry point group {ENTRY_POINT_GROUP!r}")
    path: Annotated[str, existing_path("folder", folder=True)] | None = Field(
        None, description="a folder put first on the import path"
    )
    options: dict[str, Any] = Field({}, description="of constructor keywords")
    timeout_s: float = quantity(30.0, unit="s", gt=0, help="seconds one call may take")

    _one = exactly_one("class_", "entry_point")

    @model_validator(mode="after")
    def _consistent(self) -> PluginTable:
        clash = sorted(set(self.options) & set(PROTOCOL_KEYWORDS))
        if clash:
            raise ValueError(f"options: {clash} are given by the testbench, not by options")
        return self


def _read_entry(ident: str, t: PluginTable, key: str) -> PluginSpec:
    path, target = t.path, t.class_
    if t.entry_point is not None:
        target, ep_path = _entry_point(t.entry_point, key)
        path = path or ep_path
    assert target is not None  # one of class and entry_point (PluginTable)
    cls = load_class(target, path, key)
    space = _check_class(cls, t.options, key)
    return PluginSpec(ident, target, path, dict(t.options), t.timeout_s, space, t.entry_point)


# --------------------------------------------------------------------------- running
class _Alarm:
    """The process's ``SIGALRM`` handler while plug-ins run: raises :class:`PluginTimeout` with
    the message of the call it times (installed once, at the first call in the main thread)."""

    what = ""
    seconds = 0.0
    installed = False

    @classmethod
    def expired(cls, signum: int, frame: Any) -> None:
        raise PluginTimeout(f"{cls.what} took longer than timeout_s = {cls.seconds:g} s (stopped)")

    @classmethod
    def usable(cls) -> bool:
        if threading.current_thread() is not threading.main_thread() or _setitimer is None:
            return False
        if not cls.installed:
            if signal.getsignal(signal.SIGALRM) not in (signal.SIG_DFL, None):
                return False  # someone else's timer: leave it alone, no deadline
            signal.signal(signal.SIGALRM, cls.expired)
            cls.installed = True
        return True


@contextlib.contextmanager
def _deadline(seconds: float, what: str) -> Iterator[None]:
    """Raise :class:`PluginTimeout` in the block after ``seconds`` (main thread only)."""
    if not _Alarm.usable():
        yield
        return
    _Alarm.what, _Alarm.seconds = what, seconds
    _set_timer(seconds)
    try:
        yield
    finally:
        _set_timer(0.0)


class PluginEstimator:
    """A plug-in instance as the loop and the tuning use an estimator: ``update`` and
    ``eigenvalues``, every call under the plug-in's timeout."""

    def __init__(
        self,
        spec: PluginSpec,
        Ts: float,
        params: EDWMParams,
        options: Mapping[str, Any],
        data: Mapping[str, np.ndarray] | None,
    ) -> None:
        self.spec, self.plugin_class = spec, spec.target
        cls = load_class(spec.target, spec.path, f"plug-in {spec.id!r}")
        with _deadline(spec.timeout_s, f"plug-in {spec.id!r}: its constructor"):
            self.obj = cls(Ts=float(Ts), params=params, **dict(options))
        fit = getattr(self.obj, "fit", None)
        if callable(fit) and data is not None:
            with _deadline(spec.timeout_s, f"plug-in {spec.id!r}: fit"):
                fit(
                    **{k: np.asarray(data[k], dtype=float) for k in ("U", "Fx", "i", "w")},
                    segment=np.asarray(data.get("segment", np.zeros(len(data["U"]))), dtype=np.int64),
                )
        self._update = self.obj.update
        self._what = f"plug-in {spec.id!r}: update"

    def update(self, U: float, i: float, w: float) -> float:
        """The plug-in's estimate [N] of measured ``U`` [V], ``i`` [A], ``w`` [rad/s]."""
        if _Alarm.usable():
            _Alarm.what, _Alarm.seconds = self._what, self.spec.timeout_s
            _set_timer(self.spec.timeout_s)
            try:
                value = self._update(U, i, w)
            finally:
                _set_timer(0.0)
        else:
            value = self._update(U, i, w)
        try:
            return float(value)
        except (TypeError, ValueError):
            raise TypeError(f"plug-in {self.spec.id!r}: update returned {value!r}, not a number [N]") from None

    def eigenvalues(self) -> Any:
        """The plug-in's discrete model eigenvalues (at least two: the EDWM's order), or None
        (also when it has none, gives fewer, or fails)."""
        ev = getattr(self.obj, "eigenvalues", None)
        if not callable(ev):
            return None
        try:
            with _deadline(self.spec.timeout_s, f"plug-in {self.spec.id!r}: eigenvalues"):
                out = ev()
            arr = None if out is None else np.asarray(out, dtype=complex).ravel()
        except Exception:
            return None
        return arr if arr is not None and arr.size >= 2 else None


@dataclass(frozen=True)
class _Context:
    specs: Mapping[str, PluginSpec]
    data: Mapping[str, np.ndarray] | None


_ACTIVE: contextvars.ContextVar[_Context | None] = contextvars.ContextVar("fxbench_plugins", default=None)


@contextlib.contextmanager
def plugin_context(specs: Mapping[str, PluginSpec], data: Mapping[str, np.ndarray] | None) -> Iterator[None]:
    """The plug-ins of the cell running in the block, and the identification data their
    ``fit`` receives (what :func:`build_plugin` and :func:`is_plugin` see)."""
    token = _ACTIVE.set(_Context(dict(specs), data))
    try:
        yield
    finally:
        _ACTIVE.reset(token)


def _specs() -> Mapping[str, PluginSpec]:
    ctx = _ACTIVE.get()
    return {} if ctx is None else ctx.specs


def is_plugin(method: str) -> bool:
    """Whether ``method`` is a plug-in of the cell running (:func:`plugin_context`)."""
    return method in _specs()


def build_plugin(method: str, Ts: float, params: EDWMParams, options: Mapping[str, Any]) -> PluginEstimator:
    """One instance of plug-in ``method`` (fitted on the context's identification data)."""
    ctx = _ACTIVE.get()
    if ctx is None or method not in ctx.specs:
        raise PluginError(f"{method!r} is not a plug-in of this cell")
    return PluginEstimator(ctx.specs[method], Ts, params, options, ctx.data)


def plugin_search_space(method: str, specs: Mapping[str, PluginSpec] | None = None) -> dict[str, dict[str, Any]]:
    """The search space plug-in ``method`` declares (knob -> ``{"low", "high", "scale",
    "integer"}``; empty: none), from ``specs`` or the cell's context."""
    specs = _specs() if specs is None else specs
    if method not in specs:
        raise PluginError(f"{method!r} is not a plug-in; plug-ins: {sorted(specs)}")
    return {k: dict(v) for k, v in specs[method].search_space.items()}


def provenance(spec: PluginSpec) -> dict[str, Any]:
    """What ``metadata.json`` records of a plug-in: its class, the file of its module and that
    file's SHA-256 (None when the module has no file)."""
    import hashlib
    import importlib.util

    if spec.path is not None and spec.path not in sys.path:
        sys.path.insert(0, spec.path)
    module = spec.target.split(":")[0]
    try:
        found = importlib.util.find_spec(module)
        origin = found.origin if found is not None else None
    except (ImportError, ValueError):
        origin = None
    digest = None
    if origin and Path(origin).is_file():
        digest = hashlib.sha256(Path(origin).read_bytes()).hexdigest()
    return {
        "class": spec.target,
        "entry_point": spec.entry_point,
        "module_file": origin,
        "module_sha256": digest,
        "options": dict(spec.options),
    }
