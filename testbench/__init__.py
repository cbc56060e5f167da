"""fxbench testbench: plant FMUs, MiL scenarios, the lockstep loop, metrics and reports.

The flow is ``modelica/`` -> exporter -> ``fmu/`` -> plant -> loop <-> ``estimators/``
-> metrics -> report.  ``estimators`` never imports this package.
"""

import importlib.metadata as _metadata

try:
    #: the installed distribution's version (pyproject.toml), the one source of it: ``fxbench
    #: --version``, every run's metadata.json (``versions.fxbench``) and the report show it
    __version__ = _metadata.version("fxbench")
except _metadata.PackageNotFoundError:  # a source tree that was never installed
    __version__ = "0+unknown"
