"""`cosim validate`: fmpy's model-description validation plus a short simulation of each FMU."""

from __future__ import annotations

import math
from pathlib import Path

from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu


def validate(path: str | Path, stop_time: float = 0.1, step_size: float = 1e-3) -> list[str]:
    """Problems found in one FMU; an empty list means it is valid and simulates to finite outputs."""
    path = str(path)
    if not Path(path).is_file():
        return [f"{path}: no such file"]
    try:
        problems = list(validate_fmu(path))
    except Exception as exc:  # not a zip, no modelDescription.xml, ...
        return [f"not a readable FMU: {exc}"]
    if problems:
        return problems
    try:
        description = read_model_description(path)
        outputs = [v.name for v in description.modelVariables if v.causality == "output"]
        result = simulate_fmu(path, stop_time=stop_time, step_size=step_size, output=outputs)
    except Exception as exc:  # an FMU may fail in any way: report, do not crash
        return [f"simulation of {stop_time} s failed: {exc}"]
    for name in outputs:
        values = result[name]
        if not all(math.isfinite(float(x)) for x in values):
            problems.append(f"output '{name}' is not finite during the {stop_time} s test simulation")
    return problems
