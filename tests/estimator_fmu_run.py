"""Session fixture: a small campaign for the estimator-FMU tests (export and external methods).

Scenarios as the campaign tests' tiny ones (a dynamometer identification and validation run and
a short vehicle J-turn: one wheel and four), cases clean and noise, the nominal and the deviated plant, every built-in method with
one fixed hyperparameter point; the identified methods csir, aff, rls and riv run in mode 2
(fixed model), cffsir in mode 3 (online), so the run holds both kinds.
"""

from __future__ import annotations

import textwrap
from dataclasses import dataclass
from pathlib import Path

import pytest

SCENARIOS = {
    "est_ident": """
        [scenario]
        name = "est_ident"
        kind = "identification"
        plant = "ChassisDynamometer"
        dt = 0.001
        score_from = 0.2
        seed = 11
        eig_every = 20
        [driver]
        u_max = 300.0
        throttle_rate = 2.0
        excitation = 0.03
        excitation_period = 0.001
        [[segments]]
        throttle = 0.2
        duration = 0.6
        [[segments]]
        throttle = 0.15
        duration = 0.5
        [plant_parameters]
        Jroller = 10.0
        [disturbance_reference]
        U = 60.0
        i = 40.0
        w = 60.0
        Fx = 100.0
    """,
    "est_dyno": """
        [scenario]
        name = "est_dyno"
        kind = "validation"
        plant = "ChassisDynamometer"
        dt = 0.001
        score_from = 0.2
        seed = 22
        [driver]
        u_max = 300.0
        [[segments]]
        throttle = 0.18
        duration = 0.4
        [[segments]]
        throttle = 0.12
        duration = 0.3
        [plant_parameters]
        Jroller = 10.0
        [disturbance_reference]
        U = 60.0
        i = 40.0
        w = 60.0
    """,
    "est_turn": """
        [scenario]
        name = "est_turn"
        kind = "validation"
        plant = "Vehicle4WIDEV"
        dt = 0.001
        duration = 0.4
        score_from = 0.1
        seed = 33
        [plant_parameters]
        vx0 = 15.0
        [driver]
        speed_profile = [[0.0, 15.0], [1.0, 15.0]]
        [steering]
        kind = "step"
        t0 = 0.1
        amplitude_deg = 30.0
        [disturbance_reference]
        U = 50.0
        i = 30.0
        w = 50.0
    """,
}

CONFIG = """
    [campaign]
    name = "estfmu"
    identification = "est_ident"
    manoeuvres = ["est_dyno", "est_turn"]
    cases = ["clean", "noise"]
    methods = ["cffsir", "csir", "aff", "rls", "riv", "pio_model", "pi_classic", "kalman"]
    seed = 5
    scenario_dirs = ["scenarios"]
    variants = ["nominal", "deviated"]
    repeats = 1
    [tuning]
    budget = 1
    metric = "rmse"
    [tuning.grid.cffsir]
    [tuning.fixed.cffsir]
    block_rows = 5
    window = 200
    update_every = 10
    online = true
    [tuning.grid.csir]
    [tuning.fixed.csir]
    block_rows = 5
    window = 200
    update_every = 10
    online = false
    [tuning.grid.aff]
    [tuning.fixed.aff]
    block_rows = 5
    window = 200
    update_every = 10
    online = false
    kp_scale = 0.2
    [tuning.grid.rls]
    [tuning.fixed.rls]
    beta = 0.999
    update_every = 10
    prefilter = 10.0
    online = false
    [tuning.grid.riv]
    [tuning.fixed.riv]
    update_every = 10
    iv_lag = 1
    online = false
    kp_scale = 0.3
    [tuning.grid.pio_model]
    [tuning.fixed.pio_model]
    poles = [-120.0, -120.0, -400.0]
    kp_scale = 0.5
    [tuning.grid.pi_classic]
    [tuning.fixed.pi_classic]
    poles = [-60.0, -60.0, -200.0]
    [tuning.grid.kalman]
    [tuning.fixed.kalman]
    fx_rate_std = 2000.0
"""

#: methods of the run with a fixed model (exportable) and the online one (refused)
FIXED = ("csir", "aff", "rls", "riv", "pio_model", "pi_classic", "kalman")
ONLINE = ("cffsir",)


def write_campaign(folder: Path, extra: str = "") -> Path:
    """The campaign's TOML and scenarios in ``folder``; ``extra`` (TOML) is laid over it,
    table by table (``[campaign] cases = [...]`` replaces the cases, keeps the rest)."""
    import tomli_w

    from testbench.tomlfile import loads

    (folder / "scenarios").mkdir(parents=True, exist_ok=True)
    for name, text in SCENARIOS.items():
        (folder / "scenarios" / f"{name}.toml").write_text(textwrap.dedent(text))
    cfg = loads(textwrap.dedent(CONFIG))
    for table, values in loads(textwrap.dedent(extra)).items():
        if isinstance(values, dict) and isinstance(cfg.get(table), dict):
            cfg[table].update(values)
        else:
            cfg[table] = values
    path = folder / "estfmu.toml"
    path.write_text(tomli_w.dumps(cfg))
    return path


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
