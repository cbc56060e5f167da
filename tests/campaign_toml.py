"""Campaign configurations of the end-to-end tests as TOML text: the ``[campaign]`` table, and
every method run at one fixed hyperparameter point (tuning budget 1), so that a test's run is
small and its outcome does not depend on the tuner."""

from __future__ import annotations

import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import tiny_scenarios
import tomli_w

#: one hyperparameter point per built-in method: short windows and sparse updates (fast cells)
FIXED_POINTS: dict[str, dict[str, Any]] = {
    "cffsir": {"block_rows": 5, "window": 200, "update_every": 10, "online": True},
    "csir": {"block_rows": 5, "window": 200, "update_every": 10, "online": False},
    "aff": {"block_rows": 5, "window": 200, "update_every": 10, "online": False, "kp_scale": 0.2},
    "rls": {"beta": 0.999, "update_every": 10, "prefilter": 10.0, "online": False},
    "riv": {"update_every": 10, "iv_lag": 1, "online": False, "kp_scale": 0.3},
    "pio_model": {"poles": [-120.0, -120.0, -400.0]},
    "pi_classic": {"poles": [-60.0, -60.0, -200.0]},
    "kalman": {"fx_rate_std": 2000.0},
}


def campaign_toml(
    name: str,
    identification: str,
    manoeuvres: Sequence[str],
    *,
    methods: Sequence[str],
    cases: Sequence[str],
    seed: int,
    variants: Sequence[str] = ("nominal",),
    metric: str | None = None,
    fixed: Mapping[str, Mapping[str, Any]] | None = None,
    extra: str = "",
) -> str:
    """The configuration's TOML: one repeat, scenarios from ``scenarios/`` beside it, every method
    of ``methods`` searched over nothing at its :data:`FIXED_POINTS` point (``fixed`` replaces a
    method's point); ``extra`` (TOML text, dedented) is appended, e.g. plug-in tables."""
    fixed = {**FIXED_POINTS, **(fixed or {})}
    tuning: dict[str, Any] = {"budget": 1}
    if metric is not None:
        tuning["metric"] = metric
    tuning["space"] = {m: {} for m in methods}
    tuning["fixed"] = {m: dict(fixed[m]) for m in methods}
    raw = {
        "campaign": {
            "name": name,
            "identification": identification,
            "manoeuvres": list(manoeuvres),
            "cases": list(cases),
            "methods": list(methods),
            "seed": seed,
            "scenario_dirs": ["scenarios"],
            "variants": list(variants),
            "repeats": 1,
        },
        "tuning": tuning,
    }
    return tomli_w.dumps(raw) + textwrap.dedent(extra)


def write_campaign_folder(folder: Path, scenarios: Mapping[str, str], filename: str, text: str) -> Path:
    """``scenarios`` (name -> TOML, tests/tiny_scenarios.py) in ``folder/scenarios`` and the
    configuration ``text`` (dedented) as ``folder/filename``; returns the configuration's path."""
    tiny_scenarios.write_scenarios(folder, scenarios)
    path = folder / filename
    path.write_text(textwrap.dedent(text))
    return path


#: the ChassisDynamometer FMU's signals, each the name of its own variable: inputs, outputs
DYNO_INPUTS = ("U", "T_load")
DYNO_OUTPUTS = ("i", "w", "Fx", "Fx_sensor", "w_roller", "R")


def write_dyno_signal_map(path: Path, *, without: str, declare_plant: bool = False) -> Path:
    """Write ``path``: the signal map of the ChassisDynamometer FMU, every signal but ``without``
    mapped to its own variable; with ``declare_plant`` an ``[fmu] plant`` table first."""
    raw: dict[str, Any] = {"fmu": {"plant": "ChassisDynamometer"}} if declare_plant else {}
    raw["inputs"] = {s: s for s in DYNO_INPUTS if s != without}
    raw["outputs"] = {s: s for s in DYNO_OUTPUTS if s != without}
    path.write_text(tomli_w.dumps(raw))
    return path
