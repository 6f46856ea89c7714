"""Scenario files (TOML): parse, check every key against what the components declare, and build an
:class:`~cosim.master.Execution`.

Every mistake is a :class:`ScenarioError` that names the file, the key path (and line where it can
be found) and what was expected; an unknown key is an error with the nearest valid key suggested.
The format is documented in the README ("Scenario files").
"""

from __future__ import annotations

import copy
import difflib
import fnmatch
import hashlib
import re
import tomllib
import warnings
from dataclasses import dataclass, field
from pathlib import Path

from .master import Connection, Event, Execution, Settings
from .units import same_dimension

TOP_KEYS = {"title", "description", "connections", "simulation", "components", "reference", "events",
            "record", "output"}
SIMULATION_KEYS = {"start", "stop", "step", "algorithm", "extrapolation", "order"}
COMPONENT_KEYS = {"fmu", "block", "parameters", "step_multiple"}
EVENT_KEYS = {"time", "set", "value"}
RECORD_KEYS = {"variables", "decimation"}
OUTPUT_KEYS = {"folder", "format"}
ALGORITHMS = ("jacobi", "gauss-seidel")
REFERENCE_COMPONENT = "reference"


class ScenarioError(ValueError):
    """A user mistake in a scenario: file, key path, line and what was expected."""

    def __init__(self, file: str | Path | None, key: str, message: str, line: int | None = None):
        self.file, self.key, self.line, self.message = (str(file) if file else "<scenario>"), key, line, message
        where = self.file + (f":{line}" if line else "")
        super().__init__(f"{where}: {key}: {message}" if key else f"{where}: {message}")


class ScenarioWarning(UserWarning):
    pass


def nearest(word: str, candidates) -> str:
    """' (did you mean 'x'?)' for the closest candidate, or ''."""
    match = difflib.get_close_matches(word, sorted(map(str, candidates)), n=1, cutoff=0.5)
    return f" (did you mean '{match[0]}'?)" if match else ""


@dataclass
class Scenario:
    """A parsed, checked scenario: the data after overrides, and the text it came from."""

    data: dict
    path: Path | None
    text: str
    overrides: dict = field(default_factory=dict)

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


def load(source: str | Path | dict, overrides: dict | None = None) -> Scenario:
    """Read a scenario from a path, TOML text or an already parsed dict and apply overrides
    ('component.parameter' or 'simulation.key' -> value). Structure is checked by :func:`build`."""
    if isinstance(source, dict):
        data, text, path = copy.deepcopy(source), repr(source), None
    else:
        data, text, path = read_toml(source, "scenario file")
    scenario = Scenario(data=data, path=path, text=text, overrides=dict(overrides or {}))
    for key, value in scenario.overrides.items():
        _apply_override(scenario, key, value)
    return scenario


def read_toml(source: str | Path, what: str) -> tuple[dict, str, Path | None]:
    """(data, text, path) of a TOML file (a Path, or a str ending in .toml) or of TOML text; a missing
    file or invalid TOML is a ScenarioError naming the file and line."""
    path = None
    if isinstance(source, Path) or (isinstance(source, str) and "\n" not in source and source.endswith(".toml")):
        path = Path(source)
        if not path.is_file():
            raise ScenarioError(path, "", f"{what} not found")
        text = path.read_text()
    else:
        text = str(source)
    try:
        return tomllib.loads(text), text, path
    except tomllib.TOMLDecodeError as exc:
        line = re.search(r"line (\d+)", str(exc))
        raise ScenarioError(path, "", f"not valid TOML: {exc}", int(line.group(1)) if line else None) from exc


def _apply_override(scenario: Scenario, key: str, value) -> None:
    parts = key.split(".")
    if len(parts) < 2:
        raise ScenarioError(scenario.path, key, "an override is 'component.parameter=value' or 'simulation.key=value'")
    head, rest = parts[0], ".".join(parts[1:])
    data = scenario.data
    if head in ("simulation", "record", "output"):
        data.setdefault(head, {})[rest] = value
        return
    components = data.get("components", {})
    if head not in components:
        raise ScenarioError(scenario.path, key, f"no component '{head}'{nearest(head, components)}; the "
                            f"components are {sorted(components)}")
    components[head].setdefault("parameters", {})[rest] = value


# ---- line numbers for messages ----------------------------------------------------------------------


def line_of(text: str, path: list[str], needle: str | None = None) -> int | None:
    """Best-effort line of a key path in TOML text: the most specific [header] that prefixes the
    path, then the first line after it that assigns the last key (or contains `needle`)."""
    lines = text.splitlines()
    start, depth = 0, 0
    for i, line in enumerate(lines):
        m = re.match(r"\s*\[\[?\s*([^\]]+?)\s*\]\]?\s*(#.*)?$", line)
        if m:
            header = [h.strip().strip('"') for h in m.group(1).split(".")]
            if path[:len(header)] == header and len(header) >= depth:
                start, depth = i, len(header)
    for i in range(start, len(lines)):
        if needle is not None:
            if needle in lines[i]:
                return i + 1
        elif path and re.search(r"(^|[\s{,])\"?" + re.escape(path[-1]) + r"\"?\s*=", lines[i]):
            return i + 1
    return start + 1 if depth else None


# ---- building -----------------------------------------------------------------------------------------


def _resolve_fmu(scenario: Scenario, name: str, spec) -> Path:
    from .fmu_build import MODEL_FOLDERS, BuildError, ensure_built

    key = f"components.{name}.fmu"
    if not isinstance(spec, str):
        raise _err(scenario, key, ["components", name, "fmu"], f"expected a plant model name or an .fmu path, got {spec!r}")
    if spec in MODEL_FOLDERS.values():
        try:
            return ensure_built([spec])[0]
        except BuildError as exc:
            raise _err(scenario, key, ["components", name, "fmu"], f"building {spec}.fmu failed: {exc}") from exc
    if not spec.endswith(".fmu"):
        raise _err(scenario, key, ["components", name, "fmu"], f"'{spec}' is neither a plant model "
                   f"({', '.join(MODEL_FOLDERS.values())}){nearest(spec, MODEL_FOLDERS.values())} nor a path "
                   "ending in .fmu")
    path = Path(spec)
    path = path if path.is_absolute() else scenario.base_dir / path
    if not path.is_file():  # never look elsewhere for a same-named FMU
        raise _err(scenario, key, ["components", name, "fmu"], f"FMU file {path} does not exist")
    return path


def _import_block(scenario: Scenario, name: str, ref: str):
    import importlib

    from .blocks import PythonBlock

    module_name, _, class_name = ref.partition(":")
    key, path = f"components.{name}.block", ["components", name, "block"]
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise _err(scenario, key, path, f"cannot import module '{module_name}': {exc}") from exc
    cls = getattr(module, class_name, None)
    if not (isinstance(cls, type) and issubclass(cls, PythonBlock)):
        raise _err(scenario, key, path, f"'{class_name}' in {module_name} is not a cosim.blocks.PythonBlock subclass")
    return cls(name)


def _err(scenario: Scenario, key: str, path: list[str], message: str, needle: str | None = None) -> ScenarioError:
    return ScenarioError(scenario.path, key, message, line_of(scenario.text, path, needle) if scenario.path else None)


def _check_keys(scenario: Scenario, table, allowed: set[str], prefix: list[str], what: str) -> None:
    if not isinstance(table, dict):
        raise _err(scenario, ".".join(prefix), prefix, f"expected a table ({what}), got {table!r}")
    for key in table:
        if key not in allowed:
            raise _err(scenario, ".".join(prefix + [key]), prefix + [key],
                       f"unknown key{nearest(key, allowed)}; {what} takes {sorted(allowed)}")


def _number(scenario, value, key, path, positive=False, integer=False):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or (integer and not isinstance(value, int)):
        raise _err(scenario, key, path, f"expected {'an integer' if integer else 'a number'}, got {value!r}")
    if positive and not value > 0:
        raise _err(scenario, key, path, f"expected a value > 0, got {value!r}")
    return value


def _check_value(scenario, comp, var: str, value, key: str, path: list[str]):
    spec = comp.variables[var]
    if spec.type == "Boolean":
        if not isinstance(value, bool):
            raise _err(scenario, key, path, f"{comp.name}.{var} is a Boolean: expected true or false, got {value!r}")
        return value
    if spec.type == "Integer":
        if isinstance(value, bool) or not isinstance(value, int):
            raise _err(scenario, key, path, f"{comp.name}.{var} is an Integer: expected an integer, got {value!r}")
    elif isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _err(scenario, key, path, f"{comp.name}.{var} [{spec.unit}] is a Real: expected a number, got {value!r}")
    if (spec.min is not None and value < spec.min) or (spec.max is not None and value > spec.max):
        lo = "-inf" if spec.min is None else f"{spec.min:g}"
        hi = "inf" if spec.max is None else f"{spec.max:g}"
        raise _err(scenario, key, path, f"{value!r} is outside the declared range [{lo}, {hi}] {spec.unit} "
                   f"of {comp.name}.{var}")
    return value


def _variable(scenario, components, ref: str, key: str, path, needle=None):
    """Split 'component.variable' and check both exist."""
    if not isinstance(ref, str) or "." not in ref:
        raise _err(scenario, key, path, f"expected 'component.variable', got {ref!r}", needle)
    name, var = ref.split(".", 1)
    if name not in components:
        raise _err(scenario, key, path, f"unknown component '{name}'{nearest(name, components)}; the components "
                   f"are {sorted(components)}", needle)
    comp = components[name]
    if var not in comp.variables:
        raise _err(scenario, key, path, f"{name} has no variable '{var}'{nearest(var, comp.variables)}", needle)
    return comp, var


class SlaveCache:
    """FMU instances kept across runs (a sweep worker): each (FMU file, component name) is extracted
    and instantiated once, then fmi2Reset between runs. Free them with :meth:`close`."""

    def __init__(self):
        self._slaves: dict[tuple[str, str], object] = {}

    def get(self, name: str, path: Path):
        from .slaves import FMUSlave

        key = (str(Path(path).resolve()), name)
        slave = self._slaves.get(key)
        if slave is None:
            slave = FMUSlave(name, path)
            slave.keep_open = True
            self._slaves[key] = slave
        else:
            slave.reset()
        return slave

    def __len__(self):
        return len(self._slaves)

    def close(self):
        for slave in self._slaves.values():
            slave.free()
        self._slaves.clear()


def build(scenario: Scenario, cache: SlaveCache | None = None) -> tuple[Execution, list[str]]:
    """Check the scenario against its components and build the execution; returns it and the
    warnings (unconnected inputs). Components are closed again when a check fails. With a `cache`,
    FMU instances are reused (reset) instead of extracted and instantiated anew."""
    from . import baselines, controllers  # noqa: F401  (registers the controller blocks)
    from .blocks import BLOCKS, ReferenceSource
    from .profiles import ProfileError, make_profile
    from .slaves import FMUSlave

    data = scenario.data
    _check_keys(scenario, data, TOP_KEYS, [], "a scenario")
    sim = data.get("simulation", {})
    _check_keys(scenario, sim, SIMULATION_KEYS, ["simulation"], "[simulation]")
    for key in ("stop", "step"):
        if key not in sim:
            raise _err(scenario, f"simulation.{key}", ["simulation"], "missing; [simulation] needs 'stop' and 'step' [s]")
    start = _number(scenario, sim.get("start", 0.0), "simulation.start", ["simulation", "start"])
    stop = _number(scenario, sim["stop"], "simulation.stop", ["simulation", "stop"])
    step = _number(scenario, sim["step"], "simulation.step", ["simulation", "step"], positive=True)
    if stop <= start:
        raise _err(scenario, "simulation.stop", ["simulation", "stop"], f"stop ({stop}) must be after start ({start})")
    n_steps = round((stop - start) / step)
    if abs(n_steps * step - (stop - start)) > 1e-9 * max(1, n_steps) * step:
        raise _err(scenario, "simulation.stop", ["simulation", "stop"],
                   f"stop - start = {stop - start:g} s must be a whole number of macro steps of {step:g} s")
    algorithm = sim.get("algorithm", "gauss-seidel")
    if algorithm not in ALGORITHMS:
        raise _err(scenario, "simulation.algorithm", ["simulation", "algorithm"],
                   f"expected one of {list(ALGORITHMS)}{nearest(str(algorithm), ALGORITHMS)}, got {algorithm!r}")
    extrapolation = sim.get("extrapolation", 0)
    if extrapolation not in (0, 1, 2) or isinstance(extrapolation, bool):
        raise _err(scenario, "simulation.extrapolation", ["simulation", "extrapolation"],
                   f"expected 0 (hold), 1 (linear) or 2 (quadratic), got {extrapolation!r}")

    comps_spec = data.get("components")
    if not comps_spec:
        raise _err(scenario, "components", [], "no components: add [components.NAME] tables with fmu or block")
    _check_keys(scenario, comps_spec, set(comps_spec), ["components"], "[components]")
    components: dict = {}
    try:
        # -- components
        step_multiples = {}
        start_values: dict[str, dict] = {}
        for name, spec in comps_spec.items():
            path = ["components", name]
            _check_keys(scenario, spec, COMPONENT_KEYS, path, f"component '{name}'")
            if ("fmu" in spec) == ("block" in spec):
                raise _err(scenario, f"components.{name}", path, "give exactly one of 'fmu' (a plant model or an "
                           ".fmu path) and 'block' (a Python block)")
            if name == REFERENCE_COMPONENT and "reference" in data:
                raise _err(scenario, f"components.{name}", path, f"the name '{name}' is taken by the [reference] profile")
            if "fmu" in spec:
                fmu_file = _resolve_fmu(scenario, name, spec["fmu"])
                try:
                    components[name] = cache.get(name, fmu_file) if cache is not None else FMUSlave(name, fmu_file)
                except Exception as exc:
                    raise _err(scenario, f"components.{name}.fmu", path + ["fmu"],
                               f"cannot load FMU {fmu_file}: {exc}") from exc
            else:
                block = spec["block"]
                if isinstance(block, str) and ":" in block:  # a user's block: "package.module:ClassName"
                    components[name] = _import_block(scenario, name, block)
                elif block not in BLOCKS:
                    raise _err(scenario, f"components.{name}.block", path + ["block"],
                               f"unknown block {block!r}{nearest(str(block), BLOCKS)}; the blocks are {sorted(BLOCKS)}")
                else:
                    components[name] = BLOCKS[block](name)
            multiple = spec.get("step_multiple", 1)
            _number(scenario, multiple, f"components.{name}.step_multiple", path + ["step_multiple"],
                    positive=True, integer=True)
            step_multiples[name] = multiple
            params = spec.get("parameters", {})
            _check_keys(scenario, params, set(params), path + ["parameters"], "parameters")
            comp = components[name]
            values = {}
            for var, value in params.items():
                key = f"components.{name}.parameters.{var}"
                if var not in comp.variables:
                    settable = [v for v, s in comp.variables.items() if s.causality in ("parameter", "input")]
                    raise _err(scenario, key, path + ["parameters", var],
                               f"{name} has no parameter '{var}'{nearest(var, settable)}")
                if comp.variables[var].causality not in ("parameter", "input"):
                    raise _err(scenario, key, path + ["parameters", var],
                               f"{name}.{var} is a {comp.variables[var].causality}: only parameters and inputs can be set")
                values[var] = _check_value(scenario, comp, var, value, key, path + ["parameters", var])
            start_values[name] = values

        # -- the reference profile: a source block driving one input
        reference = data.get("reference")
        connections_text = list(data.get("connections", []))
        if reference is not None:
            if not isinstance(reference, dict) or "target" not in reference:
                raise _err(scenario, "reference.target", ["reference"], "[reference] needs 'target' = "
                           "'component.input' and a 'kind'")
            try:
                profile = make_profile(reference, scenario.base_dir)
            except ProfileError as exc:
                raise _err(scenario, f"reference.{exc.key}", ["reference", exc.key], str(exc)) from exc
            components[REFERENCE_COMPONENT] = ReferenceSource(REFERENCE_COMPONENT, profile)
            step_multiples[REFERENCE_COMPONENT] = 1
            connections_text.append((f"{REFERENCE_COMPONENT}.value -> {reference['target']}", ["reference", "target"]))

        # -- connections
        if not isinstance(data.get("connections", []), list):
            raise _err(scenario, "connections", ["connections"], "expected a list of 'a.out -> b.in' strings")
        connections: list[Connection] = []
        driven: dict[str, str] = {}
        for k, item in enumerate(connections_text):
            text, path = (item if isinstance(item, tuple) else (item, ["connections"]))
            key = f"connections[{k}]" if path == ["connections"] else "reference.target"
            needle = text if path == ["connections"] and isinstance(text, str) else None
            if not isinstance(text, str) or text.count("->") != 1:
                raise _err(scenario, key, path, f"expected 'component.output -> component.input', got {text!r}", needle)
            left, right = (part.strip() for part in text.split("->"))
            src_comp, src_var = _variable(scenario, components, left, key, path, needle)
            dst_comp, dst_var = _variable(scenario, components, right, key, path, needle)
            src, dst = src_comp.variables[src_var], dst_comp.variables[dst_var]
            if src.causality != "output":
                raise _err(scenario, key, path, f"{left} is a {src.causality}, not an output", needle)
            if dst.causality != "input":
                raise _err(scenario, key, path, f"{right} is a {dst.causality}, not an input", needle)
            if dst.type != "Real" or (src.type == "Real") != (dst.type == "Real"):
                raise _err(scenario, key, path, f"type mismatch: {left} is {src.type}, {right} is {dst.type}", needle)
            if not same_dimension(src.unit, dst.unit):
                raise _err(scenario, key, path, f"unit mismatch: {left} is in [{src.unit}], {right} in [{dst.unit}]",
                           needle)
            if right in driven:
                raise _err(scenario, key, path, f"input {right} is driven twice: by {driven[right]} and by {left}",
                           needle)
            if dst_var in start_values.get(dst_comp.name, {}):
                raise _err(scenario, f"components.{dst_comp.name}.parameters.{dst_var}",
                           ["components", dst_comp.name, "parameters", dst_var],
                           f"input {right} is connected (from {left}); it cannot also be given a value")
            driven[right] = left
            connections.append(Connection(src_comp.name, src_var, dst_comp.name, dst_var))
        problems = []
        for comp in components.values():
            for var, spec in comp.variables.items():
                ref = f"{comp.name}.{var}"
                if spec.causality == "input" and ref not in driven and var not in start_values.get(comp.name, {}):
                    problems.append(f"input {ref} is not connected: it keeps its start value {spec.start}")
        for problem in problems:
            warnings.warn(problem, ScenarioWarning, stacklevel=2)

        # -- events
        events_spec = data.get("events", [])
        if not isinstance(events_spec, list):
            raise _err(scenario, "events", ["events"], "expected [[events]] tables")
        events = []
        for k, ev in enumerate(events_spec):
            path = ["events"]
            _check_keys(scenario, ev, EVENT_KEYS, path, "an event")
            for key in EVENT_KEYS:
                if key not in ev:
                    raise _err(scenario, f"events[{k}].{key}", path, f"missing; an event needs {sorted(EVENT_KEYS)}")
            key = f"events[{k}]"
            time = _number(scenario, ev["time"], f"{key}.time", path + ["time"])
            comp, var = _variable(scenario, components, ev["set"], f"{key}.set", path + ["set"])
            spec = comp.variables[var]
            ref = f"{comp.name}.{var}"
            tunable = spec.causality == "parameter" and spec.variability == "tunable"
            free_input = spec.causality == "input" and ref not in driven
            if not (tunable or free_input):
                raise _err(scenario, f"{key}.set", path + ["set"], f"{ref} is not a tunable parameter or an "
                           f"unconnected input (it is a {spec.variability} {spec.causality}"
                           f"{', connected from ' + driven[ref] if ref in driven else ''})")
            value = _check_value(scenario, comp, var, ev["value"], f"{key}.value", path + ["value"])
            if not start <= time <= stop:  # e.g. a run shortened by an override: not an error
                problems.append(f"{key} at t = {time} s lies outside [{start}, {stop}] s: it never happens")
                warnings.warn(problems[-1], ScenarioWarning, stacklevel=2)
                continue
            k_step = round((time - start) / step)
            if abs(start + k_step * step - time) > 1e-9 * max(1.0, abs(time)):
                raise _err(scenario, f"{key}.time", path + ["time"], f"t = {time} s is not on a macro-step boundary "
                           f"(a multiple of the step {step} s after the start)")
            events.append(Event(float(time), comp.name, var, float(value)))

        # -- recording
        record = data.get("record", {})
        _check_keys(scenario, record, RECORD_KEYS, ["record"], "[record]")
        decimation = _number(scenario, record.get("decimation", 1), "record.decimation", ["record", "decimation"],
                             positive=True, integer=True)
        recorded = None
        if "variables" in record:
            recorded = []
            everything = [f"{c.name}.{v}" for c in components.values() for v, s in c.variables.items()
                          if s.type in ("Real", "Integer", "Boolean")]
            for k, pattern in enumerate(record["variables"]):
                matches = fnmatch.filter(everything, pattern) if isinstance(pattern, str) else []
                if not matches:
                    raise _err(scenario, f"record.variables[{k}]", ["record", "variables"],
                               f"{pattern!r} matches no variable{nearest(str(pattern), everything)}",
                               f'"{pattern}"' if isinstance(pattern, str) else None)
                recorded += [m for m in matches if m not in recorded]

        output = data.get("output", {})
        _check_keys(scenario, output, OUTPUT_KEYS, ["output"], "[output]")
        if output.get("format", "parquet") not in ("parquet", "csv"):
            raise _err(scenario, "output.format", ["output", "format"], f"expected 'parquet' or 'csv', got "
                       f"{output.get('format')!r}")

        order = sim.get("order")
        if order is not None:
            if sorted(order) != sorted(components):
                raise _err(scenario, "simulation.order", ["simulation", "order"], f"must list every component once: "
                           f"{sorted(components)}")
        settings = Settings(start=float(start), stop=float(stop), step=float(step), algorithm=algorithm,
                            extrapolation=int(extrapolation), order=order, step_multiples=step_multiples,
                            decimation=int(decimation))
        try:
            execution = Execution(list(components.values()), connections, settings, events, recorded, start_values)
        except ValueError as exc:
            raise _err(scenario, "connections", ["connections"], str(exc)) from exc
        return execution, problems
    except BaseException:
        for comp in components.values():
            comp.close()
        raise
