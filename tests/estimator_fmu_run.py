"""Session fixture: a small campaign for the estimator-FMU tests (export and external methods).

The scenarios of tests/tiny_scenarios.py, as in the campaign tests (a dynamometer identification
and validation run and a short vehicle J-turn: one wheel and four), cases clean and noise, the
nominal and the deviated plant, every built-in method with one fixed hyperparameter point; the
identified methods csir, aff, rls and riv run in mode 2 (fixed model), cffsir in mode 3
(online), so the run holds both kinds.
"""

from __future__ import annotations

import textwrap
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import tiny_scenarios
from campaign_toml import campaign_toml, write_campaign_folder

SCENARIOS = {
    "est_ident": tiny_scenarios.identification("est_ident"),
    "est_dyno": tiny_scenarios.dynamometer("est_dyno", ((0.18, 0.4), (0.12, 0.3))),
    "est_turn": tiny_scenarios.jturn("est_turn"),
}

#: every built-in method; the identified ones with a fixed model but cffsir (online)
CONFIG = campaign_toml(
    "estfmu",
    "est_ident",
    ["est_dyno", "est_turn"],
    methods=["cffsir", "csir", "aff", "rls", "riv", "pio_model", "pi_classic", "kalman"],
    cases=["clean", "noise"],
    seed=5,
    variants=["nominal", "deviated"],
    metric="rmse",
    fixed={"pio_model": {"poles": [-120.0, -120.0, -400.0], "kp_scale": 0.5}},
)

#: methods of the run with a fixed model (exportable) and the online one (refused)
FIXED = ("csir", "aff", "rls", "riv", "pio_model", "pi_classic", "kalman")
ONLINE = ("cffsir",)


def write_campaign(folder: Path, extra: str = "") -> Path:
    """The campaign's TOML and scenarios in ``folder``; ``extra`` (TOML) is laid over it,
    table by table (``[campaign] cases = [...]`` replaces the cases, keeps the rest)."""
    import tomli_w

    from testbench.tomlfile import loads

    cfg = loads(CONFIG)
    for table, values in loads(textwrap.dedent(extra)).items():
        if isinstance(values, dict) and isinstance(cfg.get(table), dict):
            cfg[table].update(values)
        else:
            cfg[table] = values
    return write_campaign_folder(folder, SCENARIOS, "estfmu.toml", tomli_w.dumps(cfg))


def write_one_cell(folder: Path, manoeuvre: str, method: str, fmus: Mapping[str, Mapping[str, Any]]) -> Path:
    """:func:`write_campaign` reduced to one clean, nominal cell of ``manoeuvre`` with the
    built-in ``method`` and the estimator FMUs ``fmus`` (id -> its ``[estimator_fmus.<id>]``
    table, paths as :class:`~pathlib.Path`); ``signals`` is ``map.toml`` unless given, the
    estimator map of tests/third_party_fmus.py, written beside the configuration."""
    import tomli_w
    from third_party_fmus import write_estimator_signal_map

    write_estimator_signal_map(folder)
    tables = {
        ident: {"signals": "map.toml", **{k: str(v) if isinstance(v, Path) else v for k, v in table.items()}}
        for ident, table in fmus.items()
    }
    cell = {"manoeuvres": [manoeuvre], "cases": ["clean"], "variants": ["nominal"], "methods": [method]}
    return write_campaign(folder, tomli_w.dumps({"campaign": cell, "estimator_fmus": tables}))


@dataclass(frozen=True)
class EstRun:
    """The campaign's folder (config + scenarios) and its run directory."""

    folder: Path
    run_dir: Path


@pytest.fixture(scope="session")
def est_run(tmp_path_factory) -> EstRun:
    """The campaign above, run once per session (read-only for the tests)."""
    from testbench.campaign import load_config, run_campaign

    folder = tmp_path_factory.mktemp("estfmu")
    cfg = load_config(write_campaign(folder))
    run_dir = run_campaign(cfg, reports_dir=folder / "reports", jobs=1, progress=False)
    return EstRun(folder, run_dir)
