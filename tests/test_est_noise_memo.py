"""identify's noise estimate of the bias compensation (noise_std="from_data", the row split)
computed once per record: the same floats as estimators.noise.eiv_noise_std, never reused for
another record or other run labels."""

from __future__ import annotations

import numpy as np
import pytest
from est_helpers import TS, edwm_io

import estimators.identification as identification_module
from estimators.identification import identify
from estimators.noise import eiv_noise_std


def _record(n=3000, seed=21, noise=0.01):
    u, y, _ = edwm_io(n, seed=seed)
    rng = np.random.default_rng(seed)
    return (
        u[:, 0].copy(),
        u[:, 1].copy(),
        y[:, 0] + noise * rng.standard_normal(n),
        y[:, 1] + noise * rng.standard_normal(n),
    )


@pytest.fixture
def calls(monkeypatch):
    seen = []

    def counting(*args, **kw):
        seen.append(1)
        return eiv_noise_std(*args, **kw)

    monkeypatch.setattr(identification_module, "eiv_noise_std", counting)
    monkeypatch.setattr(identification_module, "_EIV_MEMO", {})
    return seen


def test_the_memo_gives_the_estimate_of_the_record():
    U, F, i, w = _record()
    seg = np.repeat([0, 1], [1700, 1300])
    want = eiv_noise_std(U, F, i, w, segments=seg).tolist()
    for _ in range(2):
        assert identification_module._eiv_noise_std_of([U, F, i, w], seg) == want


def test_fits_of_one_record_share_it_and_another_record_gets_its_own(calls):
    U, F, i, w = _record()
    seg = np.repeat([0, 1], [1700, 1300])
    kw = {"noise_std": "from_data", "update_every": 10}
    a = identify("csir", U, F, i, w, TS, segments=seg, window=600, **kw)
    b = identify("csir", U, F, i, w, TS, segments=seg, window=900, **kw)
    assert len(calls) == 1
    stds = identification_module._eiv_noise_std_of([U, F, i, w], seg)
    assert len(calls) == 1 and stds == eiv_noise_std(U, F, i, w, segments=seg).tolist()
    assert not np.array_equal(a.model.A, b.model.A)  # two fits, one estimate
    w2 = w.copy()
    w2[1234] += 1e-9  # one sample differs: another record
    identify("csir", U, F, i, w2, TS, segments=seg, window=600, **kw)
    assert len(calls) == 2
    seg2 = np.repeat([0, 1], [1500, 1500])  # the same samples, other runs
    identify("csir", U, F, i, w, TS, segments=seg2, window=600, **kw)
    identify("csir", U, F, i, w, TS, window=600, **kw)  # one run
    assert len(calls) == 4


def test_a_swap_of_two_signals_is_another_record(calls):
    U, F, i, w = _record()
    x = identification_module._eiv_noise_std_of([U, F, i, w], None)
    y = identification_module._eiv_noise_std_of([U, F, w, i], None)
    assert len(calls) == 2 and x != y


def test_labels_without_a_byte_image_are_estimated_each_time(calls):
    U, F, i, w = _record(2000)
    seg = np.array(["a"] * 1000 + ["b"] * 1000, dtype=object)
    for _ in range(2):
        got = identification_module._eiv_noise_std_of([U, F, i, w], seg)
    assert len(calls) == 2 and got == eiv_noise_std(U, F, i, w, segments=seg).tolist()


def test_the_memo_keeps_a_few_records(calls):
    U, F, i, w = _record(1500)
    for k in range(identification_module._EIV_MEMO_SIZE + 3):
        w2 = w.copy()
        w2[0] += k
        identification_module._eiv_noise_std_of([U, F, i, w2], None)
    assert len(identification_module._EIV_MEMO) == identification_module._EIV_MEMO_SIZE


def test_threads_share_the_memo_safely(calls):
    from concurrent.futures import ThreadPoolExecutor

    records = []
    for k in range(12):
        U, F, i, w = _record(1200, seed=30 + k % 6)
        records.append([U, F, i, w])
    with ThreadPoolExecutor(4) as pool:
        got = list(pool.map(lambda r: identification_module._eiv_noise_std_of(r, None), records * 3))
    want = [eiv_noise_std(*r).tolist() for r in records * 3]
    assert got == want
