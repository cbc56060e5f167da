"""The simulation of a cell: driver, sensors, disturbances, the lockstep loop, replay of
recorded logs, and the metrics of its traces."""
