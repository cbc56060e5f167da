"""fxbench testbench: plant FMUs, MiL scenarios, the lockstep loop, metrics and reports.

The flow is ``modelica/`` -> exporter -> ``fmu/`` -> plant -> loop <-> ``estimators/``
-> metrics -> report.  ``estimators`` never imports this package.
"""

__version__ = "0.1.0"
