"""Fault injection, input the identifiers' entry points accepted silently: complex data cast to
its real part (a warning only) and ``n=True`` taken as 1 by ``n4sid``; ``identify`` flattening
2-D arrays (``U.reshape(-1, 2)`` became twice as many samples of one signal)."""

from __future__ import annotations

import warnings

import pytest
from est_helpers import TS, edwm_io

from estimators.pipeline import identify
from estimators.subspace import n4sid


@pytest.fixture(scope="module")
def data():
    return edwm_io(3000, seed=3)


def test_n4sid_refuses_complex_data(data):
    u, y, _ = data
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # was: ComplexWarning, then a model of the real part
        with pytest.raises(ValueError, match=r"^u is complex \(complex128\); n4sid identifies a real"):
            n4sid(u + 1e-3j, y, 2, 5)
        with pytest.raises(ValueError, match=r"^y is complex"):
            n4sid(u, y.astype(complex), 2, 5)


@pytest.mark.parametrize("key", ["n", "block_rows"])
def test_n4sid_refuses_a_bool_order(data, key):
    u, y, _ = data
    kw = {"n": 2, "block_rows": 5, key: True}
    with pytest.raises(ValueError, match=rf"^{key} must be an integer, got True$"):
        n4sid(u, y, **kw)
    model = n4sid(u, y, 2, 5)  # the same call with integers identifies the EDWM
    assert model.n == 2


def test_identify_refuses_2d_arrays_and_complex_data(data):
    u, y, _ = data
    U, Fx, i, w = u[:, 0], u[:, 1], y[:, 0], y[:, 1]
    with pytest.raises(
        ValueError,
        match=r"identification data 'U' must have shape \(N,\), got "
        r"shape \(1500, 2\)",
    ):
        identify("rls", U.reshape(-1, 2), Fx, i, w, TS)
    with pytest.raises(ValueError, match=r"'w' must have shape \(N,\), got shape \(3000, 1\)"):
        identify("rls", U, Fx, i, w[:, None], TS)
    with pytest.raises(ValueError, match=r"identification data 'Fx' is complex"):
        identify("rls", U, Fx.astype(complex), i, w, TS)
    ok = identify("rls", list(U), Fx, i, w, TS)  # a list of samples is 1-D data too
    assert ok.model.n == 2
