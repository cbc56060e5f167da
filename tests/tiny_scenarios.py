"""Small scenarios of the campaign tests and of the estimator-FMU run (tests/estimator_fmu_run.py):
a dynamometer identification run, a dynamometer validation run and a short vehicle J-turn (one
wheel and four), a second or two of simulated time each."""

from __future__ import annotations

import textwrap
from pathlib import Path

#: the two dynamometer scenarios' roller inertia [kg m^2] and disturbance reference (U V, i A, w rad/s)
_DYNO_PLANT_AND_REFERENCE = """
        [plant_parameters]
        Jroller = 10.0
        [disturbance_reference]
        U = 60.0
        i = 40.0
        w = 60.0"""


def scenario_table(name: str, kind: str, plant: str, **keys: float) -> str:
    """The ``[scenario]`` table of a test scenario: sample time 1 ms, then ``keys`` in order
    (``duration`` [s], ``score_from`` [s], ``seed``, ``eig_every``, ...)."""
    lines = "".join(f"\n        {key} = {value}" for key, value in keys.items())
    return f"""
        [scenario]
        name = "{name}"
        kind = "{kind}"
        plant = "{plant}"
        dt = 0.001{lines}"""


def identification(name: str) -> str:
    """Dynamometer identification: two throttle levels with excitation, 1.1 s."""
    header = scenario_table(name, "identification", "ChassisDynamometer", score_from=0.2, seed=11, eig_every=20)
    return f"""{header}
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
        duration = 0.5{_DYNO_PLANT_AND_REFERENCE}
        Fx = 100.0
    """


def dynamometer(name: str, segments: tuple[tuple[float, float], ...]) -> str:
    """Dynamometer validation: the (throttle, duration [s]) segments."""
    text = "".join(
        f"""
        [[segments]]
        throttle = {throttle}
        duration = {duration}"""
        for throttle, duration in segments
    )
    header = scenario_table(name, "validation", "ChassisDynamometer", score_from=0.2, seed=22)
    return f"""{header}
        [driver]
        u_max = 300.0{text}{_DYNO_PLANT_AND_REFERENCE}
    """


def jturn(name: str) -> str:
    """Vehicle J-turn at 15 m/s: a 30 degree steering step at 0.1 s, 0.4 s."""
    header = scenario_table(name, "validation", "Vehicle4WIDEV", duration=0.4, score_from=0.1, seed=33)
    return f"""{header}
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
    """


def write_scenarios(folder: Path, scenarios: dict[str, str]) -> None:
    """``folder/scenarios/<name>.toml`` for every scenario (name -> TOML text)."""
    (folder / "scenarios").mkdir(parents=True, exist_ok=True)
    for name, text in scenarios.items():
        (folder / "scenarios" / f"{name}.toml").write_text(textwrap.dedent(text))
