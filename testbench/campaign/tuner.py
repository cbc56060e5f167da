"""The tuner: a seeded, deterministic search of a method's knobs within a budget of evaluations.

Design (the same for every method, so every method gets the same reach and budget):

1. **Start**: a scrambled Sobol sample (``scipy.stats.qmc.Sobol``, seeded) of ``n0`` points in
   the unit cube of the knobs, ``n0`` the largest power of two not above half the budget (16
   of 48), which covers every knob's range evenly.
2. **Refinement**: compass searches: each knob in turn is moved by ``+h`` then ``-h`` in unit
   coordinates (clipped to the range, so an optimum beyond a bound is approached up to the
   bound itself); the first improvement becomes the centre; a sweep without one halves ``h``
   (from 1/4); a search ends at its share of the budget or when ``h`` falls below 1/512. Two
   searches share the rest of the budget equally: one from the best start point, one from the
   best start point at least 1/4 away from it in some knob that is not expensive (below; a second
   basin: the improved PIO's
   direct term, for one, makes a slow observer with a large ``kp_scale`` a local optimum
   apart from the fast one with a small ``kp_scale``); what remains of the budget goes on
   from the best point found.

Knob values are evaluated once (a point repeating an earlier one, after integer rounding, is
skipped and costs nothing). A failed evaluation (an exception or a non-finite score) is recorded
and loses. Ties: the first point evaluated wins. *Expensive* knobs (those that change an
identification, refitted for every new value) move on a lattice of 1/4 (five values over the
range), so a method needs at most five fits per such knob (each fitted value is cached by the
caller): the fits and the held-out runs are the tuning's cost.

The result for a seed is bit-identical on every run and executor: the sample depends on the seed
only, the refinement on the scores only.

Example
-------
>>> from testbench.campaign.search_space import Knob
>>> knobs = {"x": Knob("x", 0.1, 100.0, "log")}
>>> r = tune(knobs, lambda v: (math.log10(v["x"]) - 0.5) ** 2, budget=48, seed=1)
>>> round(math.log10(r.best_values["x"]), 2)
0.5
>>> r.at_edge
{'x': False}
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .search_space import Knob

__all__ = ["Trial", "TuningResult", "tune", "tuner_seed", "EDGE_TOLERANCE"]

#: a chosen knob whose unit coordinate is within this of 0 or 1 is at the edge of its range
EDGE_TOLERANCE = 0.01
_H0, _H_MIN = 0.25, 1.0 / 512
_START_LATTICE, _REFINE_LATTICE = 4, 4


@dataclass(frozen=True)
class Trial:
    """One evaluation: the knob values, their unit coordinates, the score (None: failed)."""

    values: dict[str, Any]
    unit: tuple[float, ...]
    score: float | None
    error: str | None = None
    stage: str = "start"


@dataclass
class TuningResult:
    """What :func:`tune` did: every trial in order, the best one, and its edge hits."""

    knobs: dict[str, Knob]
    trials: list[Trial] = field(default_factory=list)
    best: int | None = None
    seed: int = 0
    budget: int = 0

    @property
    def best_values(self) -> dict[str, Any] | None:
        return None if self.best is None else self.trials[self.best].values

    @property
    def at_edge(self) -> dict[str, str | bool]:
        """Per knob: ``"low"`` or ``"high"`` when the chosen value is at that end of its range
        (within :data:`EDGE_TOLERANCE` of it in unit coordinates), else False."""
        if self.best is None:
            return {k: False for k in self.knobs}
        u = self.trials[self.best].unit
        return {
            k: ("low" if u[j] <= EDGE_TOLERANCE else "high" if u[j] >= 1 - EDGE_TOLERANCE else False)
            for j, k in enumerate(self.knobs)
        }


def tuner_seed(cell_seed: int, method: str) -> int:
    """The tuner's seed of one method in one identification cell (from the cell's seed, so
    repeats differ and a re-run is identical)."""
    ss = np.random.SeedSequence([int(cell_seed), zlib.crc32(method.encode())])
    return int(ss.generate_state(1, dtype=np.uint32)[0])


def _snap(u: float, lattice: int) -> float:
    return min(max(round(u * lattice) / lattice, 0.0), 1.0)


class _Search:
    """The state of one search: the knobs, the trials so far, the budget."""

    def __init__(
        self,
        knobs: dict[str, Knob],
        objective: Callable[[dict[str, Any]], float],
        budget: int,
        seed: int,
        expensive: Collection[str],
    ) -> None:
        self.knobs, self.objective, self.budget = knobs, objective, budget
        self.names = list(knobs)
        self.costly = [n in expensive for n in self.names]
        self.res = TuningResult(knobs, seed=int(seed), budget=int(budget))
        self.seen: set[tuple] = set()

    @property
    def full(self) -> bool:
        return len(self.res.trials) >= self.budget

    def evaluate(self, u: np.ndarray, stage: str) -> float | None:
        """Score of the point at ``u`` (None: already evaluated, or the budget is spent)."""
        res = self.res
        if self.full:
            return None
        values = {n: self.knobs[n].value(u[j]) for j, n in enumerate(self.names)}
        key = tuple(values.values())
        if key in self.seen:
            return None
        self.seen.add(key)
        unit = tuple(self.knobs[n].unit(values[n]) for n in self.names)
        try:
            s = float(self.objective(values))
            if not math.isfinite(s):
                raise FloatingPointError(f"non-finite score {s}")
            trial = Trial(values, unit, s, None, stage)
        except Exception as exc:  # recorded; the point loses
            trial = Trial(values, unit, None, f"{type(exc).__name__}: {exc}", stage)
        res.trials.append(trial)
        if trial.score is not None:
            best = None if res.best is None else res.trials[res.best].score
            if best is None or trial.score < best:
                res.best = len(res.trials) - 1
        return math.inf if trial.score is None else trial.score

    def start(self) -> None:
        """The Sobol start (more points while none has succeeded, at most 8 rounds)."""
        from scipy.stats import qmc

        n0 = 1 << max(0, int(math.floor(math.log2(max(1, self.budget // 2)))))
        sobol = qmc.Sobol(len(self.names), scramble=True, seed=np.random.default_rng(self.res.seed))
        for _ in range(8):
            for u in sobol.random(n0):
                u = np.array([_snap(x, _START_LATTICE) if c else x for x, c in zip(u, self.costly)])
                self.evaluate(u, "start")
            if self.res.best is not None or self.full:
                break

    def compass(self, centre: int, limit: int) -> None:
        """Compass search from trial ``centre`` until ``limit`` trials or the finest step."""
        limit = min(limit, self.budget)
        h = _H0
        while len(self.res.trials) < limit and h >= _H_MIN:
            improved = False
            for j in range(len(self.names)):
                for sign in (1.0, -1.0):
                    base = self.res.trials[centre]
                    u = np.array(base.unit)
                    step = max(h, 1.0 / _REFINE_LATTICE) if self.costly[j] else h
                    u[j] = min(max(u[j] + sign * step, 0.0), 1.0)
                    if self.costly[j]:
                        u[j] = _snap(u[j], _REFINE_LATTICE)
                    n = len(self.res.trials)
                    s = self.evaluate(u, "refine")
                    if s is not None and base.score is not None and s < base.score:
                        centre, improved = n, True
                        break
                if len(self.res.trials) >= limit:
                    return
            if not improved:
                h /= 2

    def second_start(self) -> int | None:
        """The best start point at least 1/4 away from the best one in some knob (a cheap one,
        when there are cheap knobs: the expensive ones are searched on their lattice anyway)."""
        res, first = self.res, self.res.best
        if first is None:  # no start point succeeded
            return None
        dims = [j for j, c in enumerate(self.costly) if not c] or list(range(len(self.names)))
        ref = res.trials[first].unit
        far = [
            n
            for n, t in enumerate(res.trials)
            if t.score is not None and n != first and max(abs(t.unit[j] - ref[j]) for j in dims) >= _H0
        ]
        return min(far, key=lambda n: (res.trials[n].score, n)) if far else None


def tune(
    knobs: Mapping[str, Knob],
    objective: Callable[[dict[str, Any]], float],
    budget: int,
    seed: int,
    expensive: Collection[str] = (),
) -> TuningResult:
    """Minimise ``objective(values)`` over the knobs' ranges with at most ``budget`` evaluations.

    Parameters
    ----------
    knobs : mapping name -> Knob
        The search space (:func:`testbench.campaign.search_space.check_space`); empty: one
        evaluation of ``objective({})``.
    objective : callable
        Knob values -> score (lower is better); an exception or a non-finite score marks the
        point as failed.
    budget : int
        Maximum number of evaluations (>= 1).
    seed : int
        Seed of the Sobol start.
    expensive : collection of str
        Knobs kept on a coarse lattice (module docstring).

    Returns
    -------
    TuningResult
    """
    if budget < 1:
        raise ValueError(f"budget must be >= 1 evaluation, got {budget}")
    search = _Search(dict(knobs), objective, budget, seed, expensive)
    if not search.names:
        search.evaluate(np.zeros(0), "start")
        return search.res
    search.start()
    if search.res.best is None:
        return search.res
    # two compass searches: from the best start point, and from the best one at least 1/4
    # away from it in some knob (another basin), each with half of the rest of the budget;
    # what remains goes on from the better of the two
    starts = [search.res.best]
    other = search.second_start()
    if other is not None:
        starts.append(other)
    share = (budget - len(search.res.trials)) // len(starts)
    for centre in starts:
        search.compass(centre, len(search.res.trials) + share)
    search.compass(search.res.best, budget)
    return search.res
