"""Published reference values of the paper, with their citation.

These numbers are **reference values only**: the figures printed in Tables 1-3 of the paper,
reproduced so that a report can show them beside our own results.  They are never outputs of
this software, nothing is tuned to match them, and the paper does not state their units.

Source
------
Wang, Chen, Lu, "Longitudinal Tire Force Estimation Method for 4WIDEV Based on Data-Driven
Modified Recursive Subspace Identification Algorithm", *Algorithms* 18(7):409 (2025),
doi:10.3390/a18070409, Tables 1-3 ("mean error" and "mean square error" of the estimated
longitudinal tire force per working condition and method).
"""

from __future__ import annotations

from dataclasses import dataclass

#: Short citation used in report labels.
CITATION = "Wang et al. 2025, Algorithms 18(7):409"
#: Full citation with DOI.
CITATION_FULL = (
    "Wang, Chen, Lu, \u201cLongitudinal Tire Force Estimation Method for 4WIDEV Based on "
    "Data-Driven Modified Recursive Subspace Identification Algorithm\u201d, Algorithms 18(7):409 "
    "(2025), doi:10.3390/a18070409"
)
DOI_URL = "https://doi.org/10.3390/a18070409"


@dataclass(frozen=True)
class PublishedValue:
    """One published (mean error, mean square error) pair; units not stated by the paper."""

    mean_error: float
    mean_square_error: float


@dataclass(frozen=True)
class PublishedTable:
    """One of the paper's Tables 1-3: its ``number`` in the paper, its caption ``title``
    (abridged) and its ``values``, ``(case, method) -> PublishedValue`` for the cases ``clean,
    noise, interference`` and the methods ``cffsir, csir``."""

    number: int
    title: str
    values: dict[tuple[str, str], PublishedValue]

    def get(self, case: str, method: str) -> PublishedValue | None:
        """Published value for a disturbance case and method id, or None when not published."""
        return self.values.get((case, method))


def _table(number: int, title: str, rows: dict[str, tuple[float, float, float, float]]):
    values = {}
    for case, (cff_me, cff_mse, c_me, c_mse) in rows.items():
        values[(case, "cffsir")] = PublishedValue(cff_me, cff_mse)
        values[(case, "csir")] = PublishedValue(c_me, c_mse)
    return PublishedTable(number, title, values)


#: The paper's Tables 1-3, keyed by manoeuvre family.
PUBLISHED: dict[str, PublishedTable] = {
    "jturn": _table(
        1,
        "J-turn manoeuvre",
        {
            "clean": (0.9337, 0.4377, 1.8566, 0.9604),
            "noise": (0.9886, 0.6987, 2.2607, 1.8662),
            "interference": (0.9218, 0.6331, 2.4039, 1.4306),
        },
    ),
    "sine": _table(
        2,
        "sine-steering manoeuvre",
        {
            "clean": (1.1684, 0.5311, 2.3588, 1.2069),
            "noise": (1.2639, 0.8682, 2.8692, 1.7646),
            "interference": (1.3417, 0.5934, 2.9902, 1.5006),
        },
    ),
    "dynamometer": _table(
        3,
        "chassis dynamometer test",
        {
            "clean": (2.3745, 1.5968, 3.9118, 2.3467),
            "noise": (2.6787, 1.8487, 4.6788, 3.9512),
            "interference": (2.6854, 1.6738, 4.7903, 2.9106),
        },
    ),
}

#: Substrings of a manoeuvre id that identify the paper's manoeuvre family (checked in order).
_FAMILY_MARKERS: tuple[tuple[str, str], ...] = (
    ("jturn", "jturn"),
    ("j_turn", "jturn"),
    ("j-turn", "jturn"),
    ("sine", "sine"),
    ("sinus", "sine"),
    ("dyno", "dynamometer"),
    ("dynamometer", "dynamometer"),
)


def published_table_for(manoeuvre: str, kind: str = "validation") -> PublishedTable | None:
    """The published table matching a manoeuvre id, or None.

    Parameters
    ----------
    manoeuvre : str
        Manoeuvre id of a run, e.g. ``"jturn"``, ``"sine_steering"``, ``"dyno_validation"``.
    kind : str
        ``"identification"`` or ``"validation"``; the paper publishes validation results only, so
        identification runs never match.

    Returns
    -------
    PublishedTable or None
    """
    if kind != "validation":
        return None
    key = manoeuvre.lower()
    for marker, family in _FAMILY_MARKERS:
        if marker in key:
            return PUBLISHED[family]
    return None
