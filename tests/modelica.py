"""Reference solutions of the Modelica specifications in models_src/ by rumoca (an independent
open-source Modelica compiler), and the error measure every FMU-versus-reference test uses."""

from __future__ import annotations

import numpy as np
import rumoca

from cosim.fmu_build import MODELS_SRC, model_folders


def simulate_modelica(harness: str, model: str, stop_time: float, dt: float,
                      rtol: float = 1e-10, atol: float = 1e-12) -> dict[str, np.ndarray]:
    """Simulate a small harness model (Modelica source text) that instantiates the models of
    models_src/ with constant inputs (rumoca takes inputs only as bindings). Returns the time grid
    as 'time' and every variable by its dotted name."""
    roots = [str(MODELS_SRC)] + [str(folder) for folder in model_folders().values()]
    session = rumoca.Session(roots=roots)
    compiled = session.loads(harness, model=model)
    result = compiled.simulate((0.0, stop_time), dt=dt, config=rumoca.SimConfig(rtol=rtol, atol=atol))
    out = {"time": np.asarray(result.time, dtype=float)}
    for name in result.names:
        out[name] = np.asarray(result[name], dtype=float)
    return out


def max_relative_error(actual, reference) -> float:
    """max |actual - reference| / max |reference|: the error relative to the signal's peak."""
    actual = np.asarray(actual, dtype=float)
    reference = np.asarray(reference, dtype=float)
    scale = np.max(np.abs(reference))
    assert scale > 0, "reference signal is identically zero; choose a case that excites it"
    return float(np.max(np.abs(actual - reference)) / scale)
