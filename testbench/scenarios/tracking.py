"""The ``[tracking]`` table of a tracking scenario (``kind = "tracking"``, docs/runs.md,
"Tracking runs"): what the tracking metrics score.

Keys (all times within the run [s], from its start):

* ``eigenvalue`` (str, required): the eigenvalue that the parameter change moves and that
  ``track_delay`` and ``track_spread`` score, ``"mechanical"`` (the slow one, closer to 1 in
  discrete time) or ``"electrical"`` (the fast one);
* ``step_time`` (float, optional): the time of a parameter step; ``track_delay`` is measured
  after it (no step: no ``track_delay``);
* ``stationary`` ([t0, t1], optional): a stretch without parameter change after convergence,
  where ``track_spread`` is measured (none: no ``track_spread``).
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import BeforeValidator, Field

from ..schema import Table, quantity

__all__ = ["TRACKED_EIGENVALUES", "TrackingTable"]

#: the eigenvalue a tracking run scores
TRACKED_EIGENVALUES = ("mechanical", "electrical")


def _interval(value: Any) -> tuple[float, float]:
    ok = isinstance(value, list) and len(value) == 2
    ok = ok and all(isinstance(t, (int, float)) and not isinstance(t, bool) and math.isfinite(t) for t in value)
    if not (ok and 0 <= value[0] < value[1]):
        raise ValueError(f"expected [t0, t1] with 0 <= t0 < t1 [s], got {value!r}")
    return float(value[0]), float(value[1])


class TrackingTable(Table):
    """``[tracking]``."""

    eigenvalue: Literal[TRACKED_EIGENVALUES] = Field(..., description="the eigenvalue the change moves")  # type: ignore[valid-type]
    step_time: float | None = quantity(None, gt=0, unit="s", help="the time of a parameter step")
    stationary: Annotated[tuple[float, float], BeforeValidator(_interval)] | None = None
