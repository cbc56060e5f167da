"""The tuner (testbench.campaign.tuner) and the search spaces (testbench.campaign.search_space):
reproducible for a seed, finds a known interior optimum within the budget, flags an optimum
beyond the range at the edge; knob values become the estimators' hyperparameters."""

from __future__ import annotations

import math

import numpy as np
import pytest

from estimators.edwm import EDWMParams
from estimators.pipeline import make_estimator
from testbench.campaign.search_space import KNOBS, Knob, SpaceError, check_space, default_space, hyperparameters
from testbench.campaign.tuner import tune, tuner_seed

SHARED = {k: KNOBS[k] for k in ("memory_time", "pole_bandwidth", "kp_scale")}


def _bowl(knobs, opt, weights=None):
    """A quadratic bowl in unit coordinates with its minimum at ``opt`` (unit coordinates)."""
    names = list(knobs)
    w = weights or [1.0] * len(names)
    return lambda v: sum(w[j] * (knobs[k].unit(v[k]) - opt[j]) ** 2 for j, k in enumerate(names))


def test_a_seed_reproduces_every_trial_bit_for_bit_and_another_seed_differs():
    f = _bowl(SHARED, [0.3, 0.6, 0.2])
    a = tune(SHARED, f, 48, seed=11, expensive=("memory_time",))
    b = tune(SHARED, f, 48, seed=11, expensive=("memory_time",))
    c = tune(SHARED, f, 48, seed=12, expensive=("memory_time",))
    assert [(t.values, t.score) for t in a.trials] == [(t.values, t.score) for t in b.trials]
    assert a.best == b.best
    assert [t.values for t in a.trials] != [t.values for t in c.trials]


def test_the_seed_derives_from_the_cell_seed_and_the_method():
    assert tuner_seed(2025, "pio_model") == tuner_seed(2025, "pio_model")
    assert len({tuner_seed(2025, "pio_model"), tuner_seed(2026, "pio_model"), tuner_seed(2025, "kalman")}) == 3


# tolerance per knob (unit coordinates) in the default budget of 48: 1 knob 0.002, 2 knobs
# 0.04, 3 knobs 0.07 and 0.13 for the identification knob (on a lattice of 1/4, so 1/8 is its
# resolution); measured worst over these 40 optima: 0.001; 0.029; 0.062 and 0.123
@pytest.mark.parametrize(
    "names, tol",
    [
        (("pole_bandwidth",), [0.002]),
        (("pole_bandwidth", "kp_scale"), [0.04, 0.04]),
        (("memory_time", "pole_bandwidth", "kp_scale"), [0.13, 0.07, 0.07]),
    ],
    ids=["1-knob", "2-knobs", "3-knobs"],
)
def test_a_known_interior_optimum_is_found_within_the_budget(names, tol):
    knobs = {k: KNOBS[k] for k in names}
    rng = np.random.default_rng(5)
    for seed in range(40):
        opt = rng.uniform(0.1, 0.9, len(names))
        r = tune(knobs, _bowl(knobs, opt, [1.0, 2.0, 3.0][: len(names)]), 48, seed, expensive=("memory_time",))
        assert len(r.trials) <= 48
        u = np.array(r.trials[r.best].unit)
        assert np.all(np.abs(u - opt) <= tol), (seed, opt, u)
        # an identification knob whose optimum is within 1/8 of an end sits on the lattice's end
        lattice_end = {k: abs(opt[j] - round(opt[j])) < 0.125 for j, k in enumerate(names)}
        assert not any(e for k, e in r.at_edge.items() if not (k == "memory_time" and lattice_end[k]))


def test_a_log_knob_finds_an_optimum_spread_over_decades():
    knobs = {"fx_rate_std": KNOBS["fx_rate_std"]}
    r = tune(knobs, lambda v: (math.log10(v["fx_rate_std"]) - 2.5) ** 2, 48, seed=3)
    assert r.best_values["fx_rate_std"] == pytest.approx(10**2.5, rel=0.02)


@pytest.mark.parametrize("opt, edge", [(-0.3, "low"), (1.4, "high")])
def test_an_optimum_beyond_the_range_is_flagged_at_that_edge(opt, edge):
    knobs = {k: KNOBS[k] for k in ("pole_bandwidth", "kp_scale")}
    r = tune(knobs, _bowl(knobs, [0.5, opt]), 48, seed=1)
    assert r.at_edge == {"pole_bandwidth": False, "kp_scale": edge}
    assert r.best_values["kp_scale"] == (0.0 if edge == "low" else 1.0)


def test_failed_points_are_recorded_and_lose_and_all_failing_has_no_best():
    knobs = {"x": Knob("x", 0.0, 1.0)}

    def f(v):
        if v["x"] > 0.5:
            raise ValueError("unstable")
        return (v["x"] - 0.25) ** 2

    r = tune(knobs, f, 48, seed=0)
    assert any(t.error == "ValueError: unstable" and t.score is None for t in r.trials)
    assert r.best_values["x"] == pytest.approx(0.25, abs=0.01)
    none = tune(knobs, lambda v: float("nan"), 4, seed=0)
    assert none.best is None and len(none.trials) == 4
    assert all(t.error.startswith("FloatingPointError") for t in none.trials)


def test_integer_knobs_are_tried_once_per_value_and_an_empty_space_once():
    knobs = {"n": Knob("n", 1, 4, integer=True)}
    r = tune(knobs, lambda v: abs(v["n"] - 3), 48, seed=0)
    values = [t.values["n"] for t in r.trials]
    assert sorted(values) == sorted(set(values)) and set(values) <= {1, 2, 3, 4}
    assert r.best_values == {"n": 3}
    calls = []
    empty = tune({}, lambda v: calls.append(v) or 1.0, 32, seed=0)
    assert calls == [{}] and empty.best == 0 and empty.at_edge == {}


def test_a_space_is_checked_naming_the_method_and_the_knob():
    assert check_space("pio_model", {"pole_bandwidth": {}})["pole_bandwidth"] == KNOBS["pole_bandwidth"]
    with pytest.raises(SpaceError, match=r"method 'rls', knob 'memory_time': low = 5.0 must be below high = 1.0"):
        check_space("rls", {"memory_time": {"low": 5.0, "high": 1.0}})
    with pytest.raises(SpaceError, match=r"method 'plug', knob 'gain': a log scale needs low > 0"):
        check_space("plug", {"gain": {"low": 0.0, "high": 1.0, "scale": "log"}})
    with pytest.raises(SpaceError, match=r"knob 'gain': unknown key 'lo'; valid keys: .* \(did you mean 'low'\?\)"):
        check_space("plug", {"gain": {"lo": 0.0, "high": 1.0}})
    with pytest.raises(SpaceError, match=r"knob 'gain'.scale: expected one of \['linear', 'log'\], got 'ln'"):
        check_space("plug", {"gain": {"low": 0.0, "high": 1.0, "scale": "ln"}})
    with pytest.raises(SpaceError, match=r"knob 'gain': expected an inline table"):
        check_space("plug", {"gain": [0.0, 1.0]})


def test_a_space_reports_every_problem_at_once():
    space = {"a": {"low": "1", "high": 2.0}, "b": {"low": 2.0, "high": 1.0, "scale": "log"}, "c": {"high": 1.0}}
    with pytest.raises(SpaceError) as exc:
        check_space("plug", space, "f.toml [tuning.space.plug]:")
    problems = str(exc.value).split("; ")
    assert problems == [
        "f.toml [tuning.space.plug]: method 'plug', knob 'a'.low: expected float, got '1' (the lower end of the range)",
        "f.toml [tuning.space.plug]: method 'plug', knob 'b': low = 2.0 must be below high = 1.0",
        "f.toml [tuning.space.plug]: method 'plug', knob 'c': missing 'low' (only the shared knobs "
        f"{sorted(KNOBS)} have a default range)",
    ]
    with pytest.raises(SpaceError, match=r"knob 'n': no integer between low = 0.2 and high = 0.8"):
        check_space("plug", {"n": {"low": 0.2, "high": 0.8, "integer": True}})
    # a shared knob keeps its reason only while its range is the shared one
    same = check_space("rls", {"memory_time": dict(KNOBS["memory_time"].as_dict())})["memory_time"]
    assert same.why == KNOBS["memory_time"].why != ""
    narrowed = check_space("rls", {"memory_time": {"high": KNOBS["memory_time"].high / 2}})["memory_time"]
    assert narrowed.why == "" and narrowed.low == KNOBS["memory_time"].low


def test_knobs_become_the_estimators_hyperparameters():
    p = hyperparameters(
        "cffsir", {"memory_time": 2.0, "pole_bandwidth": 50.0, "kp_scale": 0.5}, {"window": 12000}, Ts=1e-3
    )
    assert p == {
        "window": 12000,
        "beta": pytest.approx(1 - 1e-3 / 2.0),
        "poles": (-50.0, -50.0, -200.0),
        "kp_scale": 0.5,
    }
    assert hyperparameters("pio_model", {"pole_bandwidth": 10.0}, {"pole_ratio": 2.0}, 1e-3) == {
        "poles": (-10.0, -10.0, -20.0)
    }
    # the observer-based methods share the knobs and their ranges
    for m in ("cffsir", "csir", "aff", "rls", "riv", "pio_model"):
        assert default_space(m)["pole_bandwidth"] == default_space("pi_classic")["pole_bandwidth"]
        assert default_space(m)["kp_scale"] == {"low": 0.0, "high": 1.0, "scale": "linear", "integer": False}


def test_pio_model_with_kp_scale_zero_is_pi_classic_sample_for_sample():
    Ts, params = 1e-3, EDWMParams()
    rng = np.random.default_rng(0)
    n = 3000
    U = 40.0 + 10.0 * np.sign(rng.standard_normal(n))
    i = 20.0 + rng.standard_normal(n)
    w = np.cumsum(0.01 + 0.01 * rng.standard_normal(n))
    pio = make_estimator(
        "pio_model",
        Ts,
        params=params,
        **hyperparameters("pio_model", {"pole_bandwidth": 37.0, "kp_scale": 0.0}, {}, Ts),
    )
    pic = make_estimator(
        "pi_classic", Ts, params=params, **hyperparameters("pi_classic", {"pole_bandwidth": 37.0}, {}, Ts)
    )
    a = np.array([pio.update(float(u), float(c), float(s)) for u, c, s in zip(U, i, w)])
    b = np.array([pic.update(float(u), float(c), float(s)) for u, c, s in zip(U, i, w)])
    assert np.array_equal(a, b)
    assert np.ptp(a) > 0  # the estimates move: the comparison is not of two constants


def test_the_module_example_runs():
    import doctest

    import testbench.campaign.tuner as tuner

    result = doctest.testmod(tuner)
    assert result.attempted > 0 and result.failed == 0


def test_the_prefilter_knob_searches_cutoffs_and_none_on_the_lattice_of_an_identification_knob():
    kn = KNOBS["prefilter"]
    # the five values an identification knob takes (lattice 1/4): 5, 10, 20, 40 Hz and none
    assert [kn.value(u) for u in (0.0, 0.25, 0.5, 0.75)] == pytest.approx([5.0, 10.0, 20.0, 40.0])
    assert kn.value(1.0) is None and kn.unit(None) == 1.0
    assert kn.unit(20.0) == pytest.approx(0.5)
    with pytest.raises(ValueError, match="no 'off' value"):
        KNOBS["memory_time"].unit(None)
    # the value None is the keyword prefilter=None (no prefilter), a cutoff a float [Hz]
    assert hyperparameters("rls", {"prefilter": None}, {}, 1e-3) == {"prefilter": None}
    assert hyperparameters("rls", {"prefilter": 10.0}, {}, 1e-3) == {"prefilter": 10.0}
    # equal reach: every identified method searches it, over the same range; "off" kept when a
    # space narrows the range, and recorded
    for m in ("cffsir", "csir", "aff", "rls", "riv"):
        assert default_space(m)["prefilter"] == default_space("rls")["prefilter"]
    narrowed = check_space("csir", {"prefilter": {"low": 10.0}})["prefilter"]
    assert narrowed.off_high and narrowed.value(1.0) is None and narrowed.value(0.0) == pytest.approx(10.0)
    from testbench.campaign.search_space import space_record

    assert space_record({"prefilter": kn})["prefilter"]["off_high"] is True
    assert "off_high" not in space_record({"kp_scale": KNOBS["kp_scale"]})["kp_scale"]
    # the tuner records None, flags it at the high edge, and finds "none" when it is best
    r = tune(
        {"prefilter": kn},
        lambda v: 0.0 if v["prefilter"] is None else 1.0 / v["prefilter"],
        48,
        seed=3,
        expensive=("prefilter",),
    )
    assert r.best_values == {"prefilter": None} and r.at_edge == {"prefilter": "high"}
    assert len(r.trials) == 5  # each lattice value once
    r = tune(
        {"prefilter": kn},
        lambda v: 1.0 if v["prefilter"] is None else abs(v["prefilter"] - 20.0),
        48,
        seed=3,
        expensive=("prefilter",),
    )
    assert r.best_values["prefilter"] == pytest.approx(20.0) and r.at_edge == {"prefilter": False}
