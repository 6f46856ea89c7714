"""`cosim validate`: an FMU is valid when cosim can run it — its model description is one cosim
accepts (FMI 2.0 or 3.0 Co-Simulation, no clocks), fmpy's validation of it finds nothing, and a short
co-simulation by cosim's own master (the FMU alone, as ``cosim run model.fmu``) ends with finite outputs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

SHORT_RUN = 0.1  # [s] of simulated time, at most 100 of the FMU's default steps


def validate(path: str | Path) -> list[str]:
    """Problems found in one FMU; an empty list means `cosim run` accepts it and it simulates to
    finite outputs. Never raises for a bad FMU: every failure is a problem in the list."""
    from fmpy.validation import validate_fmu

    from .checks import ScenarioError
    from .descriptions import DescriptionError, read_fmu
    from .runner import RunFailed, run
    from .scenario import fmu_scenario

    path = Path(path)
    if not path.is_file():
        return [f"{path}: no such file"]
    try:
        read_fmu(path)  # exactly what a scenario's component accepts
    except DescriptionError as exc:
        return [str(exc)]
    try:
        problems = [str(p) for p in validate_fmu(str(path))]
    except Exception as exc:  # fmpy's validator itself failed on this FMU
        problems = [f"fmpy's validation failed: {exc}"]
    if problems:
        return problems
    scenario = fmu_scenario(path)  # the settings `cosim run model.fmu` takes, only a shorter run
    start, step = scenario.data["simulation"]["start"], scenario.data["simulation"]["step"]
    steps = max(1, min(100, round(SHORT_RUN / step), round((scenario.data["simulation"]["stop"] - start) / step)))
    try:
        result = run(scenario, {"simulation.stop": start + steps * step}, write_files=False, isolate=True)
    except RunFailed as exc:
        return [f"a {steps * step:g} s co-simulation failed: {exc}"]
    except ScenarioError as exc:
        return [f"cosim cannot set it up: {exc}"]
    except Exception as exc:  # an FMU may fail in any way: report it, do not crash
        return [f"a {steps * step:g} s co-simulation failed: {type(exc).__name__}: {exc}"]
    for column in result.frame.columns:
        values = result.frame[column]
        if pd.api.types.is_float_dtype(values) and not np.isfinite(values.to_numpy()).all():
            bad = values.index[~np.isfinite(values.to_numpy())][0]
            problems.append(f"'{column}' is not finite at t = {bad:g} s of the test co-simulation")
    return problems  # an FMU that ends the run early by a terminate request is valid
