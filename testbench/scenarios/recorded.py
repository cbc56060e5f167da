"""Recorded logs as manoeuvres: a scenario of ``kind = "recorded"`` replays a measurement log.

Scenario file (paths relative to it)::

    [scenario]
    name = "bench_log"
    kind = "recorded"
    score_from = 0.5           # [s] after the log's first sample
    dt = 0.001                 # optional: the sample time the methods run at (default: the log's)
    seed = 0                   # optional: seeds the disturbance cases laid over the log
    plant = "Vehicle4WIDEV"    # optional: whose nominal EDWM parameters the model-based methods get
    [recorded]
    file = "logs/run12.mf4"    # .csv, .parquet or .mf4 (.mdf)
    time = "t"                 # time channel [s]
    role = "validation"        # or "identification": a dynamometer log as the identification run
    [recorded.channels]        # testbench signal = channel, or { channel = ..., scale = ..., unit = ... }
    U_FL = "U_FL"              # U_<w> [V], i_<w> [A], w_<w> [rad/s] for every wheel used
    fx_ref_FL = "Fx_FL"        # optional reference force [N]: the wheel is scored
    R_FL = "R_FL"              # optional winding resistance [Ohm]
    run = "run"                # optional: a new run wherever its value changes
    [disturbance_reference]    # U, i, w: levels of the disturbance cases (as every scenario)
    [plant_parameters]         # optional: overrides of the plant's nominal parameters

Any subset of the wheels ``FL, FR, RL, RR`` (each with ``U``, ``i`` and ``w``); the optional
vehicle-level channels ``vx``, ``vy`` [m/s], ``yaw_rate`` [rad/s], ``delta`` [rad] are copied to
the traces. ``scale`` multiplies the file's values (a channel in rpm takes ``scale =
0.10471975511965977, unit = "rpm"``); ``unit`` is the unit the file gives the channel, checked
where the file carries units (MDF4 channel units, Parquet field metadata ``unit``, a CSV header
``name [unit]``). Without ``unit`` and ``scale`` the file's unit must be the testbench's.

Resampling: the scenario's ``dt`` must be the log's sample time times an integer ``m >= 1``;
the replay takes every ``m``-th sample from the first (no interpolation, no anti-alias filter:
filter a log with content above ``1 / (2 dt)`` before). A log is checked when the scenario is
loaded (before the first cell): the file is read, every channel exists (misspelt names get the
close matches), the time increases with a constant step (within :data:`JITTER`), no channel has
NaN, ``dt`` fits, and the units match. :class:`RecordedLog.arrays` reads it again in the cell.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import AfterValidator, BeforeValidator, Field

from ..schema import Table, check, did_you_mean, nonzero, quantity
from ..signals import WHEELS
from .tables import ForceReferences, References

__all__ = ["JITTER", "SIGNAL_UNITS", "FORMATS", "LogError", "RecordedLog", "read_log", "parse_recorded"]

#: the largest deviation of a sample interval from the log's median interval, relative
JITTER = 1e-3
#: per-wheel testbench signals of a log and their units; fx_ref and R are optional
WHEEL_SIGNALS = {"U": "V", "i": "A", "w": "rad/s", "fx_ref": "N", "R": "Ohm"}
#: vehicle-level signals copied to the traces when the log has them
VEHICLE_SIGNALS = {"vx": "m/s", "vy": "m/s", "yaw_rate": "rad/s", "delta": "rad"}
#: the run index: a new run (the estimators start afresh) wherever its value changes
RUN_SIGNAL = "run"
SIGNAL_UNITS = {f"{q}_{w}": u for q, u in WHEEL_SIGNALS.items() for w in WHEELS} | VEHICLE_SIGNALS | {RUN_SIGNAL: "-"}
#: what a log is used as
ROLES = ("validation", "identification")
#: file suffix -> format
FORMATS = {".csv": "csv", ".parquet": "parquet", ".pq": "parquet", ".mf4": "mdf", ".mdf": "mdf"}
#: spellings of a unit taken as the same unit
_UNIT_ALIASES = {
    "V": {"v", "volt", "volts"},
    "A": {"a", "amp", "ampere", "amperes"},
    "rad/s": {"rad/s", "rad s-1", "rad*s^-1", "rad/sec", "rad s^-1"},
    "N": {"n", "newton", "newtons"},
    "s": {"s", "sec", "second", "seconds"},
    "m/s": {"m/s", "m s-1", "m*s^-1", "m s^-1"},
    "rad": {"rad", "radian", "radians"},
    "Ohm": {"ohm", "ohms", "\u03c9", "\u2126"},
}


class LogError(ValueError):
    """A recorded log cannot be used (the message names the file and the channel)."""


def _same_unit(found: str, expected: str) -> bool:
    f = found.strip()
    return f == expected or f.lower() in _UNIT_ALIASES.get(expected, {expected.lower()})


@dataclass(frozen=True)
class Channel:
    """One testbench signal of a log: the file's channel, its scale and the unit it has there."""

    signal: str
    channel: str
    scale: float = 1.0
    unit: str | None = None


@dataclass(frozen=True)
class RecordedLog:
    """A checked log (picklable, without its samples).

    Attributes
    ----------
    file : str
        Absolute path of the log.
    time : str
        Time channel [s].
    channels : tuple of Channel
    wheels : tuple of str
        Wheels the log has (in ``FL, FR, RL, RR`` order).
    scored_wheels : tuple of str
        Wheels with a reference force (``fx_ref_<w>``): the ones scored.
    step : int
        Every ``step``-th sample of the log is replayed (``dt`` / the log's sample time).
    samples : int
        Samples of the replay at ``dt``.
    log_dt : float
        The log's sample time [s].
    runs : tuple of int
        Samples of every run, in order (one run without a ``run`` channel).
    role : {"validation", "identification"}
    """

    file: str
    time: str
    channels: tuple[Channel, ...]
    wheels: tuple[str, ...]
    scored_wheels: tuple[str, ...]
    step: int
    samples: int
    log_dt: float
    runs: tuple[int, ...] = ()
    role: str = "validation"
    signature: tuple = field(default=(), repr=False)

    def has(self, signal: str) -> bool:
        """Whether the log has the testbench signal ``signal`` (e.g. ``"R_FL"``)."""
        return any(c.signal == signal for c in self.channels)

    def arrays(self) -> dict[str, np.ndarray]:
        """``t`` [s] and every signal of :attr:`channels`, scaled, at the replay's sample time."""
        return dict(_load(self))


@functools.lru_cache(maxsize=2)  # the cells of one log tend to follow each other in a worker
def _load(log: RecordedLog) -> dict[str, np.ndarray]:
    raw, _ = read_log(Path(log.file), [log.time] + [c.channel for c in log.channels])
    sel = slice(0, log.step * log.samples, log.step)
    out = {"t": np.ascontiguousarray(raw[log.time][sel], dtype=float)}
    for c in log.channels:
        x = np.asarray(raw[c.channel], dtype=float)[sel]
        out[c.signal] = x * c.scale if c.scale != 1.0 else np.ascontiguousarray(x)
    return out


# ------------------------------------------------------------------------------ reading
def read_log(path: Path, names: list[str]) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """Channels ``names`` of a log -> (arrays, units the file gives them, '' where none).

    Raises
    ------
    LogError
        Unreadable file, unknown format, a missing channel (with close matches), channels
        sampled at other times than the first (MDF4).
    """
    fmt = FORMATS.get(path.suffix.lower())
    if fmt is None:
        raise LogError(f"{path}: unknown log format {path.suffix!r}; expected one of {sorted(FORMATS)}")
    if not path.is_file():
        raise LogError(f"{path}: the log file does not exist")
    reader = {"csv": _read_csv, "parquet": _read_parquet, "mdf": _read_mdf}[fmt]
    try:
        return reader(path, names)
    except LogError:
        raise
    except Exception as exc:  # the readers' own errors: a file they cannot read
        raise LogError(
            f"{path}: cannot read the {fmt.upper()} log: {type(exc).__name__}: {' '.join(str(exc).split())}"
        ) from None


def _missing(path: Path, names: list[str], have: list[str]) -> None:
    missing = [n for n in dict.fromkeys(names) if n not in have]
    if missing:
        parts = []
        for n in missing:
            parts.append(f"{n!r}" + did_you_mean(n, have))
        raise LogError(
            f"{path}: no channel {', '.join(parts)} in the log; it has {len(have)} channel(s): {sorted(have)[:40]}"
        )


def _read_csv(path: Path, names: list[str]) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    import pandas as pd

    header = pd.read_csv(path, nrows=0).columns.tolist()
    base, units = {}, {}
    for col in header:  # "name [unit]" carries a unit
        name, unit = str(col).strip(), ""
        if name.endswith("]") and " [" in name:
            name, unit = name[:-1].split(" [", 1)
        base[name], units[name] = col, unit
    _missing(path, names, list(base))
    used = list(dict.fromkeys(names))
    frame = pd.read_csv(path, usecols=[base[n] for n in used])
    out = {}
    for n in used:
        col = frame[base[n]]
        if col.dtype.kind not in "fiu":
            bad = col[pd.to_numeric(col, errors="coerce").isna() & col.notna()]
            raise LogError(f"{path}: channel {n!r} is not numeric (row {int(bad.index[0]) + 2}: {bad.iloc[0]!r})")
        out[n] = col.to_numpy(dtype=float)
    return out, {n: units[n] for n in used}


def _read_parquet(path: Path, names: list[str]) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    import pyarrow.parquet as pq

    schema = pq.read_schema(path)
    _missing(path, names, list(schema.names))
    used = list(dict.fromkeys(names))
    table = pq.read_table(path, columns=used)
    out, units = {}, {}
    for n in used:
        fld = table.schema.field(n)
        meta = fld.metadata or {}
        units[n] = meta.get(b"unit", b"").decode("utf-8", "replace")
        col = table.column(n)
        if not (str(fld.type).startswith(("double", "float", "int", "uint", "halffloat"))):
            raise LogError(f"{path}: channel {n!r} is not numeric (type {fld.type})")
        out[n] = col.to_numpy().astype(float)
    return out, units


def _read_mdf(path: Path, names: list[str]) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    from asammdf import MDF

    with MDF(str(path)) as mdf:
        have = list(mdf.channels_db)
        _missing(path, names, have)
        used = list(dict.fromkeys(names))
        signals = mdf.select(used, copy_master=False)
        out, units = {}, {}
        first_t = None
        for n, sig in zip(used, signals):
            if np.asarray(sig.samples).dtype.kind not in "fiu":
                raise LogError(f"{path}: channel {n!r} is not numeric (dtype {np.asarray(sig.samples).dtype})")
            out[n] = np.asarray(sig.samples, dtype=float)
            units[n] = str(sig.unit or "")
            t = np.asarray(sig.timestamps, dtype=float)
            if first_t is None:
                first_t = t
            elif t.shape != first_t.shape or not np.array_equal(t, first_t):
                raise LogError(
                    f"{path}: channel {n!r} is recorded at other times than {used[0]!r} "
                    "(another raster or group); resample the log onto one raster first"
                )
    return out, units


# ------------------------------------------------------------------------------ checking
def _signal(sig: str) -> str:
    if sig not in SIGNAL_UNITS:
        raise ValueError(
            "unknown testbench signal"
            + did_you_mean(sig, SIGNAL_UNITS)
            + "; valid: U_<w>, i_<w>, w_<w>, fx_ref_<w>, R_<w> (w in FL, FR, RL, RR), "
            + ", ".join(VEHICLE_SIGNALS)
            + ", "
            + RUN_SIGNAL
        )
    return sig


def _channel(spec: Any) -> Any:
    """``signal = "channel"`` is ``{ channel = "channel" }``."""
    if isinstance(spec, str):
        return {"channel": spec}
    if not isinstance(spec, dict):
        raise ValueError(f'expected a channel name or {{ channel = "...", scale = ..., unit = "..." }}, got {spec!r}')
    return spec


class _ChannelTable(Table):
    """One testbench signal's channel in the log: ``signal = scale * channel``."""

    channel: str = Field(..., description="the channel's name in the log")
    scale: Annotated[float, AfterValidator(nonzero)] = 1.0
    unit: str | None = Field(None, description="the unit the file gives the channel")


class RecordedTable(Table):
    """``[recorded]`` of a recorded scenario."""

    file: str = Field(..., description="the log file, relative to the scenario file")
    time: str = Field(..., description="the time channel")
    channels: dict[Annotated[str, AfterValidator(_signal)], Annotated[_ChannelTable, BeforeValidator(_channel)]] = (
        Field(..., min_length=1, description='of testbench signal = channel (U_FL = "...", i_FL = ..., w_FL = ...)')
    )
    role: Literal[ROLES] = "validation"  # type: ignore[valid-type]


class RecordedHead(Table):
    """``[scenario]`` of a recorded scenario (``kind = "recorded"``): no driver, sensors or plant
    run, the log is what was measured."""

    name: str = Field(..., description="the file name stem")
    title: str | None = None
    description: str = ""
    kind: Literal["recorded"]
    plant: Literal["Vehicle4WIDEV", "ChassisDynamometer"] | None = None
    dt: float | None = quantity(None, unit="s", gt=0, help="the campaign's sample time (default: the log's)")
    score_from: float = quantity(0.5, unit="s", ge=0, help="earlier samples of each run are not scored")
    seed: int = quantity(0, ge=0, help="the base seed")
    eig_every: int = quantity(10, ge=1, help="eigenvalues recorded every this many samples")


class RecordedFile(Table):
    """A recorded scenario file (:mod:`testbench.scenarios.recorded` reads ``[recorded]``)."""

    scenario: RecordedHead
    recorded: RecordedTable = Field(..., description="of the log: file, time, channels")
    plant_parameters: dict[str, float] = Field({}, description="FMU parameter start values")
    disturbance_reference: References = Field({}, validate_default=True)


class RecordedIdentFile(RecordedFile):
    """A recorded identification log (``role = "identification"``): its force level too."""

    disturbance_reference: ForceReferences = Field({}, validate_default=True)


def _wheels(channels: list[Channel], where: str, problems: list[str]) -> tuple[tuple[str, ...], tuple[str, ...]]:
    given = {c.signal for c in channels}
    wheels, scored = [], []
    for w in WHEELS:
        have = [q for q in ("U", "i", "w") if f"{q}_{w}" in given]
        if have and len(have) < 3:
            missing = [f"{q}_{w}" for q in ("U", "i", "w") if f"{q}_{w}" not in given]
            problems.append(f"{where} [recorded.channels]: wheel {w} needs U_{w}, i_{w} and w_{w}; missing {missing}")
        if len(have) == 3:
            wheels.append(w)
            if f"fx_ref_{w}" in given:
                scored.append(w)
        elif f"fx_ref_{w}" in given:
            problems.append(f"{where} [recorded.channels].fx_ref_{w}: wheel {w} has no U_{w}, i_{w}, w_{w}")
    if not wheels and not problems:
        problems.append(
            f"{where} [recorded.channels]: needs U_<w>, i_<w> and w_<w> of at least one wheel (FL, FR, RL, RR)"
        )
    return tuple(wheels), tuple(scored)


def _check_time(t: np.ndarray, name: str, path: Path) -> float:
    """The log's sample time [s]; LogError when the time is not increasing with a constant step."""
    if t.size < 2:
        raise LogError(f"{path}: the log has {t.size} sample(s); expected a run of samples")
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise LogError(
            f"{path}: time channel {name!r} has {bad.size} non-finite value(s), the first at sample {int(bad[0])}"
        )
    d = np.diff(t)
    back = np.flatnonzero(d <= 0)
    if back.size:
        k = int(back[0])
        raise LogError(
            f"{path}: time channel {name!r} is not increasing: sample {k + 1} at "
            f"t = {t[k + 1]!r} s follows t = {t[k]!r} s ({back.size} such step(s))"
        )
    period = float(np.median(d))
    dev = np.abs(d - period)
    worst = int(np.argmax(dev))
    if dev[worst] > JITTER * period:
        raise LogError(
            f"{path}: time channel {name!r} is irregular: the sample time is {period:g} s "
            f"but the step after t = {t[worst]:.6g} s is {d[worst]:g} s (more than "
            f"{JITTER:g} relative off); fxbench replays logs with a constant sample time"
        )
    return float((t[-1] - t[0]) / (t.size - 1))


def _check_values(
    raw: Mapping[str, np.ndarray], t: np.ndarray, channels: list[Channel], path: Path, problems: list[str]
) -> None:
    for c in channels:
        x = raw[c.channel]
        bad = ~np.isfinite(x)
        if bad.any():
            idx = np.flatnonzero(bad)
            gaps = int(np.count_nonzero(np.diff(idx) > 1)) + 1
            problems.append(
                f"{path}: channel {c.channel!r} ({c.signal}) has {idx.size} NaN or "
                f"infinite sample(s) in {gaps} gap(s), the first at t = {t[idx[0]]:.6g} s; "
                "fxbench replays complete logs (cut the log or fill the gap first)"
            )


def _check_units(units: Mapping[str, str], time: str, channels: list[Channel], path: Path, problems: list[str]) -> None:
    tu = units.get(time, "")
    if tu and not _same_unit(tu, "s"):
        problems.append(f"{path}: time channel {time!r} has unit {tu!r}; expected s")
    for c in channels:
        found = units.get(c.channel, "")
        expected = SIGNAL_UNITS[c.signal]
        if c.signal == RUN_SIGNAL:
            continue
        if c.unit is not None:
            if found and found.strip() != c.unit.strip():
                problems.append(
                    f"{path}: channel {c.channel!r} ({c.signal}) has unit {found!r} in the "
                    f"file, not the {c.unit!r} its entry declares"
                )
        elif found and c.scale == 1.0 and not _same_unit(found, expected):
            problems.append(
                f"{path}: channel {c.channel!r} ({c.signal}) has unit {found!r}; expected "
                f"{expected} (or give {{ channel = {c.channel!r}, scale = ..., unit = "
                f"{found!r} }} to convert it)"
            )


def check_log(
    rec: RecordedTable, base: Path, dt: float | None, where: str, problems: list[str]
) -> tuple[RecordedLog | None, float]:
    """The log a checked ``[recorded]`` table names, checked; (log or None, dt).

    ``dt``: the scenario's sample time (None: the log's). Problems are appended to ``problems``.
    """
    channels = [Channel(sig, c.channel, c.scale, c.unit) for sig, c in rec.channels.items()]
    wheels, scored = _wheels(channels, where, problems)
    if problems:
        return None, dt or 0.0
    path = (base / rec.file).resolve()
    time = rec.time
    try:
        raw, units = read_log(path, [time] + [c.channel for c in channels])
        t = raw[time]
        log_dt = _check_time(t, time, path)
    except LogError as exc:
        problems.append(f"{where} [recorded]: {exc}")
        return None, dt or 0.0
    _check_values(raw, t, channels, path, problems)
    _check_units(units, time, channels, path, problems)
    step = 1
    if dt is None:
        dt = log_dt
    else:
        ratio = dt / log_dt
        step = int(round(ratio))
        if step < 1 or abs(ratio - step) > 1e-6 * ratio:
            problems.append(
                f"{where} [scenario].dt: {dt:g} s does not fit the log's sample time "
                f"{log_dt:g} s ({path.name}); dt must be the log's sample time times an "
                f"integer >= 1 (the replay takes every m-th sample)"
            )
            step = 1
    samples = (t.size - 1) // step + 1
    runs: tuple[int, ...] = (samples,)
    run = next((c for c in channels if c.signal == RUN_SIGNAL), None)
    if run is not None and not problems:
        index = raw[run.channel][::step][:samples]
        starts = np.flatnonzero(np.r_[True, index[1:] != index[:-1]])
        runs = tuple(int(n) for n in np.diff(np.r_[starts, samples]))
    role = rec.role
    st = path.stat()
    log = RecordedLog(
        str(path),
        time,
        tuple(channels),
        wheels,
        scored,
        step,
        samples,
        log_dt,
        runs,
        role,
        (st.st_mtime_ns, st.st_size),
    )
    return log, float(dt)


def parse_recorded(path: Path, data: Mapping[str, Any]) -> Any:
    """A scenario file of ``kind = "recorded"`` -> :class:`testbench.scenarios.Scenario`
    (a validation manoeuvre that replays the log; ``recorded`` holds it).

    Raises
    ------
    testbench.scenarios.ScenarioError
        Every problem of the file and of the log.
    """
    from ..sim.driver import DynoSegment
    from ..sim.sensors import SensorSpec
    from . import build_scenario, raise_problems

    where = str(path)
    problems: list[str] = []
    ident = isinstance(data.get("recorded"), dict) and data["recorded"].get("role") == "identification"
    hint = " (a recorded scenario has no driver, sensors or plant run: the log is what was measured)"
    rec = check(RecordedIdentFile if ident else RecordedFile, data, where, problems, hint=hint)
    if rec is not None and rec.scenario.name != path.stem:
        problems.append(
            f"{where} [scenario].name: must equal the file name stem {path.stem!r}, got {rec.scenario.name!r}"
        )
    raise_problems(problems)
    assert rec is not None  # (check() reported why it is None)
    head = rec.scenario
    plant = head.plant or ("ChassisDynamometer" if ident else "Vehicle4WIDEV")
    dt = head.dt
    log, dt = check_log(rec.recorded, path.parent, dt, where, problems)
    raise_problems(problems)
    assert log is not None  # (check_log() reported why it is None)
    if plant != "Vehicle4WIDEV" and log.wheels != ("FL",):
        problems.append(f"{where} [recorded.channels]: a {plant} log has the wheel FL only, got {list(log.wheels)}")
    if ident:
        if plant != "ChassisDynamometer":
            problems.append(
                f"{where} [scenario].plant: an identification log is a dynamometer run "
                f"(ChassisDynamometer, wheel FL), got {plant!r}"
            )
        if log.scored_wheels != ("FL",):
            problems.append(
                f"{where} [recorded.channels]: an identification log needs the measured "
                "force fx_ref_FL (what the identifiers are given)"
            )
        if len(log.runs) < 2:
            problems.append(
                f"{where} [recorded.channels]: an identification log needs >= 2 runs (a "
                f"'{RUN_SIGNAL}' channel; the last run is held out for tuning), got "
                f"{len(log.runs)}"
            )
    raise_problems(problems)
    return build_scenario(
        head,
        path,
        kind=log.role,
        plant=plant,
        dt=float(dt),
        plant_parameters=dict(rec.plant_parameters),
        driver=None,  # a replayed log has no driver (Scenario.driver: no None yet)
        steering=None,
        segments=tuple(DynoSegment(throttle=0.0, duration=n * dt) for n in log.runs),
        sensors=SensorSpec(),
        references=rec.disturbance_reference.model_dump(exclude_none=True),
        recorded=log,
    )
