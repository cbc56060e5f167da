"""Testbench signal names: the wheels, each plant's inputs and outputs, and their units.

The testbench speaks in these names everywhere (``U_FL``, ``i_FL``, ``w_FL``, ``Fx_FL``, ``vx``,
...; table in ``docs/architecture.md``); how they map to the variables of an FMU is
:mod:`testbench.plant.signal_map`.
"""

from __future__ import annotations

WHEELS: tuple[str, ...] = ("FL", "FR", "RL", "RR")
"""Wheel order used everywhere (arrays of 4 follow it)."""


def _per_wheel(*prefixes: str) -> tuple[str, ...]:
    return tuple(f"{p}_{w}" for p in prefixes for w in WHEELS)


#: plant kind -> (input signals, output signals), as declared in docs/architecture.md
PLANT_SIGNALS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "Vehicle4WIDEV": (
        _per_wheel("U") + ("delta",),
        _per_wheel("i", "w", "Fx", "Fz", "R") + ("vx", "vy", "yaw_rate", "ax", "ay"),
    ),
    "ChassisDynamometer": (("U", "T_load"), ("i", "w", "Fx", "Fx_sensor", "w_roller", "R")),
    "ElectricDriveWheel": (("U", "Fx"), ("i", "w", "R")),
}

#: SI unit of every testbench signal (for display and for unit checks against the FMU)
SIGNAL_UNITS: dict[str, str] = {
    **{s: "V" for s in _per_wheel("U") + ("U",)},
    **{s: "A" for s in _per_wheel("i") + ("i",)},
    **{s: "rad/s" for s in _per_wheel("w") + ("w", "w_roller", "yaw_rate")},
    **{s: "N" for s in _per_wheel("Fx", "Fz") + ("Fx", "Fx_sensor")},
    **{s: "Ohm" for s in _per_wheel("R") + ("R",)},
    "delta": "rad",
    "T_load": "N.m",
    "vx": "m/s",
    "vy": "m/s",
    "ax": "m/s2",
    "ay": "m/s2",
}
