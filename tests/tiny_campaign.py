"""The tiny campaign of the end-to-end tests: 3 scenarios (tests/tiny_scenarios.py) x 2 cases x
3 methods, a second or two of simulated time per cell; shared by test_campaign.py and the tests of
the command line, the executors, faults, progress, repeats and baselines."""

from __future__ import annotations

import textwrap
from pathlib import Path

import tiny_scenarios

TINY_SCENARIOS = {
    "tiny_ident": tiny_scenarios.identification("tiny_ident"),
    "tiny_dyno": tiny_scenarios.dynamometer("tiny_dyno", ((0.18, 0.5),)),
    "tiny_turn": tiny_scenarios.jturn("tiny_turn"),
}

TINY_CONFIG = """
    [campaign]
    name = "tiny"
    identification = "tiny_ident"
    manoeuvres = ["tiny_dyno", "tiny_turn"]
    cases = ["clean", "noise"]
    methods = ["csir", "pio_model", "kalman"]
    seed = {seed}
    variants = {variants}
    repeats = {repeats}
    scenario_dirs = ["scenarios"]
    [tuning]
    budget = 2
    metric = "rmse"
    [tuning.space.csir]
    window = {{ low = 100, high = 200, integer = true }}
    [tuning.fixed.csir]
    block_rows = 5
    update_every = 10
    [tuning.space.pio_model]
    pole_bandwidth = {{ low = 60.0, high = 120.0, scale = "log" }}
    [tuning.space.kalman]
    fx_rate_std = {{ low = 1000.0, high = 8000.0, scale = "log" }}
"""
TINY_CELLS = [f"{m}__{c}" for m in ("tiny_ident", "tiny_dyno", "tiny_turn") for c in ("clean", "noise")]


def write_tiny_campaign(
    folder: Path, seed: int = 7, extra: str = "", variants: tuple[str, ...] = ("nominal",), repeats: int = 1
) -> Path:
    """A small campaign (3 scenarios x 2 cases x 3 methods, the nominal plant and one repeat
    unless asked) for fast end-to-end tests."""
    tiny_scenarios.write_scenarios(folder, TINY_SCENARIOS)
    cfg = folder / "tiny.toml"
    cfg.write_text(
        textwrap.dedent(TINY_CONFIG.format(seed=seed, variants=list(variants), repeats=repeats))
        + textwrap.dedent(extra)
    )
    return cfg
