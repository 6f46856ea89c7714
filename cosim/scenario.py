"""Scenario documents: a scenario file (or TOML text, or a dict) as written, with the overrides of
``--set``, ``cosim.run(..., overrides)`` and sweeps applied to it. :mod:`cosim.structure` reads a
document into a checked system structure."""

from __future__ import annotations

import copy
import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path

from .checks import Checker, ScenarioError, nearest, read_toml

SETTING_TABLES = ("simulation", "record", "output", "analysis", "bounds")  # an override 'simulation.stop' etc.


class ScenarioWarning(UserWarning):
    pass


@dataclass
class Scenario:
    """A scenario document as written, with the text it came from and the overrides applied to it."""

    data: dict  # after the overrides
    path: Path | None
    text: str
    overrides: dict = field(default_factory=dict)
    original: dict = field(default_factory=dict, repr=False)  # before the overrides
    # where a file reference as written (an FMU's name or path, a CSV profile's path) is found when not
    # beside the scenario: a worker of another machine gets the files by content (cosim.sweep.bundle)
    files: dict = field(default_factory=dict, repr=False)

    @property
    def name(self) -> str:
        return self.path.stem if self.path else "scenario"

    @property
    def base_dir(self) -> Path:
        return self.path.parent if self.path else Path.cwd()

    @property
    def hash(self) -> str:
        digest = hashlib.sha256(self.text.encode())
        digest.update(repr(sorted(self.overrides.items())).encode())
        return digest.hexdigest()

    def checker(self) -> Checker:
        return Checker(self.path, self.text)

    def locate(self, reference: str) -> Path:
        """The file a path in the scenario names: given by `files`, else as written, relative to the
        scenario's folder."""
        if reference in self.files:
            return Path(self.files[reference])
        path = Path(reference)
        return path if path.is_absolute() else self.base_dir / path


def read(source: str | Path | dict | Scenario, overrides: dict | None = None) -> Scenario:
    """A scenario document from a path, TOML text, a parsed dict or a Scenario (whose overrides stay,
    under the new ones), with `overrides` applied ('component.parameter', 'simulation.key', ... ->
    value; see :func:`apply_override`)."""
    files = {}
    if isinstance(source, Scenario):  # read already: its archive merged, its files found
        data, text, path, files = source.original, source.text, source.path, source.files
        overrides = {**source.overrides, **(overrides or {})}
    elif isinstance(source, (str, Path)) and "\n" not in str(source) and str(source).endswith(".fmu"):
        return read(fmu_scenario(source), overrides)  # one FMU is a scenario of its own
    else:
        if isinstance(source, dict):
            data, text, path = source, repr(source), None
        elif isinstance(source, (str, Path)) and "\n" not in str(source) and str(source).endswith(".ssp"):
            from .ssp import ssp_document  # an SSP archive of FMUs is a scenario of its own

            data, text, path = ssp_document(source)
        else:
            data, text, path = read_toml(source, "scenario file")
        if "ssp" in data:
            from .ssp import merge_referenced  # ssp = "FILE.ssp": the archive under the scenario's own tables

            data, text = merge_referenced(data, path, text)
    scenario = Scenario(data=copy.deepcopy(data), path=path, text=text, overrides=dict(overrides or {}),
                        original=copy.deepcopy(data), files=dict(files))
    for key, value in scenario.overrides.items():
        apply_override(scenario, key, value)
    return scenario


def apply_override(scenario: Scenario, key: str, value) -> None:
    """Apply one override to the document: 'component.parameter' sets a start value;
    'simulation.stop', 'record.variables', 'output.folder', 'analysis.signals.x' set a setting,
    'bounds.spring.x.max' one side of a plausibility bound;
    'components.NAME.KEY' replaces a key of a component's table (e.g. its block)."""
    check = scenario.checker()
    parts = key.split(".")
    if len(parts) < 2 or not all(parts):
        raise ScenarioError(scenario.path, key, "an override is 'component.parameter=value' or "
                            "'simulation.key=value'")
    head, rest = parts[0], parts[1:]
    data = scenario.data
    if head in SETTING_TABLES:
        _set_path(scenario, key, data.setdefault(head, {}), rest, value)
        return
    components = data.get("components", {})
    if head == "components":  # a path into a component's table: its block, its parameters table, ...
        if rest[0] not in components:
            raise ScenarioError(scenario.path, key, f"no component '{rest[0]}'{nearest(rest[0], components)}; the "
                                f"components are {sorted(components)}")
        if len(rest) < 2:
            raise ScenarioError(scenario.path, key, f"expected 'components.{rest[0]}.KEY' (its block, fmu, "
                                "parameters, step_multiple, or parameters.NAME)")
        _set_path(scenario, key, components[rest[0]], rest[1:], copy.deepcopy(value))
        return
    if head not in components:
        raise check.error(key, f"no component '{head}'{nearest(head, components)}; the components are "
                          f"{sorted(components)}", line_key="components")
    components[head].setdefault("parameters", {})[".".join(rest)] = value


def _set_path(scenario: Scenario, key: str, table: dict, parts: list[str], value) -> None:
    """table[parts[0]]...[parts[-1]] = value, making the tables on the way."""
    for part in parts[:-1]:
        table = table.setdefault(part, {})
        if not isinstance(table, dict):
            raise ScenarioError(scenario.path, key, f"'{part}' is not a table")
    table[parts[-1]] = value


def fmu_file(scenario: Scenario, spec) -> Path:
    """The FMU a component's `fmu` names: the file `scenario.files` gives for it (a worker's copy by
    content), a model of the project (built when its sources changed) or a path ending in .fmu,
    relative to the scenario's folder. Raises ValueError saying what is wrong."""
    from .fmu_build import MODELS_SRC, BuildError, ensure_built, model_identifiers

    if not isinstance(spec, str):
        raise ValueError(f"expected a model name of the project or an .fmu path, got {spec!r}")
    if spec in scenario.files:
        return Path(scenario.files[spec])
    models = model_identifiers() if MODELS_SRC.is_dir() else []  # an installed cosim has no model sources
    if spec in models:
        try:
            return ensure_built([spec])[0]
        except BuildError as exc:
            raise ValueError(f"building {spec}.fmu failed: {exc}") from exc
    if not spec.endswith(".fmu"):
        raise ValueError(f"'{spec}' is neither a model of the project ({', '.join(models) or 'none installed'})"
                         f"{nearest(spec, models)} nor a path ending in .fmu")
    path = scenario.locate(spec)
    if not path.is_file():  # never look elsewhere for a same-named FMU
        raise ValueError(f"FMU file {path} does not exist")
    return path


def referenced_files(scenario: Scenario, found_before: dict | None = None) -> dict[str, Path]:
    """Every file the document references, as written -> the file here: each component's FMU and a CSV
    reference profile (what a worker without this machine's files needs; see cosim.sweep.bundle). A
    reference that names no file is left out: loading the structure reports it. `found_before`: FMU
    references resolved before, reused and added to (a sweep's runs: a model's staleness checked once)."""
    found, known = {}, found_before if found_before is not None else {}
    components = scenario.data.get("components")
    for table in components.values() if isinstance(components, dict) else ():
        spec = table.get("fmu") if isinstance(table, dict) else None
        if isinstance(spec, str):
            try:
                if spec not in known:
                    known[spec] = fmu_file(scenario, spec)
                found[spec] = known[spec]
            except ValueError:
                pass
    reference = scenario.data.get("reference")
    if isinstance(reference, dict) and reference.get("kind") == "csv" and isinstance(reference.get("file"), str):
        path = scenario.locate(reference["file"])
        if path.is_file():
            found[reference["file"]] = path
    return found


def fmu_scenario(path: str | Path) -> Scenario:
    """One FMU as a scenario of its own (``cosim run model.fmu``, as ``fmpy simulate`` does): the
    component named by its model identifier, on its DefaultExperiment; where that gives no stop
    time 1 s, and no step size 1/500 of the run (fmpy's defaults); a step that does not divide the
    run is shortened to the nearest one that does. Its inputs keep their start values."""
    from .descriptions import DescriptionError, read_fmu

    path = Path(path).resolve()
    try:
        model = read_fmu(path)
    except DescriptionError as exc:
        raise ScenarioError(path, "fmu", f"cannot load FMU: {exc}") from None
    data = {"title": path.stem, "components": {model.name: {"fmu": str(path)}}, "simulation": {}}
    experiment = model.default_experiment
    start = experiment.start or 0.0
    stop = experiment.stop if experiment.stop is not None and experiment.stop > start else start + 1.0
    step = experiment.step if experiment.step is not None and experiment.step > 0 else (stop - start) / 500
    steps = math.ceil((stop - start) / step - 1e-9)  # a step that does not divide the run is shortened to
    data["simulation"] = {"start": start, "stop": stop, "step": (stop - start) / steps}  # one that does
    text = "\n".join([f'title = "{path.stem}"', "", "[simulation]",
                      *[f"{key} = {value!r}" for key, value in data["simulation"].items()], "",
                      f"[components.{model.name}]", f'fmu = "{path}"', ""])
    return Scenario(data=data, path=path, text=text, overrides={}, original=data)
