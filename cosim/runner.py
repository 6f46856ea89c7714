"""`cosim.run`: load a scenario, build the execution, run it, and hand back a :class:`Result` —
written to disk even when the run fails part-way (the rows computed before the failure are kept)."""

from __future__ import annotations

import time as _time
import warnings
from pathlib import Path

import numpy as np

from . import metrics as _metrics
from .master import SimulationFailed
from .results import Result, make_frame, write
from .scenario import Scenario, ScenarioWarning, build, load

ROLE_OF_MODEL = {"ServoMotor": "motor", "GearTrain": "gear", "CablePlant": "cable"}


class RunFailed(RuntimeError):
    """The simulation failed; `.result` holds what was computed before (already written)."""

    def __init__(self, result: Result):
        self.result = result
        super().__init__(result.error)


def roles_of(execution) -> dict[str, str]:
    """Map roles (motor, gear, cable, controller, reference) to component names."""
    from .blocks import PythonBlock, ReferenceSource
    from .slaves import FMUSlave

    roles: dict[str, str] = {}
    for comp in execution.components:
        if isinstance(comp, FMUSlave):
            role = ROLE_OF_MODEL.get(comp.description.coSimulation.modelIdentifier)
        elif isinstance(comp, ReferenceSource):
            role = "reference"
        elif isinstance(comp, PythonBlock):
            role = "controller"
        else:
            role = None
        if role and role not in roles:
            roles[role] = comp.name
    return roles


def metrics_of(frame, roles: dict[str, str], execution) -> dict:
    """Metrics with the context the frame alone does not carry: stiffness-jump times and whether
    the cable cuts."""
    cable = roles.get("cable")
    jump_times = sorted({ev.time for _, _, ev in execution.all_events
                         if ev.component == cable and ev.variable == "stiffness_scale"})
    stripping = None  # success and efficiency mean something only for an operation that cuts and strips
    if cable:
        comp, start = execution.by_name[cable], execution.start_values.get(cable, {})
        cutting = bool(start.get("cutting", comp.variables["cutting"].start if "cutting" in comp.variables else 0))
        rotation = [start.get("rotation_speed", 0.0)] + [ev.value for _, _, ev in execution.all_events
                                                         if ev.component == cable and ev.variable == "rotation_speed"]
        stripping = cutting and any(r > 0 for r in rotation)
    return _metrics.compute(frame, roles, jump_times=jump_times, cutting=stripping)


def _normalise_overrides(overrides: dict | None, kwargs: dict) -> dict:
    merged = dict(overrides or {})
    for key, value in kwargs.items():  # cable__insulation_thickness=... for cable.insulation_thickness
        merged[key.replace("__", ".")] = value
    return merged


def run(scenario: str | Path | dict | Scenario, overrides: dict | None = None, *, output: str | Path | None = None,
        write_files: bool = True, plot: bool = False, fmt: str | None = None, progress=None, cache=None,
        **kwargs) -> Result:
    """Run a scenario (path, TOML text, dict or Scenario) and return its Result.

    overrides: {'cable.insulation_thickness': 3.0e-3, 'simulation.stop': 2.0}; keyword arguments
    with '__' for '.' do the same (``cable__insulation_thickness=3e-3``).
    output: result folder (default: the scenario's [output].folder, else results/<scenario name>).
    cache: a cosim.scenario.SlaveCache to reuse FMU instances across runs (sweeps).
    Raises ScenarioError for a mistake in the scenario and RunFailed when the simulation fails."""
    merged = _normalise_overrides(overrides, kwargs)
    if isinstance(scenario, Scenario):
        scenario = load(scenario.data, {**scenario.overrides, **merged}) if merged else scenario
    else:
        scenario = load(scenario, merged)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ScenarioWarning)
        execution, problems = build(scenario, cache)
    for w in caught:
        if not issubclass(w.category, ScenarioWarning):
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    out_spec = scenario.data.get("output", {})
    fmt = fmt or out_spec.get("format", "parquet")
    folder = Path(output) if output is not None else Path(out_spec.get("folder", f"results/{scenario.name}"))
    fmus = {c.name: c.path for c in execution.components if hasattr(c, "path")}
    roles = roles_of(execution)
    status, error = "ok", None
    started = _time.perf_counter()
    try:
        try:
            rows = execution.run(progress=progress)
        except SimulationFailed as exc:
            status, error, rows = "failed", str(exc), exc.rows
        wall = _time.perf_counter() - started
        units = {f"{c.name}.{v}": spec.unit for c in execution.components for v, spec in c.variables.items()}
        frame = make_frame(execution.times()[:rows], np.array(execution.record[:rows]), execution.columns, units)
    finally:
        execution.close()
    result = Result(frame=frame, metrics=metrics_of(frame, roles, execution), scenario=scenario, status=status,
                    error=error, wall_time=wall, warnings=problems, roles=roles, folder=folder)
    if write_files:
        result.files = write(result, folder, fmt, fmus)
        if plot and len(frame):
            from .plots import plot_run

            result.files += plot_run(frame, roles, folder, title=scenario.data.get("title", scenario.name))
    if status != "ok":
        raise RunFailed(result)
    return result
