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
from collections.abc import Mapping
from typing import Any

__all__ = ["TRACKED_EIGENVALUES", "read_tracking"]

#: the eigenvalue a tracking run scores
TRACKED_EIGENVALUES = ("mechanical", "electrical")
_KEYS = {"eigenvalue", "step_time", "stationary"}


def _number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def read_tracking(data: Mapping[str, Any], kind: str, where: str, problems: list[str]) -> dict[str, Any]:
    """``[tracking]`` -> ``{"eigenvalue": str, "step_time": float | None, "stationary":
    (t0, t1) | None}`` for a tracking scenario, ``{}`` for the others; problems are appended."""
    raw = data.get("tracking")
    if kind != "tracking":
        if raw is not None:
            problems.append(f'{where}: [tracking] is for tracking scenarios only (kind = "tracking")')
        return {}
    if not isinstance(raw, dict):
        problems.append(f"{where}: a tracking scenario needs a [tracking] table (eigenvalue, step_time, stationary)")
        return {}
    w = f"{where} [tracking]"
    for key in raw:
        if key not in _KEYS:
            problems.append(f"{w}: unknown key {key!r}; valid keys: {sorted(_KEYS)}")
    out: dict[str, Any] = {"eigenvalue": None, "step_time": None, "stationary": None}
    eig = raw.get("eigenvalue")
    if eig not in TRACKED_EIGENVALUES:
        problems.append(f"{w}.eigenvalue: expected one of {list(TRACKED_EIGENVALUES)}, got {eig!r}")
    else:
        out["eigenvalue"] = eig
    if "step_time" in raw:
        if not _number(raw["step_time"]) or raw["step_time"] <= 0:
            problems.append(f"{w}.step_time: expected a time > 0 s, got {raw['step_time']!r}")
        else:
            out["step_time"] = float(raw["step_time"])
    if "stationary" in raw:
        st = raw["stationary"]
        if not isinstance(st, list) or len(st) != 2 or not all(map(_number, st)) or not 0 <= st[0] < st[1]:
            problems.append(f"{w}.stationary: expected [t0, t1] with 0 <= t0 < t1 [s], got {st!r}")
        else:
            out["stationary"] = (float(st[0]), float(st[1]))
    return out
