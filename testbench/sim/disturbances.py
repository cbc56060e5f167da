"""Disturbance cases applied to what the estimators measure (the plant's truth stays clean).

Three cases, as in the paper's evaluation (Wang et al. 2025, section 4; docs/runs.md section 4):

``clean``
    Nothing is added.
``noise``
    Zero-mean Gaussian white noise with standard deviation

    .. math:: \\sigma_c = \\ell \\, r_c, \\qquad \\ell = 0.05,

    where :math:`r_c` is the *reference level* of channel :math:`c` stated in the scenario
    (``[disturbance_reference]``, in the channel's unit: an RMS level of that signal in the
    manoeuvre, known before the run). A fixed, stated reference keeps the disturbance causal
    (independent of the signal it is added to) and makes the noise arrays computable in advance;
    the achieved ratio noise RMS / clean-signal RMS is recorded for every cell.
``interference``
    Irregular interference of level :math:`a_c = \\ell \\, r_c`, the sum of three independent
    components (all parameters in :class:`InterferenceParams`):

    * spikes: single-sample impulses arriving as a Bernoulli process with rate
      ``spike_rate`` [1/s] (probability ``spike_rate * dt`` per sample), each of height
      :math:`\\pm U(\\text{spike\\_min}, \\text{spike\\_max})\\, a_c` with a random sign;
    * bursts: episodes starting with rate ``burst_rate`` [1/s], lasting
      :math:`U(\\text{burst\\_min\\_s}, \\text{burst\\_max\\_s})` seconds, during which white
      Gaussian noise of standard deviation ``burst_sigma`` :math:`a_c` is added (a loose
      connector, an EMI episode);
    * offsets: a piecewise-constant offset that jumps at the events of a Bernoulli process with
      rate ``offset_rate`` [1/s] to a new value :math:`U(-1, 1)\\, \\text{offset\\_max}\\, a_c`
      (sensor drift, a ground shift); it starts at 0.

Every generator draws from a :class:`numpy.random.Generator` (PCG64) seeded by a
:class:`numpy.random.SeedSequence` built from the cell's seed and a stable key of the channel,
so the same seed gives bit-identical arrays and different channels get independent streams.
"""

from __future__ import annotations

import zlib
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from ..schema import Table, quantity, read_as

__all__ = [
    "CASES",
    "DisturbanceError",
    "InterferenceParams",
    "InterferenceTable",
    "DisturbanceCase",
    "channel_rng",
    "white_noise",
    "interference",
    "make_disturbance",
]

#: the disturbance cases, in the order used in tables
CASES: tuple[str, ...] = ("clean", "noise", "interference")


class DisturbanceError(ValueError):
    """A disturbance definition or request is invalid."""


@dataclass(frozen=True)
class InterferenceParams:
    """Parameters of the irregular interference (see the module docstring).

    Attributes
    ----------
    spike_rate : float
        Mean number of spikes per second [1/s].
    spike_min, spike_max : float
        Spike height range, in units of the level :math:`a_c` [-].
    burst_rate : float
        Mean number of burst starts per second [1/s].
    burst_min_s, burst_max_s : float
        Burst duration range [s].
    burst_sigma : float
        Standard deviation of the noise inside a burst, in units of :math:`a_c` [-].
    offset_rate : float
        Mean number of offset jumps per second [1/s].
    offset_max : float
        Largest offset magnitude, in units of :math:`a_c` [-].
    """

    spike_rate: float = 10.0
    spike_min: float = 2.0
    spike_max: float = 5.0
    burst_rate: float = 0.5
    burst_min_s: float = 0.02
    burst_max_s: float = 0.1
    burst_sigma: float = 2.0
    offset_rate: float = 0.5
    offset_max: float = 1.0

    def __post_init__(self) -> None:
        read_as(InterferenceTable, dict, vars(self), "interference", DisturbanceError)
        for lo, hi in (("spike_min", "spike_max"), ("burst_min_s", "burst_max_s")):
            if getattr(self, lo) > getattr(self, hi):
                raise DisturbanceError(
                    f"interference parameters need {lo} <= {hi}, got {getattr(self, lo)!r} > {getattr(self, hi)!r}"
                )

    @classmethod
    def from_mapping(cls, data: Mapping[str, float], where: str = "interference") -> InterferenceParams:
        """Build from a TOML table (:class:`InterferenceTable`); every problem, with ``where``
        and the key, is in the :class:`DisturbanceError`."""
        return read_as(InterferenceTable, cls, data, where, DisturbanceError)


class InterferenceTable(Table):
    """The keys of :class:`InterferenceParams` with their units and ranges (the
    ``[disturbance.interference]`` table of a campaign file; a key left out keeps its default)."""

    spike_rate: float | None = quantity(None, ge=0, unit="1/s", help="mean number of spikes per second")
    spike_min: float | None = quantity(None, ge=0, help="smallest spike height, in units of the level a_c")
    spike_max: float | None = quantity(None, ge=0, help="largest spike height, in units of a_c")
    burst_rate: float | None = quantity(None, ge=0, unit="1/s", help="mean number of burst starts per second")
    burst_min_s: float | None = quantity(None, gt=0, unit="s", help="shortest burst")
    burst_max_s: float | None = quantity(None, gt=0, unit="s", help="longest burst")
    burst_sigma: float | None = quantity(None, ge=0, help="standard deviation of the noise in a burst, in units of a_c")
    offset_rate: float | None = quantity(None, ge=0, unit="1/s", help="mean number of offset jumps per second")
    offset_max: float | None = quantity(None, ge=0, help="largest offset magnitude, in units of a_c")


@dataclass(frozen=True)
class DisturbanceCase:
    """One disturbance case: its name, level and interference parameters.

    Attributes
    ----------
    name : str
        One of :data:`CASES`.
    level : float
        Relative level :math:`\\ell` (0.05 = 5 %) [-].
    interference : InterferenceParams
        Used by the ``interference`` case only.
    """

    name: str
    level: float = 0.05
    interference: InterferenceParams = InterferenceParams()

    def __post_init__(self) -> None:
        if self.name not in CASES:
            raise DisturbanceError(f"unknown disturbance case {self.name!r}; valid cases: {list(CASES)}")
        if not np.isfinite(self.level) or self.level < 0:
            raise DisturbanceError(f"disturbance level must be finite and >= 0, got {self.level!r}")

    def generate(self, n: int, dt: float, reference: float, rng: np.random.Generator) -> np.ndarray:
        """The additive disturbance of one channel.

        Parameters
        ----------
        n : int
            Number of samples.
        dt : float
            Sample time [s].
        reference : float
            Reference level :math:`r_c` of the channel [channel unit].
        rng : numpy.random.Generator
            Source of randomness (see :func:`channel_rng`).

        Returns
        -------
        numpy.ndarray, shape (n,)
            Values to add to the measured channel [channel unit].
        """
        if not np.isfinite(reference) or reference < 0:
            raise DisturbanceError(f"reference level must be finite and >= 0, got {reference!r}")
        amplitude = self.level * reference
        if self.name == "clean":
            return np.zeros(n)
        if self.name == "noise":
            return white_noise(n, amplitude, rng)
        return interference(n, dt, amplitude, self.interference, rng)


def _channel_key(channel: str) -> int:
    # crc32 is stable across runs and platforms (unlike hash()).
    return zlib.crc32(channel.encode("utf-8"))


def channel_rng(seed: int, case: str, channel: str) -> np.random.Generator:
    """Independent, reproducible random stream for one (seed, case, channel).

    Parameters
    ----------
    seed : int
        Seed of the cell (non-negative).
    case : str
        Disturbance case name.
    channel : str
        Measured channel, e.g. ``"i_FL"``.
    """
    if int(seed) < 0:
        raise DisturbanceError(f"seed must be a non-negative integer, got {seed!r}")
    ss = np.random.SeedSequence(entropy=int(seed), spawn_key=(_channel_key(case), _channel_key(channel)))
    return np.random.Generator(np.random.PCG64(ss))


def white_noise(n: int, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """Zero-mean Gaussian white noise of standard deviation ``sigma`` [unit of sigma], shape (n,)."""
    return rng.standard_normal(n) * sigma


def _bernoulli_events(n: int, rate: float, dt: float, rng: np.random.Generator) -> np.ndarray:
    p = rate * dt
    if p > 1:
        raise DisturbanceError(f"event rate {rate} 1/s is too high for dt = {dt} s (rate * dt = {p} > 1)")
    return rng.random(n) < p


def interference(
    n: int, dt: float, amplitude: float, params: InterferenceParams, rng: np.random.Generator
) -> np.ndarray:
    """Irregular interference (spikes + bursts + offsets) of level ``amplitude``, shape (n,).

    See the module docstring for the definition. The random numbers are drawn in a fixed order
    (spikes, bursts, offsets), each as whole arrays, so the result depends only on the seed.
    """
    if dt <= 0:
        raise DisturbanceError(f"dt must be > 0, got {dt!r}")
    out = np.zeros(n)
    # spikes
    spikes = _bernoulli_events(n, params.spike_rate, dt, rng)
    heights = rng.uniform(params.spike_min, params.spike_max, n) * rng.choice((-1.0, 1.0), n)
    out[spikes] += heights[spikes] * amplitude
    # bursts
    starts = np.flatnonzero(_bernoulli_events(n, params.burst_rate, dt, rng))
    lengths = np.maximum(1, np.round(rng.uniform(params.burst_min_s, params.burst_max_s, starts.size) / dt)).astype(int)
    burst_noise = rng.standard_normal(n) * params.burst_sigma * amplitude
    in_burst = np.zeros(n + 1, dtype=int)
    np.add.at(in_burst, starts, 1)
    np.add.at(in_burst, np.minimum(starts + lengths, n), -1)
    mask = np.cumsum(in_burst[:n]) > 0
    out[mask] += burst_noise[mask]
    # offsets: piecewise constant, jumping at Bernoulli events
    jumps = _bernoulli_events(n, params.offset_rate, dt, rng)
    values = rng.uniform(-1.0, 1.0, n) * params.offset_max * amplitude
    idx = np.maximum.accumulate(np.where(jumps, np.arange(n), -1))
    offset = np.where(idx >= 0, values[np.maximum(idx, 0)], 0.0)
    out += offset
    return out


def make_disturbance(
    case: DisturbanceCase,
    references: Mapping[str, float],
    n: int,
    dt: float,
    seed: int,
) -> dict[str, np.ndarray]:
    """Disturbance arrays of every measured channel of a cell.

    Parameters
    ----------
    case : DisturbanceCase
    references : mapping str -> float
        Reference level per measured channel, e.g. ``{"U_FL": 120.0, "i_FL": 30.0, ...}``.
    n : int
        Number of samples.
    dt : float
        Sample time [s].
    seed : int
        Seed of the cell.

    Returns
    -------
    dict str -> numpy.ndarray of shape (n,)
    """
    return {ch: case.generate(n, dt, float(ref), channel_rng(seed, case.name, ch)) for ch, ref in references.items()}
