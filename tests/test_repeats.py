"""Repeats (issue 10.1): every cell N times with seeds derived from the campaign seed, identified
and tuned again per repeat, all methods of a repeat on the same samples; repeat 0 is the run
without repeats."""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from tiny_campaign import TINY_CELLS, write_tiny_campaign

from testbench.campaign import ConfigError, load_config, run_campaign
from testbench.campaign import scheduler as scheduler_mod
from testbench.campaign.runner import cell_seed


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The tiny campaign with 2 repeats (recording what each cell was given), and without."""
    base = tmp_path_factory.mktemp("repeats")
    given: dict[str, object] = {}
    real = scheduler_mod.execute_cell

    def spy(task):
        given[task.cell_id] = task
        return real(task)

    path = write_tiny_campaign(base / "two", repeats=2)  # every repeat's traces, to compare them
    path.write_text(path.read_text().replace("repeats = 2", 'repeats = 2\ntraces = "all"'))
    cfg = load_config(path)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(scheduler_mod, "execute_cell", spy)
        two = run_campaign(cfg, reports_dir=base / "r2", jobs=1, progress=False)
    one = run_campaign(load_config(write_tiny_campaign(base / "one")), reports_dir=base / "r1", jobs=1, progress=False)
    return two, one, given


def _tr(run_dir: Path, cell: str) -> pd.DataFrame:
    return pd.read_parquet(run_dir / "cells" / cell / "traces.parquet")


def test_default_five_repeats_quick_two_and_a_user_value(tmp_path):
    assert load_config(None).repeats == 5 and load_config(None, quick=True).repeats == 2
    p = tmp_path / "c.toml"
    p.write_text("[campaign]\nrepeats = 3\n")
    assert load_config(p).repeats == 3 and load_config(p, quick=True).repeats == 2  # [quick] of the default
    p.write_text("[campaign]\nrepeats = 1\n")
    assert load_config(p, quick=True).repeats == 1  # at most 2: a campaign of fewer keeps its own
    p.write_text("[campaign]\nrepeats = 3\n[quick]\nrepeats = 1\n")
    q = load_config(p, quick=True)
    assert q.repeats == 1 and q.raw["campaign"]["repeats"] == 1
    run = tmp_path / "run"  # the resolved configuration reloads to the same repeats
    run.mkdir()
    import tomli_w

    (run / "config.toml").write_text(tomli_w.dumps(q.raw))
    assert load_config(run / "config.toml").repeats == 1


@pytest.mark.parametrize(
    "text, match",
    [
        ("[campaign]\nrepeats = 0\n", r"\[campaign\].repeats: expected an integer in 1..1000, got 0"),
        ("[campaign]\nrepeats = 2.5\n", r"\[campaign\].repeats: expected int, got 2.5"),
        ("[quick]\nrepeats = -1\n", r"\[quick\].repeats: expected an integer in 1..1000, got -1"),
        ("[quick]\nrepeat = 1\n", r"\[quick\]: unknown key 'repeat'; valid keys: \['repeats'\]"),
    ],
)
def test_repeat_errors_name_the_key(tmp_path, text, match):
    p = tmp_path / "c.toml"
    p.write_text(textwrap.dedent(text))
    with pytest.raises(ConfigError, match=match):
        load_config(p)


def test_every_cell_runs_per_repeat_with_its_id_and_the_metrics_say_which(runs):
    two, _, given = runs
    cells = sorted(p.name for p in (two / "cells").iterdir())
    assert cells == sorted(f"{c}__r{r}" for c in TINY_CELLS for r in (0, 1))
    for cid in cells:
        st = json.loads((two / "cells" / cid / "status.json").read_text())
        assert st["state"] == "done" and st["repeat"] == int(cid[-1]) and st["variant"] == "nominal"
    m = pd.read_csv(two / "metrics.csv")
    assert sorted(set(m.repeat)) == [0, 1]
    assert not m.duplicated(["manoeuvre", "case", "variant", "repeat", "method", "wheel", "metric"]).any()
    per = m.groupby("repeat").size()
    assert per[0] == per[1]


def test_repeat_zero_is_the_run_without_repeats(runs):
    two, one, _ = runs
    for cell in TINY_CELLS:
        pd.testing.assert_frame_equal(_tr(one, cell), _tr(two, f"{cell}__r0"), check_exact=True)
    a, b = pd.read_csv(one / "metrics.csv"), pd.read_csv(two / "metrics.csv")
    pd.testing.assert_frame_equal(a, b[b.repeat == 0].reset_index(drop=True), check_exact=True)


def test_each_repeat_has_its_own_seeds_noise_excitation_and_interference(runs):
    two, _, given = runs
    for cell in TINY_CELLS:
        s0, s1 = given[f"{cell}__r0"].seed, given[f"{cell}__r1"].seed
        scen = given[f"{cell}__r0"].scenario
        assert s0 == cell_seed(7, scen.seed) and s1 == cell_seed(7, scen.seed, 1) and s0 != s1
    # noise: independent realisations
    n0, n1 = (_tr(two, f"tiny_turn__noise__r{r}") for r in (0, 1))
    e0, e1 = n0.w_FL - n0.w_true_FL, n1.w_FL - n1.w_true_FL
    assert abs(np.corrcoef(e0, e1)[0, 1]) < 0.2 and e0.std() == pytest.approx(e1.std(), rel=0.2)
    # excitation: the dynamometer's PRBS voltage differs between repeats, within a repeat the cases
    # of a manoeuvre drive the same excitation (paired cases)
    u = {(c, r): _tr(two, f"tiny_ident__{c}__r{r}").U_true_FL.to_numpy() for c in ("clean", "noise") for r in (0, 1)}
    np.testing.assert_array_equal(u[("clean", 0)], u[("noise", 0)])
    np.testing.assert_array_equal(u[("clean", 1)], u[("noise", 1)])
    assert np.mean(u[("clean", 0)] != u[("clean", 1)]) > 0.2


def test_identification_and_tuning_are_redone_per_repeat(runs):
    two, _, given = runs
    for r in (0, 1):
        tr = _tr(two, f"tiny_ident__noise__r{r}")
        train = tr.i_FL.to_numpy()[tr.segment.to_numpy() < tr.segment.max()]
        for man in ("tiny_dyno", "tiny_turn"):  # each repeat's validation cells get its own fit
            np.testing.assert_array_equal(given[f"{man}__noise__r{r}"].ident_spec["data"]["i"], train)
    tun = [json.loads((two / "cells" / f"tiny_ident__noise__r{r}" / "tuning.json").read_text()) for r in (0, 1)]
    assert tun[0]["csir"]["scores"] != tun[1]["csir"]["scores"]  # tuned on other data
    meta = json.loads((two / "metadata.json").read_text())
    assert set(meta["tuning"]["chosen"]) == {f"{c}__r{r}" for c in ("clean", "noise") for r in (0, 1)}
    assert meta["repeats"] == 2


def test_the_report_gives_means_over_the_repeats(runs):
    from testbench.report import finish_run

    two, _, _ = runs
    finish_run(two)
    st = pd.read_csv(two / "statistics.csv")
    sel = st[
        (st.manoeuvre == "tiny_turn")
        & (st.case == "noise")
        & (st.method == "csir")
        & (st.wheel == "mean")
        & (st.metric == "mae")
    ]
    m = pd.read_csv(two / "metrics.csv")
    vals = m[
        (m.manoeuvre == "tiny_turn")
        & (m.case == "noise")
        & (m.method == "csir")
        & (m.wheel == "mean")
        & (m.metric == "mae")
    ].value
    assert sel.n.item() == 2 and sel["mean"].item() == pytest.approx(vals.mean(), rel=1e-12)
    assert sel.ci_low.item() < sel["mean"].item() < sel.ci_high.item()
