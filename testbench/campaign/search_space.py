"""Search spaces of the tuning: per knob a range, the same for every method that has the knob.

A method's search space is a mapping ``knob -> {"low", "high", "scale", "integer"}`` (the form of
``[tuning.space.<method>]`` in a campaign TOML, and of a plug-in estimator's space);
:func:`check_space` validates one and fills in the shared ranges of :data:`KNOBS` for what it
omits. A tuner works in unit coordinates ``u`` in [0, 1] per knob (:meth:`Knob.value`,
:meth:`Knob.unit`); :func:`hyperparameters` turns the knob values of one point into the
keywords of :func:`estimators.pipeline.identify` and ``make_estimator``.

Knobs with a meaning of their own (the rest are passed on as hyperparameters of that name):

* ``pole_bandwidth`` [rad/s]: the observer's error poles ``(-w, -w, -pole_ratio w)``: the force
  pair at ``-w``, the remaining state direction ``pole_ratio`` (fixed keyword, default
  :data:`POLE_RATIO`) times faster. Shared by ``pio_model``, ``pi_classic`` and the observer of
  every identified method.
* ``memory_time`` [s]: the forgetting factor as its memory ``Ts / (1 - beta)``, so
  ``beta = 1 - Ts / memory_time``.
* ``prefilter`` [Hz]: the cutoff of the identifier's common low-pass
  (:class:`estimators.prefilter.CommonLowPass`), log-scaled; the upper end of its range is
  *no prefilter* (value None, keyword ``prefilter=None``), so one knob searches "which cutoff,
  or none" (:attr:`Knob.off_high`).
* ``kp_scale``, ``window``, ``fx_rate_std``: passed on as they are.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

from estimators.registry import IDENTIFIED_METHODS, IDENTIFIER_KEYWORDS

from ..schema import Table, check, quantity

__all__ = [
    "Knob",
    "KnobTable",
    "KNOBS",
    "DEFAULT_SPACES",
    "POLE_RATIO",
    "SpaceError",
    "check_space",
    "default_space",
    "hyperparameters",
    "space_record",
    "is_identifier_knob",
    "KNOB_KEYWORDS",
]

#: third error pole / force-pair bandwidth (fixed keyword ``pole_ratio`` overrides it)
POLE_RATIO = 4.0
#: the keyword of a knob that is not passed on under its own name (:func:`hyperparameters`)
KNOB_KEYWORDS = {"pole_bandwidth": "poles", "memory_time": "beta"}


class SpaceError(ValueError):
    """A search space or one of its knobs is malformed (the message names method and knob)."""


@dataclass(frozen=True)
class Knob:
    """One searched hyperparameter.

    Attributes
    ----------
    name : str
    low, high : float
        The range searched (``low < high``; both > 0 on a log scale).
    scale : {"linear", "log"}
    integer : bool
        Values rounded to integers.
    why : str
        Why the range ends where it does (shown in the report next to an edge hit).
    off_high : bool
        The upper end of the range (``u = 1``) is "off": the value there is None (the
        ``prefilter`` knob: no prefilter); ``high`` only anchors the scale below it.
    """

    name: str
    low: float
    high: float
    scale: str = "linear"
    integer: bool = False
    why: str = ""
    off_high: bool = False

    def value(self, u: float) -> float | int | None:
        """The knob's value at unit coordinate ``u`` in [0, 1] (None: "off", :attr:`off_high`)."""
        u = min(max(float(u), 0.0), 1.0)
        if self.off_high and u >= 1.0:
            return None
        if self.scale == "log":
            v = math.exp(math.log(self.low) + u * (math.log(self.high) - math.log(self.low)))
        else:
            v = self.low + u * (self.high - self.low)
        v = min(max(v, self.low), self.high)
        return int(round(v)) if self.integer else float(v)

    def unit(self, value: float | None) -> float:
        """The unit coordinate of ``value`` (inverse of :meth:`value`; None is the "off" end)."""
        if value is None:
            if not self.off_high:
                raise ValueError(f"knob {self.name!r} has no 'off' value (None)")
            return 1.0
        if self.scale == "log":
            u = (math.log(value) - math.log(self.low)) / (math.log(self.high) - math.log(self.low))
        else:
            u = (value - self.low) / (self.high - self.low)
        return min(max(u, 0.0), 1.0)

    def as_dict(self) -> dict[str, Any]:
        """The knob as the search-space mapping holds it."""
        return {"low": self.low, "high": self.high, "scale": self.scale, "integer": self.integer}


#: the shared ranges: every method with a knob searches this range unless its space says otherwise
KNOBS: dict[str, Knob] = {
    k.name: k
    for k in (
        Knob(
            "pole_bandwidth",
            2.0,
            2000.0,
            "log",
            why="2 rad/s: a force estimate lagging by 0.5 s, slower than any manoeuvre's force "
            "change; 2000 rad/s: with the third pole 4x faster, beyond the 3142 rad/s Nyquist "
            "rate of the 1 ms sample time",
        ),
        Knob(
            "kp_scale", 0.0, 1.0, why="the definition: 0 is the classic PI observer (no direct term), 1 the optimal Kp"
        ),
        Knob(
            "memory_time",
            0.1,
            100.0,
            "log",
            why="0.1 s: 100 samples, 10 updates of the recursion (shorter, the model follows the "
            "noise: on clean data the held-out score doubles from 0.1 to 0.05 s); 100 s: 8x "
            "the 12 s training record, the same as no forgetting",
        ),
        Knob(
            "window",
            200,
            12000,
            "log",
            integer=True,
            why="200 columns: a few force changes; 12000: the whole training record",
        ),
        Knob(
            "fx_rate_std",
            1.0,
            1.0e6,
            "log",
            why="1 N/sqrt(s): a constant force; 1e6 N/sqrt(s): 3e4 N per sample, no smoothing",
        ),
        Knob(
            "prefilter",
            5.0,
            80.0,
            "log",
            off_high=True,
            why="5 Hz: an eighth of the EDWM's electrical mode (about 40 Hz at the nominal "
            "winding), half the 10 Hz that removed the speed sensor's lag bias; the upper end "
            "(80 Hz on the scale) is no prefilter: the raw data, on which the electrical "
            "eigenvalue is identified best clean (docs/findings.md); the five values an "
            "identification knob takes: 5, 10, 20, 40 Hz and none",
        ),
    )
}

_OBSERVER = ("pole_bandwidth", "kp_scale")
#: the knobs each built-in method searches when its campaign gives it no [tuning.space.<method>]
DEFAULT_SPACES: dict[str, tuple[str, ...]] = {
    "cffsir": ("memory_time", "prefilter") + _OBSERVER,
    "csir": ("window", "prefilter") + _OBSERVER,
    "aff": ("memory_time", "prefilter") + _OBSERVER,
    "rls": ("memory_time", "prefilter") + _OBSERVER,
    "riv": ("memory_time", "prefilter") + _OBSERVER,
    "pio_model": _OBSERVER,
    "pio_adapt": ("memory_time",) + _OBSERVER,
    "pi_classic": ("pole_bandwidth",),
    "kalman": ("fx_rate_std",),
}


def default_space(method: str) -> dict[str, dict[str, Any]]:
    """The search space a built-in method has without ``[tuning.space.<method>]``."""
    return {k: KNOBS[k].as_dict() for k in DEFAULT_SPACES.get(method, ())}


class KnobTable(Table):
    """One knob of ``[tuning.space.<method>]`` (or a plug-in's ``search_space``); a key left out
    is the shared knob's (:data:`KNOBS`)."""

    low: float | None = quantity(None, help="the lower end of the range")
    high: float | None = quantity(None, help="the upper end of the range")
    scale: Literal["linear", "log"] | None = None
    integer: bool | None = None


def check_space(method: str, space: Any, where: str = "") -> dict[str, Knob]:
    """Validate a method's search space; knobs of :data:`KNOBS` may omit what they share.

    Parameters
    ----------
    method : str
        Named in messages ("": a plug-in's space, named by ``where``).
    space : mapping knob -> mapping
        ``{"low": ..., "high": ..., "scale": "linear" | "log", "integer": bool}`` per knob;
        ``low`` and ``high`` may be left out for a knob of :data:`KNOBS` (its shared range),
        ``scale`` defaults to the shared knob's, else ``"linear"``.
    where : str
        Prefix of messages (file and table).

    Returns
    -------
    dict knob -> Knob
        In the order given.

    Raises
    ------
    SpaceError
        With every problem, each naming the method and knob (:class:`KnobTable`: an unknown key,
        a bound that is no finite number, an unknown scale; a missing bound of a knob not in
        :data:`KNOBS`, ``low >= high``, a log scale reaching 0, no integer in the range).
    """
    pre = f"{where} " if where else ""
    if not isinstance(space, Mapping):
        raise SpaceError(f"{pre}search space of method {method!r}: expected a table of knobs, got {space!r}")
    problems: list[str] = []
    out: dict[str, Knob] = {}
    for name, spec in space.items():
        w = f"{pre}method {method!r}, knob {name!r}" if method else f"{pre}knob {name!r}"
        if not isinstance(spec, Mapping):
            problems.append(f'{w}: expected an inline table {{ low = ..., high = ..., scale = "log" }}, got {spec!r}')
            continue
        table = check(KnobTable, spec, "", problems, root=w, tables=False)
        knob = None if table is None else _knob(str(name), table.model_dump(exclude_none=True), w, problems)
        if knob is not None:
            out[str(name)] = knob
    if problems:
        raise SpaceError("; ".join(problems))
    return out


def _knob(name: str, given: dict[str, Any], w: str, problems: list[str]) -> Knob | None:
    """The knob of a checked table (the shared knob's range, scale and reason where it gives
    none; the reason only while the range is the shared one); its problems are appended."""
    shared = KNOBS.get(name)
    if shared is None:
        missing = [k for k in ("low", "high") if k not in given]
        if missing:
            problems.append(f"{w}: missing {missing[0]!r} (only the shared knobs {sorted(KNOBS)} have a default range)")
            return None
    knob = dataclasses.replace(shared, **given) if shared else Knob(name, **given)
    if shared is not None and knob.as_dict() != shared.as_dict():
        knob = dataclasses.replace(knob, why="")
    low, high = knob.low, knob.high
    found = [
        (not low < high, f"low = {low} must be below high = {high}"),
        (knob.scale == "log" and not low > 0, f"a log scale needs low > 0, got low = {low}"),
        (knob.integer and math.ceil(low) > math.floor(high), f"no integer between low = {low} and high = {high}"),
    ]
    problems.extend(f"{w}: {text}" for bad, text in found if bad)
    return None if any(bad for bad, _ in found) else knob


def hyperparameters(method: str, values: Mapping[str, Any], fixed: Mapping[str, Any], Ts: float) -> dict[str, Any]:
    """The hyperparameter point (keywords of identify and make_estimator) of knob ``values``.

    ``fixed`` holds the method's fixed keywords; ``pole_ratio`` among them sets the third pole
    (default :data:`POLE_RATIO`) and is not passed on.
    """
    point = {k: v for k, v in fixed.items() if k != "pole_ratio"}
    ratio = float(fixed.get("pole_ratio", POLE_RATIO))
    for name, v in values.items():
        if name == "pole_bandwidth":
            w = float(v)
            point["poles"] = (-w, -w, -ratio * w)
        elif name == "memory_time":
            point["beta"] = 1.0 - Ts / float(v)
        elif name == "prefilter":
            point["prefilter"] = None if v is None else float(v)
        else:
            point[name] = v
    return point


def space_record(knobs: Mapping[str, Knob]) -> dict[str, dict[str, Any]]:
    """The space as the tuning record holds it (JSON): per knob its range and why it ends there
    (``"off_high": true`` for a knob whose upper end is "off", :attr:`Knob.off_high`)."""
    return {k: dict(kn.as_dict(), why=kn.why, **({"off_high": True} if kn.off_high else {})) for k, kn in knobs.items()}


def is_identifier_knob(method: str, name: str) -> bool:
    """Whether a knob changes the identification (an expensive fit) rather than the observer."""
    keyword = KNOB_KEYWORDS.get(name, name)
    return method in IDENTIFIED_METHODS and keyword in IDENTIFIER_KEYWORDS
