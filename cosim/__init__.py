"""cosim: co-simulation of a power-distribution robot's wire stripper.

The plant is three FMI 2.0 Co-Simulation FMUs built from ``models_src/`` (ServoMotor, GearTrain,
CablePlant); see ``cosim.fmu_build`` for the build and ``cosim.cli`` for the command line.
"""

__version__ = "0.1.0"

from .runner import RunFailed, run  # noqa: E402
from .scenario import ScenarioError  # noqa: E402
from . import sweep  # noqa: E402  (callable: cosim.sweep(spec, executor=...))

__all__ = ["run", "sweep", "RunFailed", "ScenarioError"]
