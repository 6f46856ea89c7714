"""cosim: co-simulation of FMI 2.0 Co-Simulation FMUs and Python blocks by a Python master, with the
applications installed on top of it (entry points ``cosim.applications``).

What a notebook needs::

    import cosim
    structure = cosim.load("scenarios/default.toml")      # validated, nothing instantiated
    structure.variables()                                  # every variable as a DataFrame
    result = cosim.run(structure, {"simulation.stop": 1.0}, plot=True)
    result.frame, result.metrics, result.figures()         # shown inline in Jupyter
    sweep = cosim.sweep("scenarios/a_sweep_spec.toml", executor="pool")
    comparison = cosim.compare("scenarios/full_operation.toml", n=5)   # the application's comparison
    cosim.read("results/default")                          # a written run (Result) or sweep (SweepResult)
"""

__version__ = "0.1.0"

from pathlib import Path

from . import sweep  # noqa: E402  (callable: cosim.sweep(spec, executor=...))
from .checks import ScenarioError  # noqa: E402
from .results import Result  # noqa: E402
from .runner import RunFailed, run  # noqa: E402
from .structure import SystemStructure, load  # noqa: E402
from .sweep import SweepResult, load_spec  # noqa: E402


def read(folder: str | Path):
    """A written run folder as a Result, or a sweep folder as a SweepResult."""
    from .results import METADATA_FILE, read_run
    from .sweep.store import MANIFEST_FILE

    folder = Path(folder)
    if (folder / MANIFEST_FILE).is_file():
        return SweepResult(folder)
    if (folder / METADATA_FILE).is_file():
        return read_run(folder)
    raise FileNotFoundError(f"{folder} is neither a run folder ({METADATA_FILE}) nor a sweep folder ({MANIFEST_FILE})")


def compare(scenario, *args, **kwargs):
    """The comparison the installed application offers (its variants over a seeded Monte Carlo of
    cases, as a sweep)."""
    from .applications import load_applications

    for application in load_applications().values():
        if hasattr(application, "compare"):
            return application.compare(scenario, *args, **kwargs)
    raise RuntimeError("no installed application offers a comparison (entry points 'cosim.applications')")


__all__ = ["load", "run", "sweep", "compare", "read", "load_spec", "Result", "SweepResult", "SystemStructure",
           "RunFailed", "ScenarioError"]
