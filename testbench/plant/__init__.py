"""The FMU runtime: load any FMU (FMI 2.0 / 3.0, Model Exchange / Co-Simulation) and step it
in lockstep with the testbench.

    from testbench.plant import Plant
    with Plant.from_fmu("fmu/Vehicle4WIDEV.fmu") as plant:
        plant.reset(0.0); plant.set_inputs({...}); plant.advance(1e-3); plant.outputs()

Modules, from the file to the stepping:

=================  =============================================================================
``fmu_file``       reading and checking the FMU file (model description, platforms, interface)
``signal_map``     testbench signals bound to FMU variables (built-in maps, TOML mapping files)
``parameters``     start values checked against the model description
``fmi_calls``      the status-checked FMI calls common to both versions, ctypes buffers
``fmi2``, ``fmi3`` what differs between FMI 2.0 and FMI 3.0
``cwd_lock``       the lock of the working directory (fmpy changes it to load a library)
``model``          the Model Exchange model as the integrators see it
``integrators``    CVODE and the fixed-step methods
``inspection``     what is checked before the binary loads: options, interface, map, start values
``buffer_layout``  where the bound inputs and outputs sit in the FMI value buffers
``lockstep``       :class:`Plant`
``errors``         the exceptions
``check_fmu``      ``fxbench check-fmu``
=================  =============================================================================
"""

from testbench.plant.errors import (
    FMIStatusError,
    FMUFileError,
    FMUPlatformError,
    IntegrationError,
    ParameterError,
    PlantError,
    PlantStateError,
)
from testbench.plant.fmu_file import binary_platforms, read_fmu_description
from testbench.plant.inspection import SOLVERS
from testbench.plant.lockstep import Plant
from testbench.plant.signal_map import MappingError, MappingFileError, SignalMap

__all__ = [
    "Plant",
    "PlantError",
    "FMUFileError",
    "FMUPlatformError",
    "FMIStatusError",
    "ParameterError",
    "IntegrationError",
    "PlantStateError",
    "MappingError",
    "MappingFileError",
    "SignalMap",
    "SOLVERS",
    "read_fmu_description",
    "binary_platforms",
]
