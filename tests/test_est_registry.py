"""The method registry: one entry per built-in method (id, label, kind), the lists derived from it."""

from __future__ import annotations

import pytest

from estimators.edwm import EDWMParams
from estimators.least_squares import RecursiveIV, RecursiveLeastSquares
from estimators.pipeline import make_estimator, make_identifier
from estimators.recursive import RecursiveN4SID
from estimators.registry import (
    IDENTIFIED_METHODS,
    METHOD_LABELS,
    METHODS,
    REGISTRY,
    REGRESSION_METHODS,
    SUBSPACE_DEFAULTS,
    SUBSPACE_METHODS,
)

TS = 1e-3


def test_one_entry_per_method_with_a_distinct_label():
    ids = [m.id for m in REGISTRY]
    labels = [m.label for m in REGISTRY]
    assert len(set(ids)) == len(ids) == 9
    assert len(set(labels)) == len(labels) and all(label.strip() for label in labels)
    assert METHODS == tuple(ids)
    assert METHOD_LABELS == dict(zip(ids, labels))


def test_the_kinds_partition_the_methods():
    assert set(SUBSPACE_METHODS).isdisjoint(REGRESSION_METHODS)
    assert IDENTIFIED_METHODS == tuple(m for m in METHODS if m in SUBSPACE_METHODS + REGRESSION_METHODS)
    assert set(SUBSPACE_DEFAULTS) == set(IDENTIFIED_METHODS)  # every identified method has defaults
    assert {m.id for m in REGISTRY if not m.identified} == {"pio_model", "pio_adapt", "pi_classic", "kalman"}


@pytest.mark.parametrize("entry", REGISTRY, ids=lambda m: m.id)
def test_the_kind_is_what_the_method_builds(entry):
    """An entry's kind says which identifier its method runs (or that it runs none)."""
    if not entry.identified:
        with pytest.raises(ValueError, match="unknown identification method"):
            make_identifier(entry.id, TS)
        kw = {"model": "nominal"} if entry.id == "kalman" else {}
        est = make_estimator(entry.id, TS, params=EDWMParams(), **kw)
        assert not hasattr(est, "identifier")
        return
    rec = make_identifier(entry.id, TS).rec
    if entry.kind == "subspace":
        assert isinstance(rec, RecursiveN4SID)
    else:
        assert isinstance(rec, RecursiveLeastSquares if entry.id == "rls" else RecursiveIV)


def test_the_campaign_shows_the_registry_labels():
    from testbench.campaign.methods import METHOD_LABELS as CAMPAIGN_LABELS
    from testbench.campaign.methods import method_display

    assert CAMPAIGN_LABELS == {m.id: m.label for m in REGISTRY}
    shown = method_display(list(reversed(METHODS)) + ["my_plugin"])
    assert shown["method_order"] == [*METHODS, "my_plugin"]
    assert shown["method_labels"] == {**{m.id: m.label for m in REGISTRY}, "my_plugin": "my_plugin"}
    assert shown["identified_methods"] == [m.id for m in REGISTRY if m.kind in ("subspace", "regression")]
