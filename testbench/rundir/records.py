"""The typed records of a run directory: one definition per JSON file, used by its writer and
its reader."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

__all__ = ["CellStatus"]


@dataclass(frozen=True)
class CellStatus:
    """Contents of ``cells/<cell_id>/status.json``.

    Attributes
    ----------
    cell_id, manoeuvre, case, kind : str
        Identity of the cell; kind is ``"identification"`` or ``"validation"``.
    state : str
        ``"done"`` or ``"failed"`` (anything else is shown as is, e.g. an interrupted cell).
    error : str or None
        Error message of a failed cell.
    wall_time_s : float or None
        Wall time of the cell [s].
    extra : dict
        Any further keys (scenario metadata such as event times), kept for display.
    variant : str
        Plant variant (``"nominal"`` when the status has none: a run from before the axis).
    repeat : int
        Repeat number (0 when the status has none).
    """

    cell_id: str
    manoeuvre: str
    case: str
    kind: str
    state: str
    error: str | None
    wall_time_s: float | None
    extra: dict[str, Any] = field(default_factory=dict)
    variant: str = "nominal"
    repeat: int = 0
