"""Acceptance criteria: parsing, evaluation against planted metrics, JUnit and criteria.json."""

from __future__ import annotations

import json
import math
import re
import xml.etree.ElementTree as ET

import pandas as pd
import pytest

from testbench.report.criteria import CriteriaError, evaluate_criteria, parse_criteria
from testbench.report.junit import criteria_json, junit_xml
from testbench.rundir import CellStatus

UNITS = {"mae": "N", "mse": "N^2", "nrmse_pct": "%", "eig_err": "-"}


def planted(values: dict[tuple[str, str, str, str, str], float]) -> pd.DataFrame:
    """Metrics table from {(manoeuvre, case, method, wheel, metric): value}."""
    rows = [
        dict(manoeuvre=k[0], case=k[1], method=k[2], wheel=k[3], metric=k[4], value=v, unit=UNITS[k[4]])
        for k, v in values.items()
    ]
    return pd.DataFrame(rows)


METRICS = planted(
    {
        ("jturn", "noise", "cffsir", "mean", "nrmse_pct"): 8.0,
        ("jturn", "noise", "csir", "mean", "nrmse_pct"): 12.0,
        ("jturn", "noise", "cffsir", "mean", "mae"): 2.0,
        ("jturn", "noise", "csir", "mean", "mae"): 3.0,
        ("jturn", "clean", "cffsir", "mean", "mae"): 1.5,
        ("jturn", "clean", "csir", "mean", "mae"): 1.2,  # C-SIR better here
        ("sine_steer", "noise", "cffsir", "mean", "mae"): 2.5,
        ("sine_steer", "noise", "csir", "mean", "mae"): 2.6,
        **{("jturn", "noise", "cffsir", w, "mae"): v for w, v in (("FL", 1.0), ("FR", 2.0), ("RL", 3.0), ("RR", 2.0))},
        ("dyno_ident", "clean", "cffsir", "mean", "eig_err"): 0.01,
    }
)
CELLS = [
    CellStatus("jturn__noise", "jturn", "noise", "validation", "done", None, 1.0),
    CellStatus("jturn__clean", "jturn", "clean", "validation", "done", None, 1.0),
    CellStatus("sine_steer__noise", "sine_steer", "noise", "validation", "done", None, 1.0),
    CellStatus(
        "sine_steer__clean",
        "sine_steer",
        "clean",
        "validation",
        "failed",
        "FMU error: <fmi3DoStep> returned fatal",
        0.3,
    ),
    CellStatus("dyno_ident__clean", "dyno_ident", "clean", "identification", "done", None, 1.0),
]


def evaluate(*tables: dict):
    return evaluate_criteria(parse_criteria(list(tables)), METRICS, CELLS)


# --- parsing ---------------------------------------------------------------------------------


def test_unknown_key_lists_valid_keys():
    with pytest.raises(
        CriteriaError,
        match=r"criteria\[0\]: unknown key 'maxx'; valid keys: \[.*'max'.*\] \(did you mean 'max'\?\)",
    ):
        parse_criteria([{"metric": "mae", "method": "cffsir", "maxx": 1.0}])


def test_unknown_metric_lists_metrics():
    with pytest.raises(
        CriteriaError,
        match=r"criteria\[0\]\.metric: unknown metric 'nrmse'; valid metrics: \['eig_err', 'mae', "
        r"'max_abs', 'mse', 'nrmse_pct', 'rmse', 'track_delay', 'track_spread'\] \(did you mean .*'nrmse_pct'",
    ):
        parse_criteria([{"metric": "nrmse", "method": "cffsir", "max": 1.0}])


def test_all_problems_reported_together():
    with pytest.raises(CriteriaError) as info:
        parse_criteria(
            [
                {"metric": "mae", "max": "ten"},
                {"metric": "mae", "method": "cffsir"},
                {"metric": "mae", "method": "cffsir", "wheel": "XX", "max": 1},
                {"metric": "mae", "method": "cffsir", "max": 1, "factor": 2.0},
                {"metric": "mae", "method": "cffsir", "max": 1, "min": 2},
                {"metric": "mae", "method": "csir", "better_than": "csir"},
            ],
            source="my.toml",
        )
    text = str(info.value)
    assert "my.toml: criteria[0]: missing required key 'method' (a method id such as 'cffsir')" in text
    assert "my.toml: criteria[0].max: expected float, got 'ten' (upper bound in the metric's unit)" in text
    assert "my.toml: criteria[1]: give at least one of 'max', 'min', 'better_than'" in text
    assert (
        "my.toml: criteria[2].wheel: expected one of ['FL', 'FR', 'RL', 'RR', 'mean', '*']" in text and "['XX']" in text
    )
    assert "my.toml: criteria[3]: 'factor' is only meaningful with 'better_than'" in text
    assert "my.toml: criteria[4]: 'min' (2) is larger than 'max' (1); no value can pass" in text
    assert "my.toml: criteria[5]: 'better_than' = 'csir' is also the method judged" in text


def test_criteria_must_be_array_of_tables():
    with pytest.raises(CriteriaError, match=r"'criteria' must be an array of tables"):
        parse_criteria({"metric": "mae"})


def test_defaults_and_generated_name():
    (c,) = parse_criteria([{"metric": "mae", "method": "cffsir", "better_than": "csir"}])
    assert (c.manoeuvre, c.case, c.wheel, c.factor) == (("*",), ("*",), ("mean",), 1.0)
    assert c.name == "cffsir mae better than csir"
    assert parse_criteria(None) == []


# --- evaluation ------------------------------------------------------------------------------


def test_max_bound_is_inclusive_and_reports_value():
    ok, bad = evaluate(
        {"metric": "nrmse_pct", "method": "cffsir", "manoeuvre": "jturn", "case": "noise", "max": 8.0},
        {"metric": "nrmse_pct", "method": "csir", "manoeuvre": "jturn", "case": "noise", "max": 10.0},
    )
    assert ok.status == "passed" and ok.value == 8.0
    assert bad.status == "failed" and bad.value == 12.0
    assert bad.message == ("nrmse_pct of csir on jturn/noise (wheel mean) = 12 %: > max 10 %")


def test_min_bound():
    (c,) = evaluate({"metric": "mae", "method": "cffsir", "manoeuvre": "jturn", "case": "noise", "min": 2.5})
    assert c.status == "failed" and "< min 2.5 N" in c.message


def test_better_than_is_strict_and_per_cell():
    checks = evaluate({"metric": "mae", "method": "cffsir", "manoeuvre": "jturn", "case": "*", "better_than": "csir"})
    verdict = {c.case: c.status for c in checks}
    assert verdict == {"clean": "failed", "noise": "passed"}
    clean = next(c for c in checks if c.case == "clean")
    assert clean.other_value == 1.2
    assert "not better than csir 1.2 N" in clean.message


def test_better_than_with_factor():
    # 2.0 < 0.7 * 3.0 = 2.1 passes; 2.0 < 0.6 * 3.0 = 1.8 fails
    (a,) = evaluate(
        {
            "metric": "mae",
            "method": "cffsir",
            "manoeuvre": "jturn",
            "case": "noise",
            "better_than": "csir",
            "factor": 0.7,
        }
    )
    (b,) = evaluate(
        {
            "metric": "mae",
            "method": "cffsir",
            "manoeuvre": "jturn",
            "case": "noise",
            "better_than": "csir",
            "factor": 0.6,
        }
    )
    assert (a.status, b.status) == ("passed", "failed")


def test_wildcards_expand_to_every_cell_including_failed_ones():
    checks = evaluate({"metric": "mae", "method": "cffsir", "better_than": "csir"})
    got = {(c.manoeuvre, c.case): c.status for c in checks}
    assert got == {
        ("jturn", "clean"): "failed",
        ("jturn", "noise"): "passed",
        ("sine_steer", "noise"): "passed",
        ("sine_steer", "clean"): "error",
    }
    failed_cell = next(c for c in checks if c.case == "clean" and c.manoeuvre == "sine_steer")
    assert "cell sine_steer__clean failed: FMU error: <fmi3DoStep> returned fatal" in failed_cell.message


def test_wheel_star_gives_one_check_per_wheel():
    checks = evaluate(
        {"metric": "mae", "method": "cffsir", "manoeuvre": "jturn", "case": "noise", "wheel": "*", "max": 2.0}
    )
    assert [(c.wheel, c.status) for c in checks] == [
        ("FL", "passed"),
        ("FR", "passed"),
        ("RL", "failed"),
        ("RR", "passed"),
    ]


@pytest.mark.parametrize(
    "table, expected",
    [
        (
            {"metric": "mae", "method": "cffsri", "manoeuvre": "jturn", "case": "noise", "max": 1},
            r"unknown method 'cffsri'; methods in this run: \['cffsir', 'csir'\]",
        ),
        (
            {"metric": "mae", "method": "cffsir", "manoeuvre": "jtrun", "case": "noise", "max": 1},
            r"unknown manoeuvre 'jtrun'; manoeuvres in this run: \['dyno_ident', 'jturn', "
            r"'sine_steer'\]",
        ),
        (
            {"metric": "mae", "method": "cffsir", "manoeuvre": "jturn", "case": "nosie", "max": 1},
            r"unknown case 'nosie'; cases in this run: \['clean', 'noise'\]",
        ),
        (
            {"metric": "mae", "method": "cffsir", "manoeuvre": "jturn", "case": "noise", "better_than": "kalman"},
            r"unknown method 'kalman' in 'better_than'",
        ),
        (
            {"metric": "mae", "method": "cffsir", "manoeuvre": "jtrun", "case": "*", "max": 1},
            r"the selection matches no case",
        ),
    ],
    ids=["method", "manoeuvre", "case", "better_than", "manoeuvre-with-star"],
)
def test_unknown_names_fail_with_the_valid_ones(table, expected):
    checks = evaluate(table)
    assert len(checks) == 1
    assert checks[0].status == "error"
    assert checks[0].value is None
    assert re.search(expected, checks[0].message), checks[0].message


def test_nan_value_fails():
    metrics = planted({("jturn", "noise", "cffsir", "mean", "mae"): math.nan})
    (c,) = evaluate_criteria(parse_criteria([{"metric": "mae", "method": "cffsir", "max": 100.0}]), metrics, [])
    assert c.status == "failed" and "value is nan" in c.message


def test_eig_err_selects_identification_cells():
    checks = evaluate({"metric": "eig_err", "method": "cffsir", "max": 0.02})
    assert [(c.manoeuvre, c.case, c.status) for c in checks] == [("dyno_ident", "clean", "passed")]


# --- JUnit and criteria.json -----------------------------------------------------------------


def test_junit_one_testcase_per_check_with_measured_value():
    checks = evaluate({"name": "CFF beats C <&>", "metric": "mae", "method": "cffsir", "better_than": "csir"})
    root = ET.fromstring(junit_xml(checks, "run-1", {"git_commit": "abc"}))
    assert root.tag == "testsuites"
    assert (root.get("tests"), root.get("failures"), root.get("errors")) == ("4", "1", "1")
    suite = root.find("testsuite")
    assert suite.get("name") == "fxbench.run-1"
    assert suite.find("properties/property").attrib == {"name": "git_commit", "value": "abc"}
    cases = suite.findall("testcase")
    assert len(cases) == 4
    by_name = {c.get("name"): c for c in cases}
    failed = by_name["CFF beats C <&> [cffsir jturn/clean/mean]"]
    fail = failed.find("failure")
    assert fail is not None and "= 1.5 N" in fail.get("message")
    assert "not better than csir 1.2 N" in fail.get("message")
    passed = by_name["CFF beats C <&> [cffsir jturn/noise/mean]"]
    assert passed.find("failure") is None and passed.find("error") is None
    err = by_name["CFF beats C <&> [cffsir sine_steer/clean/mean]"].find("error")
    assert err is not None and "returned fatal" in err.get("message")


def test_junit_strips_characters_xml_cannot_hold():
    metrics = planted({("jturn", "noise", "cffsir", "mean", "mae"): 5.0})
    checks = evaluate_criteria(
        parse_criteria([{"name": "bad\x01name", "metric": "mae", "method": "cffsir", "max": 1.0}]), metrics, []
    )
    root = ET.fromstring(junit_xml(checks, "r"))
    assert root.find("testsuite/testcase").get("name").startswith("bad\ufffdname")


def test_criteria_json_counts_and_values():
    checks = evaluate({"metric": "mae", "method": "cffsir", "better_than": "csir"})
    doc = json.loads(criteria_json(checks))
    assert (doc["passed"], doc["failed"], doc["errors"]) == (2, 1, 1)
    assert doc["criteria"] == [
        {
            "name": "cffsir mae better than csir",
            "metric": "mae",
            "method": "cffsir",
            "manoeuvre": "*",
            "case": "*",
            "wheel": "mean",
            "variant": "*",
            "better_than": "csir",
            "factor": 1.0,
            "statistic": "mean",
        }
    ]
    noise = next(c for c in doc["checks"] if c["manoeuvre"] == "jturn" and c["case"] == "noise")
    assert (noise["value"], noise["other_value"], noise["unit"]) == (2.0, 3.0, "N")
