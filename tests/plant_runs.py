"""Stepping a testbench :class:`~testbench.plant.Plant` through a sampled input in the tests."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from testbench.plant import Plant


def outputs_of_steps(plant: Plant, signal: str, u: Iterable[float], dt: float) -> np.ndarray:
    """Reset ``plant`` to t = 0 s, then per sample of ``u``: set input ``signal`` to it (held over
    the step), advance ``dt`` [s] and read every output. Returns [samples x outputs], ordered as
    :attr:`Plant.output_names`."""
    plant.reset(0.0)
    got = []
    for uk in u:
        plant.set_inputs({signal: float(uk)})
        plant.advance(dt)
        got.append(plant.output_array())
    return np.array(got)
