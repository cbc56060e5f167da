"""JUnit XML and criteria.json for acceptance verdicts and baseline comparisons, read by CI
systems.

One ``<testcase>`` per check (criterion x selected combination); a violated bound is a
``<failure>`` whose message holds the measured value, a check with nothing to judge (unknown
name, failed cell) is an ``<error>``.  The output is deterministic: no wall-clock timestamps.
"""

from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from typing import Any

from .baseline import BaselineComparison, CellChange
from .criteria import Check

# characters XML 1.0 cannot carry at all
_XML_ILLEGAL = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\ufffe\uffff]")


def _clean(text: str) -> str:
    return _XML_ILLEGAL.sub("\N{REPLACEMENT CHARACTER}", text)


def junit_xml(
    checks: Sequence[Check],
    suite_name: str,
    properties: dict[str, str] | None = None,
    cells_not_done: Sequence[tuple[str, str]] = (),
) -> str:
    """Render checks as a JUnit XML document.

    Parameters
    ----------
    checks : sequence of Check
    suite_name : str
        Name of the ``<testsuite>`` (the run's name).
    properties : dict, optional
        Extra ``<property>`` entries (run directory, git commit, ...).
    cells_not_done : sequence of (cell id, reason)
        Cells of the run that failed or never ran, and methods that failed in a cell (not
        declared optional; named ``<cell id> <method>``): one ``<error>`` each in a second
        suite, ``fxbench.<run>.cells``, so that a CI job sees an incomplete run whatever the
        criteria select.

    Returns
    -------
    str
        The XML text, UTF-8 declared.
    """
    failures = sum(c.status == "failed" for c in checks)
    errors = sum(c.status == "error" for c in checks)
    total, all_errors = len(checks) + len(cells_not_done), errors + len(cells_not_done)
    root = ET.Element(
        "testsuites",
        name="fxbench MiL acceptance criteria",
        tests=str(total),
        failures=str(failures),
        errors=str(all_errors),
    )
    suite = ET.SubElement(
        root,
        "testsuite",
        name=_clean(f"fxbench.{suite_name}"),
        tests=str(len(checks)),
        failures=str(failures),
        errors=str(errors),
        skipped="0",
    )
    if properties:
        props = ET.SubElement(suite, "properties")
        for key, value in properties.items():
            ET.SubElement(props, "property", name=_clean(key), value=_clean(str(value)))
    for check in checks:
        case = ET.SubElement(
            suite,
            "testcase",
            name=_clean(check.test_name),
            classname=_clean(f"fxbench.criteria.{check.criterion.metric}"),
            time="0",
        )
        if check.status == "failed":
            el = ET.SubElement(case, "failure", message=_clean(check.message), type="CriterionFailed")
            el.text = _clean(_details(check))
        elif check.status == "error":
            el = ET.SubElement(case, "error", message=_clean(check.message), type="CriterionNotEvaluable")
            el.text = _clean(_details(check))
        else:
            out = ET.SubElement(case, "system-out")
            out.text = _clean(check.message)
    if cells_not_done:
        _cells_suite(root, suite_name, cells_not_done)
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def _cells_suite(root: ET.Element, suite_name: str, cells: Sequence[tuple[str, str]]) -> None:
    """One ``<testcase>`` with an ``<error>`` per cell that failed or never ran."""
    suite = ET.SubElement(
        root,
        "testsuite",
        name=_clean(f"fxbench.{suite_name}.cells"),
        tests=str(len(cells)),
        failures="0",
        errors=str(len(cells)),
        skipped="0",
    )
    for cell_id, reason in cells:
        case = ET.SubElement(suite, "testcase", name=_clean(cell_id), classname="fxbench.cells", time="0")
        el = ET.SubElement(case, "error", message=_clean(reason), type="CellNotDone")
        el.text = _clean(reason)


def _details(check: Check) -> str:
    spec = json.dumps(check.criterion.spec(), sort_keys=True)
    return f"{check.message}\ncriterion: {spec}"


def criteria_json(checks: Sequence[Check]) -> str:
    """Render checks as the ``criteria.json`` document.

    Returns
    -------
    str
        JSON with ``passed``, ``failed``, ``errors`` counts, the criteria specs and every check.
    """
    specs: dict[int, dict[str, Any]] = {}
    for c in checks:
        specs.setdefault(c.criterion.index, c.criterion.spec())
    doc = {
        "passed": sum(c.status == "passed" for c in checks),
        "failed": sum(c.status == "failed" for c in checks),
        "errors": sum(c.status == "error" for c in checks),
        "criteria": [specs[i] for i in sorted(specs)],
        "checks": [c.to_json() for c in checks],
    }
    return json.dumps(doc, indent=2, sort_keys=False) + "\n"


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
    root = ET.Element(
        "testsuites",
        name="fxbench MiL baseline comparison",
        tests=str(len(changes)),
        failures=str(failures),
        errors="0",
    )
    suite = ET.SubElement(
        root,
        "testsuite",
        name=_clean(f"fxbench.baseline.{suite_name}"),
        tests=str(len(changes)),
        failures=str(failures),
        errors="0",
        skipped=str(skipped),
    )
    if properties:
        props = ET.SubElement(suite, "properties")
        for key, value in properties.items():
            ET.SubElement(props, "property", name=_clean(key), value=_clean(str(value)))
    for c in changes:
        case = ET.SubElement(
            suite,
            "testcase",
            name=_clean(f"no regression [{c.label}]"),
            classname=_clean(f"fxbench.baseline.{c.metric}"),
            time="0",
        )
        message = _clean(change_message(c))
        if c.verdict == "worse":
            el = ET.SubElement(case, "failure", message=message, type="Regression")
            el.text = message
        elif c.verdict == "not comparable":
            ET.SubElement(case, "skipped", message=message)
        else:
            ET.SubElement(case, "system-out").text = message
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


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
