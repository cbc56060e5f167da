"""The examples in the estimators' docstrings run (doctests in CI)."""

import doctest
import importlib

import pytest

MODULES = [
    "estimators.edwm",
    "estimators.subspace",
    "estimators.pipeline",
    "estimators.statespace",
    "estimators.observer",
    "estimators.recursive",
    "estimators.structured",
    "estimators.least_squares",
    "estimators.prefilter",
    "estimators.quality",
    "estimators.electrical_adapt",
    "estimators.greybox",
]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0, f"{name} has no docstring examples"
    assert result.failed == 0
