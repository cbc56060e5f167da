"""The report's tuning display (testbench.report.tuning) and the reference per cell of
statistics.csv (testbench.report.statistics.with_reference)."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from testbench.report.leaderboard import picked
from testbench.report.statistics import run_statistics, summarise
from testbench.report.tuning import (
    case_picks,
    edge_hits,
    identified_methods,
    parse_case_key,
    pick_lines,
    picks,
    tuning_records,
    tuning_section,
)

SPACE = {
    "pole_bandwidth": {"low": 2.0, "high": 2000.0, "scale": "log", "integer": False, "why": "a reason"},
    "kp_scale": {"low": 0.0, "high": 1.0, "scale": "linear", "integer": False, "why": "definition"},
}


def _rec(score, edge=False):
    return {
        "chosen": {"poles": [-10.0, -10.0, -40.0]},
        "score": score,
        "space": SPACE,
        "chosen_knobs": {"pole_bandwidth": 10.0, "kp_scale": 0.0 if edge else 0.3},
        "at_edge": {"pole_bandwidth": False, "kp_scale": "low" if edge else False},
        "evaluations": 48,
    }


def _meta():
    # two repeats of the noise case: csir wins repeat 0, cffsir repeat 1; cffsir's mean is lower
    return {
        "identified_methods": ["cffsir", "csir"],  # as the campaign records them
        "tuning": {
            "budget": 48,
            "chosen": {
                "noise__nominal__r0": {"cffsir": _rec(10.0), "csir": _rec(9.0), "pio_model": _rec(1.0, edge=True)},
                "noise__nominal__r1": {"cffsir": _rec(8.0), "csir": _rec(12.0), "pio_model": _rec(1.0)},
                "clean__deviated__r0": {"cffsir": _rec(None), "csir": _rec(3.0), "pio_model": _rec(1.0)},
                "clean__deviated__r1": {"cffsir": _rec(2.0), "csir": _rec(4.0), "pio_model": _rec(1.0)},
            },
        },
    }


@pytest.mark.parametrize(
    "key, expected",
    [
        ("clean", ("clean", "nominal", 0)),
        ("noise__deviated", ("noise", "deviated", 0)),
        ("clean__r3", ("clean", "nominal", 3)),
        ("interference__deviated__r12", ("interference", "deviated", 12)),
    ],
)
def test_case_keys_are_read_as_case_variant_repeat(key, expected):
    assert parse_case_key(key) == expected


def test_the_pick_is_the_best_mean_held_out_score_of_the_identified_methods():
    p = picks(_meta())
    # pio_model's better score does not count: it is not identified
    assert p[("noise", "nominal")] == {"method": "cffsir", "scores": {"cffsir": 9.0, "csir": 10.5}, "repeats": 2}
    # a method that failed in one repeat does not compete
    assert p[("clean", "deviated")]["method"] == "csir"
    assert "cffsir" not in p[("clean", "deviated")]["scores"]
    lines = pick_lines(_meta())
    assert lines[0].startswith("the pick") and "cffsir  (cffsir 9, csir 10.5)" in lines[1]


def test_a_run_from_before_the_record_of_identified_methods_picks_among_those_with_a_quality():
    meta = _meta()
    del meta["identified_methods"]
    assert picks(meta) == {}  # no record, no quality: no candidate
    for per_method in meta["tuning"]["chosen"].values():
        for m in ("cffsir", "csir"):  # identified methods record their model's quality
            per_method[m]["quality"] = {"eigenvalue_distance": 0.01}
    assert identified_methods(meta) == ["cffsir", "csir"]
    assert picks(meta) == picks(_meta())


def test_the_pick_as_the_leaderboard_marks_it_per_case_and_variant():
    chosen = case_picks(_meta())
    assert chosen == {"noise": {"nominal": "cffsir"}, "clean": {"deviated": "csir"}}
    assert picked(chosen, "clean", "csir", "deviated") and not picked(chosen, "clean", "csir", "nominal")
    assert picked(chosen, "clean", "csir") and not picked(chosen, "clean", "cffsir")
    assert picked({"noise": "rls"}, "noise", "rls") and not picked({"noise": "rls"}, "clean", "rls")


def test_edge_hits_name_the_knob_the_end_and_why():
    hits = edge_hits(_meta())
    assert [(h["key"], h["method"], h["knob"], h["edge"], h["value"], h["why"]) for h in hits] == [
        ("noise__nominal__r0", "pio_model", "kp_scale", "low", 0.0, "definition")
    ]
    assert len(tuning_records(_meta())) == 12


def _mae_row(manoeuvre: str, case: str, repeat: int, method: str, value: float) -> dict:
    """One row of a tidy metrics table: the mean absolute error [N] over the wheels (nominal)."""
    return dict(
        manoeuvre=manoeuvre,
        case=case,
        variant="nominal",
        repeat=repeat,
        method=method,
        wheel="mean",
        metric="mae",
        value=value,
        unit="N",
    )


def test_the_section_shows_spaces_scores_and_edges_and_labels_the_oracle():
    m = pd.DataFrame(
        [
            _mae_row("jturn", "noise", r, meth, v)
            for r in (0, 1)
            for meth, v in (("cffsir", 20.0 + r), ("csir", 10.0 + r), ("pio_model", 5.0 + r))
        ]
    )
    html = tuning_section(_meta(), run_statistics(m))
    for ident in (
        'id="tuning"',
        'id="tuning-picks"',
        'id="tuning-scores"',
        'id="tuning-spaces"',
        'id="tuning-edges"',
        "best in the cell (oracle)",
    ):
        assert ident in html
    assert "1 of 24 chosen knob values" in html
    assert "a reason" in html and "definition" in html
    assert tuning_section({}, run_statistics(m)) == ""


def test_statistics_name_the_best_method_of_every_cell_and_each_ratio_to_it():
    rows = []
    for r in range(3):
        for meth, v in (("a", 2.0), ("b", 3.0), ("c", float("nan"))):
            rows.append(_mae_row("m", "clean", r, meth, v + r))
        rows.append(_mae_row("m", "noise", r, "a", 1.0))
    s = summarise(pd.DataFrame(rows)).set_index(["case", "method"])
    assert s.loc[("clean", "a"), "best_method"] == s.loc[("clean", "b"), "best_method"] == "a"
    assert s.loc[("clean", "b"), "ratio_to_best"] == pytest.approx(4.0 / 3.0)  # means 3 and 4
    assert s.loc[("clean", "a"), "ratio_to_best"] == 1.0
    assert math.isnan(s.loc[("clean", "c"), "ratio_to_best"])
    assert s.loc[("noise", "a"), "best_method"] == "a"
