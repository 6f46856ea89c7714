"""`cosim.run`: the run pipeline — system structure, instances, execution, frame, the scenario's
analysis (metrics and figures), files — handing back a :class:`~cosim.results.Result` that is written
to disk even when the run fails part-way (the rows computed before the failure are kept)."""

from __future__ import annotations

import time as _time
import warnings
from pathlib import Path

import numpy as np

from .analysis import analysis_of
from .master import Execution, SimulationFailed
from .results import Result, make_frame, write
from .slaves import Component, ComponentError, SlaveCache, make_slave
from .scenario import Scenario, ScenarioWarning
from .structure import SystemStructure, load


class RunFailed(RuntimeError):
    """The simulation failed; `.result` holds what was computed before (already written)."""

    def __init__(self, result: Result):
        self.result = result
        super().__init__(result.error)


def _normalise_overrides(overrides: dict | None, kwargs: dict) -> dict:
    merged = dict(overrides or {})
    for key, value in kwargs.items():  # component__parameter=... for component.parameter
        merged[key.replace("__", ".")] = value
    return merged


def structure_of(scenario, overrides: dict | None = None) -> SystemStructure:
    """The system structure of a path, TOML text, dict, Scenario or structure, with overrides; the
    structure's warnings are kept in `.warnings`, not printed."""
    if isinstance(scenario, SystemStructure) and not overrides:
        return scenario
    source = scenario.scenario if isinstance(scenario, SystemStructure) else scenario
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ScenarioWarning)
        structure = load(source, overrides)
    for w in caught:
        if not issubclass(w.category, ScenarioWarning):
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return structure


def instantiate(structure: SystemStructure, cache: SlaveCache | None = None) -> dict[str, Component]:
    """One instance per component of the structure (FMUs extracted and instantiated, or taken from
    `cache` and reset). Raises ComponentError when an FMU cannot be instantiated; the instances made
    before are closed."""
    components: dict[str, Component] = {}
    try:
        for name, spec in structure.components.items():
            if spec.kind == "fmu":
                components[name] = cache.get(name, spec.model) if cache is not None else make_slave(name, spec.model)
            elif spec.profile is not None:
                components[name] = spec.model.block_class(name, spec.profile)
            else:
                components[name] = spec.model.block_class(name)
    except BaseException:
        for comp in components.values():
            comp.close()
        raise
    return components


def _check_folder(structure: SystemStructure, folder: Path) -> None:
    from .checks import ScenarioError

    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / ".cosim-write-check"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise ScenarioError(structure.scenario.path, "output.folder",
                            f"the results cannot be written into {folder}: {exc.strerror or exc}") from None


def run(scenario: str | Path | dict | Scenario | SystemStructure, overrides: dict | None = None, *,
        output: str | Path | None = None, write_files: bool = True, plot: bool = False, fmt: str | None = None,
        progress=None, cache: SlaveCache | None = None, **kwargs) -> Result:
    """Run a scenario (path, TOML text, dict, Scenario or SystemStructure) and return its Result.

    overrides: {'component.parameter': value, 'simulation.stop': 2.0}; keyword arguments with '__'
    for '.' do the same (``component__parameter=value``).
    output: result folder (default: the scenario's [output].folder, else results/<scenario name>).
    plot: also write the analysis's figures (PNG) into the folder.
    cache: a SlaveCache to reuse FMU instances across runs (sweeps).
    Raises ScenarioError for a mistake in the scenario and RunFailed when the simulation fails."""
    structure = structure_of(scenario, _normalise_overrides(overrides, kwargs))
    fmt = fmt or structure.output.format
    folder = Path(output) if output is not None else (structure.output.folder or Path("results") / structure.name)
    if write_files:  # before simulating: a folder that cannot be written would lose the run
        _check_folder(structure, folder)
    status, error, rows, wall, fired, end = "ok", None, 0, 0.0, [], None
    units, teardown = structure.units, []
    kinds = {ref: "unsigned" if structure.variable(ref).type.startswith("UInt") else structure.variable(ref).kind
             for ref in structure.recorded}
    try:
        components = instantiate(structure, cache)
    except ComponentError as exc:  # nothing ran: an empty frame, the failure on the record
        status, error = "failed", str(exc)
        frame = make_frame(np.zeros(0), np.zeros((0, len(structure.recorded))), structure.recorded, units, kinds)
    else:
        try:
            execution = Execution(structure, components)
        except BaseException:  # a bug binding them: the instances are freed all the same
            for comp in components.values():
                comp.close()
            raise
        started = _time.perf_counter()
        try:
            try:
                rows = execution.run(progress=progress)
            except SimulationFailed as exc:
                status, error, rows = "failed", str(exc), exc.rows
            wall = _time.perf_counter() - started
            frame = make_frame(execution.times()[:rows], np.array(execution.record[:rows]), execution.columns, units,
                               kinds, execution.strings)
            fired = execution.fired_log()
            if execution.ended is not None:  # an FMU ended the simulation: a clean end, said on the record
                end = {"component": execution.ended.component, "time_s": execution.ended.time,
                       "message": str(execution.ended)}
        finally:
            teardown = execution.close()
    result = Result(frame=frame, metrics=analysis_of(structure).metrics(frame, fired), structure=structure, status=status,
                    error=error, wall_time=wall, warnings=list(structure.warnings) + teardown, folder=folder,
                    fired_events=fired, end=end)
    if write_files:
        result.files = write(result, folder, fmt)
        if plot and len(frame):
            from .plots import save

            result.files += save(result.figures(), folder)
    if status != "ok":
        raise RunFailed(result)
    return result
