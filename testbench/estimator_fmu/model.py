"""The numbers that define a fixed-model estimator, read from a built Python estimator.

An exported estimator FMU runs one of two recursions (C sources in ``c/``), each the same
sequence of operations as its Python original:

``pi_observer`` (:class:`estimators.observer.PIObserver`: ``pio_model``, ``pi_classic`` and
the identified methods in offline mode) on ``x = [i, w]``::

    e = y - x_hat;  Fx_hat = q + Kp e;  x_hat = Ad x_hat + Bd U + Dd Fx_hat + Kg e;  q += Ki e

``kalman`` (:class:`estimators.kalman.FxKalmanFilter`) on ``z = [i, w, Fx]`` with the
transition ``F = [[Ad, Dd], [0, 1]]``, input column ``[Bd; 0]`` and diagonal process and
measurement covariances ``diag(Qd)``, ``diag(Rd)``.

:func:`describe` turns an estimator object, freshly built, into an :class:`EstimatorModel`
(kind, sample time, named parameter blocks) or refuses it with :class:`ExportRefused`: an
estimator whose model adapts online (mode 3), or a kind without a C recursion.
:data:`KINDS` lists each kind's parameter and state blocks, in value-reference order; the FMU
builder writes the model description and the C offsets from it.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from estimators.kalman import FxKalmanFilter
from estimators.observer import PIObserver

__all__ = ["Block", "KINDS", "EstimatorModel", "ExportRefused", "describe"]


class ExportRefused(ValueError):
    """The estimator cannot be exported as an FMU (the message says why, in one line)."""


@dataclass(frozen=True)
class Block:
    """A named vector or matrix of an estimator's parameters or state.

    Attributes
    ----------
    name : str
        Base name; FMU variables are ``name[r,c]`` (matrices), ``name[k]`` (vectors, 1-based)
        or ``name`` (scalars).
    shape : tuple of int
        ``()``, ``(n,)`` or ``(r, c)``; stored row-major.
    description : str
        With units.
    names : tuple of str, optional
        Explicit entry names (e.g. the upper triangle of a symmetric matrix).
    """

    name: str
    shape: tuple[int, ...]
    description: str
    names: tuple[str, ...] | None = None

    @property
    def size(self) -> int:
        """Number of scalar entries."""
        return int(np.prod(self.shape)) if self.shape else 1

    def element_names(self) -> list[str]:
        """FMU variable names of the entries, row-major."""
        if self.names is not None:
            return list(self.names)
        if not self.shape:
            return [self.name]
        if len(self.shape) == 1:
            return [f"{self.name}[{k + 1}]" for k in range(self.shape[0])]
        r, c = self.shape
        return [f"{self.name}[{i + 1},{j + 1}]" for i in range(r) for j in range(c)]


@dataclass(frozen=True)
class Kind:
    """One C recursion: its source file, parameter blocks and state blocks (in order)."""

    name: str
    source: str
    summary: str
    parameters: tuple[Block, ...]
    states: tuple[Block, ...]


#: the discrete EDWM both recursions start from: x+ = Ad x + Bd U + Dd Fx
_DISCRETE_MODEL = (
    Block("Ad", (2, 2), "discrete state matrix, x = [i [A], w [rad/s]]"),
    Block("Bd", (2,), "voltage input column [A/V, rad/s/V]"),
    Block("Dd", (2,), "force input column [A/N, rad/s/N]"),
)

#: the exportable recursions
KINDS: dict[str, Kind] = {
    "pi_observer": Kind(
        "pi_observer",
        "fxb_pio.c",
        "proportional-integral force observer on the discrete model x = [i, w]",
        (
            *_DISCRETE_MODEL,
            Block("Kg", (2, 2), "state correction gain on the output error e = y - x_hat"),
            Block("Ki", (2,), "integral force gain [N/A, N s/rad] per sample"),
            Block("Kp", (2,), "proportional force gain [N/A, N s/rad] (0: classic PI observer)"),
            Block("fx0", (), "initial force estimate q [N]"),
        ),
        (
            Block("xhat", (2,), "state estimate [i [A], w [rad/s]]"),
            Block("q", (), "integral force state [N]"),
        ),
    ),
    "kalman": Kind(
        "kalman",
        "fxb_kalman.c",
        "Kalman filter with the force as a random-walk state, z = [i, w, Fx]",
        (
            *_DISCRETE_MODEL,
            Block("Qd", (3,), "process noise variances per sample of [i, w, Fx] [A^2, (rad/s)^2, N^2]"),
            Block("Rd", (2,), "measurement noise variances of [i, w] [A^2, (rad/s)^2]"),
            Block("fx0", (), "initial force estimate [N]"),
            Block("fx0_std", (), "standard deviation of the initial force estimate [N]"),
        ),
        (
            Block("z", (3,), "state estimate [i [A], w [rad/s], Fx [N]]"),
            Block(
                "P",
                (6,),
                "covariance of z, upper triangle",
                ("P[1,1]", "P[1,2]", "P[1,3]", "P[2,2]", "P[2,3]", "P[3,3]"),
            ),
        ),
    ),
}


@dataclass
class EstimatorModel:
    """Everything an exported FMU needs: kind, sample time, parameter values, provenance.

    Attributes
    ----------
    method : str
        Method id.
    kind : str
        Key of :data:`KINDS`.
    Ts : float
        Sample time [s].
    values : dict of str -> numpy.ndarray
        Every parameter block of the kind, with its shape.
    skip_nonfinite : bool
        Policy for NaN/Inf samples: skip them (True) or fail (False).
    info : dict
        Provenance (run, cell, case, wheel, hyperparameters); JSON-serialisable.
    """

    method: str
    kind: str
    Ts: float
    values: dict[str, np.ndarray]
    skip_nonfinite: bool = False
    info: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"unknown estimator kind {self.kind!r}; known: {list(KINDS)}")
        spec = KINDS[self.kind]
        vals = {}
        for b in spec.parameters:
            if b.name not in self.values:
                raise ValueError(f"{self.method}: parameter {b.name!r} of kind {self.kind} missing")
            arr = np.array(self.values[b.name], dtype=float).reshape(b.shape)
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{self.method}: parameter {b.name!r} is not finite: {arr.tolist()}")
            vals[b.name] = arr
        extra = set(self.values) - set(vals)
        if extra:
            raise ValueError(f"{self.method}: unknown parameter(s) {sorted(extra)} for kind {self.kind}")
        self.values = vals
        if not (isinstance(self.Ts, (int, float)) and math.isfinite(self.Ts) and self.Ts > 0):
            raise ValueError(f"{self.method}: sample time must be > 0 s, got {self.Ts!r}")
        self.Ts = float(self.Ts)

    def flat_parameters(self) -> list[tuple[str, float, str]]:
        """``(FMU variable name, value, description)`` of every parameter entry, in order."""
        out = []
        for b in KINDS[self.kind].parameters:
            for name, v in zip(b.element_names(), self.values[b.name].reshape(-1)):
                out.append((name, float(v), b.description))
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form (floats round-trip exactly through ``json``)."""
        return {
            "method": self.method,
            "kind": self.kind,
            "Ts": self.Ts,
            "values": {k: v.tolist() for k, v in self.values.items()},
            "skip_nonfinite": self.skip_nonfinite,
            "info": self.info,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> EstimatorModel:
        """Inverse of :meth:`to_dict` (ValueError on a malformed record)."""
        try:
            return cls(
                data["method"],
                data["kind"],
                data["Ts"],
                dict(data["values"]),
                bool(data.get("skip_nonfinite", False)),
                dict(data.get("info", {})),
            )
        except (KeyError, TypeError) as exc:
            raise ValueError(f"malformed estimator record: {exc}") from None

    def digest(self) -> str:
        """SHA-256 of the numeric content (method, kind, Ts, values, policy)."""
        import hashlib

        core = {k: v for k, v in self.to_dict().items() if k != "info"}
        return hashlib.sha256(json.dumps(core, sort_keys=True).encode()).hexdigest()


def _core_of(est: Any, method: str) -> Any:
    """The filter object inside a pipeline estimator, or ExportRefused."""
    if getattr(est, "identifier", None) is not None:
        raise ExportRefused(
            "it adapts its model online (mode 3: the identifier keeps running on the data being "
            "estimated), so there is no fixed model to put in an FMU; fixed-model estimators "
            "export, e.g. this method tuned with online = false (mode 2)"
        )
    if getattr(est, "online", False):
        raise ExportRefused(
            "it adapts its model online (its winding resistance follows the data being estimated), "
            "so there is no fixed model to put in an FMU; the frozen datasheet model (pio_model) "
            "exports"
        )
    for attr in ("core", "observer"):
        core = getattr(est, attr, None)
        if core is not None:
            return core
    return est


def describe(est: Any, method: str, Ts: float) -> EstimatorModel:
    """The :class:`EstimatorModel` of a freshly built estimator (before its first update).

    Parameters
    ----------
    est : object
        From :func:`estimators.pipeline.make_estimator` (or one of its filters).
    method : str
        Method id (for messages and the record).
    Ts : float
        Sample time [s].

    Raises
    ------
    ExportRefused
        Online-adapting estimators, kinds without a C recursion, an estimator that has already
        processed samples (the message says why, without the method id).
    """
    plugin = getattr(est, "plugin_class", None)
    if isinstance(plugin, str):  # testbench.campaign.plugins.PluginEstimator
        raise ExportRefused(
            f"it is a Python plug-in ({plugin}): fxbench has no C recursion of it to put in an "
            "FMU; export the plug-in with a tool of your own (exportable are fxbench's PI "
            f"observers and Kalman filter: {', '.join(KINDS)})"
        )
    core = _core_of(est, method)
    if isinstance(core, PIObserver):
        if core.Ad.shape != (2, 2):
            raise ExportRefused(f"only two-state observers export (its model has {core.Ad.shape[0]} states)")
        if core.n_samples_:
            raise ExportRefused("the observer has already processed samples (export a fresh one)")
        g = core.gains
        values: dict[str, Any] = {
            "Ad": core.Ad,
            "Bd": core.Bd,
            "Dd": core.Dd,
            "Kg": g.Kg,
            "Ki": g.Ki,
            "Kp": g.Kp,
            "fx0": core.q,
        }
        return EstimatorModel(method, "pi_observer", Ts, values, core.nonfinite == "skip")
    if isinstance(core, FxKalmanFilter):
        if core.n_samples_:
            raise ExportRefused("the filter has already processed samples (export a fresh one)")
        Q, R = np.asarray(core.Q), np.asarray(core.R)
        if np.any(Q != np.diag(np.diag(Q))) or np.any(R != np.diag(np.diag(R))):
            raise ExportRefused("only diagonal noise covariances export")
        values = {
            "Ad": core.F[:2, :2],
            "Bd": core.Gu[:2],
            "Dd": core.F[:2, 2],
            "Qd": np.diag(Q),
            "Rd": np.diag(R),
            "fx0": core.fx0,
            "fx0_std": core.fx0_std,
        }
        return EstimatorModel(method, "kalman", Ts, values, core.nonfinite == "skip")
    raise ExportRefused(
        f"{type(core).__name__} has no C recursion in fxbench; exportable are the PI observers "
        f"and the Kalman filter ({', '.join(KINDS)})"
    )
