"""JUnit XML and criteria.json for acceptance verdicts, read by CI systems; the JUnit document
builders (:func:`testsuites`, :func:`testsuite`, :func:`testcase`, :func:`junit_text`) that the
baseline comparison's JUnit (:mod:`testbench.compare.junit`) shares.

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

from .criteria import Check

# characters XML 1.0 cannot carry at all
_XML_ILLEGAL = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\ufffe\uffff]")


def xml_clean(text: str) -> str:
    """``text`` with the characters XML 1.0 cannot carry replaced by U+FFFD."""
    return _XML_ILLEGAL.sub("\N{REPLACEMENT CHARACTER}", text)


def testsuites(name: str, tests: int, failures: int, errors: int) -> ET.Element:
    """The root ``<testsuites>`` element with its totals."""
    return ET.Element("testsuites", name=name, tests=str(tests), failures=str(failures), errors=str(errors))


def testsuite(
    root: ET.Element,
    name: str,
    tests: int,
    failures: int,
    errors: int,
    skipped: int,
    properties: dict[str, str] | None = None,
) -> ET.Element:
    """A ``<testsuite>`` under ``root`` with its counts and, when given, its ``<properties>``."""
    suite = ET.SubElement(
        root,
        "testsuite",
        name=xml_clean(name),
        tests=str(tests),
        failures=str(failures),
        errors=str(errors),
        skipped=str(skipped),
    )
    if properties:
        props = ET.SubElement(suite, "properties")
        for key, value in properties.items():
            ET.SubElement(props, "property", name=xml_clean(key), value=xml_clean(str(value)))
    return suite


def testcase(suite: ET.Element, name: str, classname: str) -> ET.Element:
    """A ``<testcase>`` of ``suite`` (``time="0"``: the document carries no timings)."""
    return ET.SubElement(suite, "testcase", name=xml_clean(name), classname=xml_clean(classname), time="0")


def junit_text(root: ET.Element) -> str:
    """The indented XML text of a JUnit document, UTF-8 declared, ending in a newline."""
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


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
    root = testsuites("fxbench MiL acceptance criteria", total, failures, all_errors)
    suite = testsuite(root, f"fxbench.{suite_name}", len(checks), failures, errors, 0, properties)
    for check in checks:
        case = testcase(suite, check.test_name, f"fxbench.criteria.{check.criterion.metric}")
        if check.status == "failed":
            el = ET.SubElement(case, "failure", message=xml_clean(check.message), type="CriterionFailed")
            el.text = xml_clean(_details(check))
        elif check.status == "error":
            el = ET.SubElement(case, "error", message=xml_clean(check.message), type="CriterionNotEvaluable")
            el.text = xml_clean(_details(check))
        else:
            out = ET.SubElement(case, "system-out")
            out.text = xml_clean(check.message)
    if cells_not_done:
        _cells_suite(root, suite_name, cells_not_done)
    return junit_text(root)


def _cells_suite(root: ET.Element, suite_name: str, cells: Sequence[tuple[str, str]]) -> None:
    """One ``<testcase>`` with an ``<error>`` per cell that failed or never ran."""
    suite = testsuite(root, f"fxbench.{suite_name}.cells", len(cells), 0, len(cells), 0)
    for cell_id, reason in cells:
        case = testcase(suite, cell_id, "fxbench.cells")
        el = ET.SubElement(case, "error", message=xml_clean(reason), type="CellNotDone")
        el.text = xml_clean(reason)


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
