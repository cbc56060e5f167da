"""The campaign's view of the methods: ids and identifier keywords from estimators.pipeline."""

from __future__ import annotations

import numpy as np
import pytest

from estimators.pipeline import identify, make_estimator
from estimators.recursive import _OPTION_DEFAULTS
from estimators.registry import IDENTIFIER_KEYWORDS, METHODS, REGRESSION_OPTIONS, SUBSPACE_DEFAULTS
from testbench.campaign.methods import split_hyper


def _data(n: int = 400, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {k: rng.standard_normal(n) for k in ("U", "Fx", "i", "w")}


def _default(key: str):
    if key in ("scales",):
        return None
    if key == "fx_alignment":
        return "zoh"
    if key in ("prefilter", "noise_std", "electrical_row"):
        return None
    if key == "feedthrough":
        return False  # the pipeline's default (the EDWM has no feedthrough)
    if key in SUBSPACE_DEFAULTS["csir"]:
        return SUBSPACE_DEFAULTS["csir"][key]
    if key in REGRESSION_OPTIONS:
        return REGRESSION_OPTIONS[key]
    return _OPTION_DEFAULTS[key]


#: A value of the wrong kind for each identifier keyword ("bogus" where none is listed).
_INVALID = {"scales": (1.0, -1.0, 1.0, 1.0)}
#: Keywords that still take a value of any kind (a gap in their checks): strict xfail, so the
#: test tells when the check exists.
_UNCHECKED: dict[str, str] = {}


def _method_of(key: str) -> str:
    if key in REGRESSION_OPTIONS:
        return "riv"  # options of the regression identifiers
    return "aff" if key.startswith("aff_") or key == "beta_min" else "csir"  # options of aff only


def _same_identification(a, b) -> bool:
    return (
        np.array_equal(a.model.A, b.model.A)
        and np.array_equal(a.model.B, b.model.B)
        and np.array_equal(a.eigenvalue_track, b.eigenvalue_track, equal_nan=True)
    )


@pytest.mark.parametrize(
    "key",
    [
        pytest.param(k, marks=pytest.mark.xfail(strict=True, raises=pytest.fail.Exception, reason=_UNCHECKED[k]))
        if k in _UNCHECKED
        else k
        for k in sorted(IDENTIFIER_KEYWORDS)
    ],
)
def test_every_identifier_keyword_is_accepted_by_identify(key):
    """identify takes the keyword and uses it: at its default value the identification is
    the one without it, bit for bit; a value of the wrong kind is refused naming the keyword
    (a keyword that identify swallowed would pass neither unnoticed)."""
    d = _data()
    args = (_method_of(key), d["U"], d["Fx"], d["i"], d["w"], 1e-3)
    assert _same_identification(identify(*args, **{key: _default(key)}), identify(*args))
    with pytest.raises((TypeError, ValueError)) as exc:
        identify(*args, **{key: _INVALID.get(key, "bogus")})
    assert key in str(exc.value)


def test_a_non_identifier_keyword_is_refused_by_identify():
    d = _data()
    with pytest.raises((TypeError, ValueError), match="kp_scale"):
        identify("csir", d["U"], d["Fx"], d["i"], d["w"], 1e-3, kp_scale=0.05)


def test_split_hyper_sends_identifier_keywords_to_identify_and_the_rest_to_the_estimator():
    point = {
        "window": 500,
        "beta": 0.999,
        "fx_alignment": "midpoint",
        "kp_scale": 0.05,
        "online": False,
        "poles": [-30.0, -30.0, -200.0],
    }
    ident, est = split_hyper("cffsir", point)
    assert ident == {"window": 500, "beta": 0.999, "fx_alignment": "midpoint"}
    assert est == {"kp_scale": 0.05, "online": False, "poles": (-30.0, -30.0, -200.0)}
    # a model-based method has no identifier: every key is the estimator's
    ident, est = split_hyper("pio_model", {"poles": [-60.0, -60.0, -200.0], "kp_scale": 1.0})
    assert ident == {} and est == {"poles": (-60.0, -60.0, -200.0), "kp_scale": 1.0}


def test_campaign_and_report_take_the_method_ids_from_the_pipeline():
    from testbench.campaign import config
    from testbench.campaign.methods import method_display

    shown = method_display(("kalman", "my_plugin", "rls", "cffsir", "a_fmu"))  # what metadata.json records
    assert shown["method_order"] == ["cffsir", "rls", "kalman", "a_fmu", "my_plugin"]  # METHODS order, then sorted
    assert [m for m in METHODS if m in shown["method_order"]] == shown["method_order"][:3]
    assert shown["method_labels"]["cffsir"] == "CFF-SIR" and shown["method_labels"]["my_plugin"] == "my_plugin"
    assert shown["identified_methods"] == ["cffsir", "rls"]
    assert config.METHODS is METHODS
    for m in METHODS:  # every id is a method make_estimator knows
        with pytest.raises(ValueError) as exc:
            make_estimator(m, 1e-3, no_such_hyperparameter=1)
        assert "unknown hyperparameter" in str(exc.value)
