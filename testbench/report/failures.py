"""Methods that failed inside a finished cell: which method, which cell and wheels, and why.

A cell records them in its ``status.json`` as ``method_failures`` (``"<method>/<wheel>"`` ->
reason): an estimator that raised or gave a non-finite estimate, an estimator FMU that crashed,
hung, exited or returned an error, a method whose tuning or eigenvalue track failed in an
identification cell. The cell itself is done; the failed method's metrics are NaN from then on
(or, in an identification cell, missing). The report lists them (a table, a line at a glance,
a mark beside the method in the tables) and ``fxbench run``/``report`` print one line each, so
a failed method is never shown as merely absent or as a number that diverged.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from ..rundir import RunData
from ..signals import WHEELS
from .figures import method_label
from .svg import esc

__all__ = ["MethodFailure", "method_failures", "failed_keys", "failures_table", "failure_lines"]

#: longest reason shown (the whole text is in the cell's status.json)
REASON_LIMIT = 300


@dataclass(frozen=True)
class MethodFailure:
    """One method of one cell that failed on ``wheels`` for one reason (one line)."""

    cell_id: str
    kind: str
    manoeuvre: str
    case: str
    variant: str
    repeat: int
    method: str
    wheels: tuple[str, ...]
    reason: str

    @property
    def key(self) -> tuple[str, str, str, str]:
        """(manoeuvre, case, variant, method): the key of the statistics tables."""
        return self.manoeuvre, self.case, self.variant, self.method

    @property
    def where(self) -> str:
        """``cell <id>, wheel(s) FL, FR``."""
        wheels = ", ".join(self.wheels)
        return f"cell {self.cell_id}, wheel{'s' if len(self.wheels) > 1 else ''} {wheels}"


def one_line(text: str, limit: int = REASON_LIMIT) -> str:
    """``text`` on one line (whitespace collapsed), at most ``limit`` characters."""
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def method_failures(run: RunData) -> list[MethodFailure]:
    """The recorded method failures of every cell, in cell order, one per method and reason
    (the wheels that failed for it in wheel order)."""
    out = []
    rank = {w: i for i, w in enumerate(WHEELS)}
    for c in run.cells:
        raw = c.extra.get("method_failures")
        if not isinstance(raw, dict):
            continue
        grouped: dict[tuple[str, str], list[str]] = {}
        for key, reason in raw.items():
            method, _, wheel = str(key).partition("/")
            grouped.setdefault((method, one_line(reason)), []).append(wheel or "?")
        for (method, reason), wheels in grouped.items():
            wheels.sort(key=lambda w: rank.get(w, len(rank)))
            out.append(
                MethodFailure(
                    c.cell_id, c.kind, c.manoeuvre, c.case, c.variant, c.repeat, method, tuple(wheels), reason
                )
            )
    return out


def failed_keys(failures: Iterable[MethodFailure]) -> set[tuple[str, str, str, str]]:
    """(manoeuvre, case, variant, method) of every failure."""
    return {f.key for f in failures}


def failures_table(failures: Sequence[MethodFailure]) -> str:
    """The HTML table of the failures: cell, method, wheels, reason."""
    rows = "".join(
        f'<tr class="failed" data-method="{esc(f.method)}"><td>{esc(f.cell_id)}</td>'
        f"<td>{esc(method_label(f.method))}</td><td>{esc(', '.join(f.wheels))}</td>"
        f"<td><code>{esc(f.reason)}</code></td></tr>"
        for f in failures
    )
    return (
        '<table class="detail" id="method-failures-table"><thead><tr><th>cell</th>'
        "<th>method</th><th>wheels</th><th>reason</th></tr></thead>"
        f"<tbody>{rows}</tbody></table>"
    )


def failure_lines(failures: Sequence[MethodFailure], limit: int = 20) -> list[str]:
    """One console line per failure (at most ``limit``, then how many more)."""
    lines = [f"method FAILED: {f.method} in {f.where}: {f.reason}" for f in failures[:limit]]
    if len(failures) > limit:
        lines.append(f"... and {len(failures) - limit} more method failures (index.html, 'Method failures')")
    return lines
