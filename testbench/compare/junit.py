"""JUnit XML of a baseline comparison, read by CI systems, and the one-line message of a change.

One ``<testcase>`` per metric, method and cell; the document is built with the report's JUnit
builders (:mod:`testbench.report.junit`), so both documents share one layout. Deterministic: no
wall-clock timestamps.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

from ..report.junit import junit_text, testcase, testsuite, testsuites, xml_clean
from .comparison import BaselineComparison, CellChange


def baseline_junit_xml(
    comparison: BaselineComparison, suite_name: str, properties: dict[str, str] | None = None
) -> str:
    """Render a baseline comparison as a JUnit XML document.

    One ``<testcase>`` per metric, method and cell: a regression is a ``<failure>``
    (``type="Regression"``) whose message holds the change and its interval, a value that is not
    comparable is ``<skipped>`` with the reason, others carry a ``<system-out>``.

    Parameters
    ----------
    comparison : BaselineComparison
    suite_name : str
        Name of the ``<testsuite>`` (the run's name).
    properties : dict, optional
        Extra ``<property>`` entries (baseline, run, mode, tolerance, ...).

    Returns
    -------
    str
        The XML text, UTF-8 declared.
    """
    changes = comparison.changes
    failures = comparison.count("worse")
    skipped = comparison.count("not comparable")
    root = testsuites("fxbench MiL baseline comparison", len(changes), failures, 0)
    suite = testsuite(root, f"fxbench.baseline.{suite_name}", len(changes), failures, 0, skipped, properties)
    for c in changes:
        case = testcase(suite, f"no regression [{c.label}]", f"fxbench.baseline.{c.metric}")
        message = xml_clean(change_message(c))
        if c.verdict == "worse":
            el = ET.SubElement(case, "failure", message=message, type="Regression")
            el.text = message
        elif c.verdict == "not comparable":
            ET.SubElement(case, "skipped", message=message)
        else:
            ET.SubElement(case, "system-out").text = message
    return junit_text(root)


def change_message(c: CellChange) -> str:
    """One line: verdict, cell, values, change and interval, note."""

    def num(x: float) -> str:
        return f"{x:.6g}"

    text = f"{c.verdict}: {c.label}"
    if c.mode:
        text += f": baseline {num(c.baseline)} {c.unit}, run {num(c.run)} {c.unit}"
        if c.change == c.change:
            text += f", change {100 * c.change:+.3g} %"
        if c.ci_low == c.ci_low and c.ci_high == c.ci_high:
            text += f" (95 % interval {100 * c.ci_low:+.3g} % to {100 * c.ci_high:+.3g} %)"
    if c.note:
        text += f" ({c.note})"
    return text
