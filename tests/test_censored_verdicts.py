"""Paired verdicts on right-censored track_delay (testbench/report/censored.py), their place in
paired.csv (testbench/report/statistics.py) and the tracking block's claim text computed from
them (testbench/report/tracking.py)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from testbench.report.censored import NEITHER_SETTLES, censored_pair
from testbench.report.intervals import BETTER, NO_VERDICT, NOT_DISTINGUISHABLE, WORSE, paired_ratio_interval
from testbench.report.statistics import compare_methods, run_statistics
from testbench.report.tracking import _claim
from testbench.sim.tracking_metrics import CENSORED

STRETCH = 2.0  # s: the post-step stretch, the value of a censored delay
F, T = False, True


def test_no_censoring_is_the_usual_paired_interval():
    a, b = np.array([0.5, 0.6, 0.55, 0.52, 0.58]), np.array([1.0, 1.1, 0.9, 1.05, 1.2])
    iv, verdict = censored_pair(a, b, np.zeros(5, bool), np.zeros(5, bool))
    ref = paired_ratio_interval(a, b)
    assert (iv.ratio, iv.low, iv.high) == (ref.ratio, ref.low, ref.high)
    assert verdict == BETTER


def test_both_censored_in_every_repeat_neither_settles():
    s = np.full(4, STRETCH)
    iv, verdict = censored_pair(s, s, np.ones(4, bool), np.ones(4, bool), what=("cffsir", "csir"))
    assert verdict == NEITHER_SETTLES
    assert math.isnan(iv.ratio) and not iv.has_interval
    assert "4 of 4 repeats of the cffsir" in iv.note


@pytest.mark.parametrize("method_settles", [True, False])
def test_one_side_settles_in_every_repeat_the_other_in_none(method_settles):
    """The settled delay is at most the stretch, the censored one longer: the settled method is
    faster in each repeat, whatever the spread of its delays."""
    settled = np.array([0.3, 1.9, 0.8, 1.5, 0.2])  # a wide spread: a t interval would contain 1
    cens = np.full(5, STRETCH)
    if method_settles:
        iv, verdict = censored_pair(settled, cens, np.zeros(5, bool), np.ones(5, bool))
        assert verdict == BETTER
    else:
        iv, verdict = censored_pair(cens, settled, np.ones(5, bool), np.zeros(5, bool))
        assert verdict == WORSE
    assert "settles in every repeat" in iv.note


def test_reference_censored_in_some_repeats_bounds_the_ratio_from_above():
    """True delays known; the reference's longest two censored at a stretch below them. Every
    bounded log ratio is at least the true one, so the bounded ratio is too; 'better' from the
    bounded interval is also the verdict of the uncensored data, and a method slower than the
    reference's lower bounds is never called 'worse'."""
    a = np.array([0.40, 0.45, 0.42, 0.50, 0.44])
    b_true = np.array([1.0, 1.2, 0.9, 3.0, 4.0])
    cb = b_true > STRETCH
    b = np.minimum(b_true, STRETCH)
    iv, verdict = censored_pair(a, b, np.zeros(5, bool), cb)
    true_iv = paired_ratio_interval(a, b_true)
    assert np.all(np.log(a / b) >= np.log(a / b_true)) and iv.ratio >= true_iv.ratio
    assert verdict == BETTER and true_iv.high < 1.0
    slow = np.array([2.8, 2.9, 2.7, 3.0, 2.9])
    _, v2 = censored_pair(slow, np.array([1.0, 1.1, 1.0, STRETCH, STRETCH]), np.zeros(5, bool), cb)
    assert v2 == NOT_DISTINGUISHABLE


def test_censoring_the_reference_never_raises_false_better_verdicts():
    """Monte Carlo over campaigns of 5 repeats whose two methods have the same delay
    distribution (true ratio 1), the reference's delays censored at a stretch: 'better' is
    called in at most the 2.5 % a one-sided 95 % interval allows (plus sampling slack)."""
    rng = np.random.default_rng(11)
    better = 0
    trials = 2000
    for _ in range(trials):
        a, b = np.exp(rng.normal(0.0, 0.5, 5)), np.exp(rng.normal(0.0, 0.5, 5))
        a = np.minimum(a, 1.5)  # the method's repeats: settled ones only (a < stretch)
        cb = b > 1.5
        _, v = censored_pair(a, np.minimum(b, 1.5), np.zeros(5, bool), cb)
        better += v == BETTER
    assert better / trials < 0.025 + 3 * math.sqrt(0.025 * 0.975 / trials)


def test_method_censored_in_some_repeats_can_only_be_worse():
    b = np.array([0.40, 0.45, 0.42, 0.50, 0.44])
    ca = np.array([F, F, F, T, T])
    a = np.array([1.0, 1.2, 0.9, STRETCH, STRETCH])
    iv, verdict = censored_pair(a, b, ca, np.zeros(5, bool))
    assert verdict == WORSE and "at least the one shown" in iv.note
    _, v2 = censored_pair(np.array([0.1, 0.1, 0.2, STRETCH, STRETCH]), b, ca, np.zeros(5, bool))
    assert v2 == NOT_DISTINGUISHABLE  # faster where it settles, censored elsewhere


def test_censored_on_both_sides_is_not_distinguishable_and_one_repeat_no_verdict():
    ca, cb = np.array([T, F, F, T]), np.array([F, T, F, T])
    iv, verdict = censored_pair(np.array([STRETCH, 0.1, 0.2, STRETCH]), np.array([0.5, STRETCH, 1.0, STRETCH]), ca, cb)
    assert verdict == NOT_DISTINGUISHABLE and "both ways" in iv.note
    _, v1 = censored_pair(np.array([0.5]), np.array([STRETCH]), np.array([F]), np.array([T]))
    assert v1 == NO_VERDICT


def _tracking_metrics(delays: dict[str, list[float]], flags: dict[str, list[bool]], man="track_x") -> pd.DataFrame:
    rows = []
    for meth, vals in delays.items():
        for r, (v, c) in enumerate(zip(vals, flags[meth])):
            base = dict(manoeuvre=man, case="clean", variant="nominal", repeat=r, method=meth, wheel="mean")
            rows.append(dict(base, metric="track_delay", value=v, unit="s"))
            rows.append(dict(base, metric=CENSORED, value=float(c), unit="-"))
            rows.append(dict(base, metric="eig_err", value=0.01 * (1.0 + 0.1 * r), unit="-"))
    return pd.DataFrame(rows)


def test_paired_csv_applies_the_censoring_rule_and_has_no_ratio_of_the_flag():
    m = _tracking_metrics(
        {"cffsir": [STRETCH] * 3, "csir": [STRETCH] * 3, "rls": [0.3, 0.5, 0.4]},
        {"cffsir": [T] * 3, "csir": [T] * 3, "rls": [F] * 3},
    )
    p = compare_methods(m, [("cffsir", "csir"), ("csir", "rls")]).set_index(["method", "reference", "metric"])
    assert p.loc[("cffsir", "csir", "track_delay"), "verdict"] == NEITHER_SETTLES
    assert p.loc[("csir", "rls", "track_delay"), "verdict"] == WORSE  # rls settles, csir never
    assert CENSORED not in set(p.index.get_level_values("metric"))
    # without the flag rows (a metrics.csv from before them) the old rule: the usual interval
    old = compare_methods(m[m["metric"] != CENSORED], [("cffsir", "csir")]).set_index("metric")
    assert old.loc["track_delay", "verdict"] == NOT_DISTINGUISHABLE  # the same value: ratio 1


def _claim_text(delays, flags) -> str:
    stats = run_statistics(_tracking_metrics(delays, flags))
    return _claim(stats, ["track_x"], "nominal")


def test_the_claim_text_follows_the_verdicts():
    """A changed verdict in paired.csv changes the claim's text and its listed reasons."""
    three = [F, F, F]
    neither = _claim_text({"cffsir": [STRETCH] * 3, "csir": [STRETCH] * 3}, {"cffsir": [T] * 3, "csir": [T] * 3})
    assert "track_delay</b> (CFF-SIR against C-SIR, 1 cells): neither settles in 1" in neither
    assert "neither settles within 10 % of the step" in neither
    assert "The claim is not shown on these runs" in neither
    faster = _claim_text({"cffsir": [0.3, 0.35, 0.32], "csir": [STRETCH] * 3}, {"cffsir": three, "csir": [T] * 3})
    assert "track_delay</b> (CFF-SIR against C-SIR, 1 cells): better in 1" in faster
    assert faster != neither
    slower = _claim_text({"cffsir": [STRETCH] * 3, "csir": [0.3, 0.35, 0.32]}, {"cffsir": [T] * 3, "csir": three})
    assert "CFF-SIR is worse" in slower and "The claim does not hold on these runs" in slower
    mixed = _claim_text(
        {"cffsir": [0.3, STRETCH, 0.32], "csir": [STRETCH, 0.3, 0.5]}, {"cffsir": [F, T, F], "csir": [T, F, F]}
    )
    assert "not distinguishable with censored delays" in mixed and "both ways" in mixed


def test_the_tracking_table_marks_censored_means_and_neither_settles():
    from testbench.report.tracking import _table

    m = _tracking_metrics(
        {"cffsir": [STRETCH] * 3, "csir": [STRETCH, 0.4, STRETCH]}, {"cffsir": [T] * 3, "csir": [T, F, T]}
    )
    html = _table(run_statistics(m), "track_x", "nominal")
    assert "(not settled in 3 of 3: at least)" in html  # cffsir
    assert "(not settled in 2 of 3: at least)" in html  # csir
    both = _tracking_metrics({"cffsir": [STRETCH] * 3, "csir": [STRETCH] * 3}, {"cffsir": [T] * 3, "csir": [T] * 3})
    html = _table(run_statistics(both), "track_x", "nominal")
    assert '<span class="verdict-word">neither settles</span>' in html and "NaN" not in html


def test_a_censored_delay_fails_max_and_better_than_criteria():
    """A delay that did not settle in one repeat is a lower bound: a generous max fails on it,
    a method that settles in every repeat passes."""
    from testbench.report.criteria import evaluate_criteria, parse_criteria

    m = _tracking_metrics(
        {"csir": [0.4, STRETCH, 0.5], "rls": [0.3, 0.35, 0.32]}, {"csir": [F, T, F], "rls": [F, F, F]}
    )
    crit = parse_criteria(
        [
            {"metric": "track_delay", "method": ["csir", "rls"], "manoeuvre": "track_x", "case": "clean", "max": 100.0},
            {
                "metric": "track_delay",
                "method": "csir",
                "manoeuvre": "track_x",
                "case": "clean",
                "better_than": "rls",
                "factor": 100.0,
            },
        ]
    )
    got = {
        (c.criterion.metric, c.method, c.criterion.max is None): (c.status, c.message)
        for c in evaluate_criteria(crit, m)
    }
    status = {k: v[0] for k, v in got.items()}
    assert status == {
        ("track_delay", "csir", False): "failed",
        ("track_delay", "rls", False): "passed",
        ("track_delay", "csir", True): "failed",
    }
    assert "not settled by the end of the run in 1 of 3 repeats" in got[("track_delay", "csir", False)][1]


def test_baseline_comparison_reads_a_censored_delay_as_the_old_nan():
    """fxbench compare: a run with censored delays gives the same values as a run from before
    the flag, which recorded NaN for a delay that did not settle (so an old baseline and a new
    run of the same data are unchanged, not 'better')."""
    from testbench.compare.comparison import _values

    new = _tracking_metrics({"csir": [0.4, STRETCH, 0.5]}, {"csir": [F, T, F]})
    old = new[new["metric"] != CENSORED].copy()
    old.loc[(old["metric"] == "track_delay") & (old["repeat"] == 1), "value"] = math.nan
    vn, vo = _values(new, None), _values(old, None)
    assert set(vn) == set(vo)  # no flag rows compared
    key = ("track_x", "clean", "nominal", "csir", "track_delay")
    np.testing.assert_array_equal(vn[key].to_numpy(), vo[key].to_numpy())
    assert math.isnan(vn[key].loc[1]) and vn[key].loc[0] == 0.4
