"""Model descriptions: what the engine knows of a component's model *without instantiating it* —
its variables (causality, type, unit, range, start), which outputs feed through directly from which
inputs, and where the model comes from (an FMU file or a Python block class).

Reading an FMU's description reads its ``modelDescription.xml`` only: nothing is extracted and no
binary is loaded. Descriptions are cached by file (path, size, modification time), so that a sweep
checking hundreds of design points reads each FMU once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

# The engine's view of a variable's type: FMI 2.0 and FMI 3.0 names mapped to what the master can do
# with them (connect kind to kind, record, set). Every value is held as a float64 in the master's
# buffers; a string as the code of its entry in the execution's string table (cosim.slaves.StringTable).
KINDS = {
    "Real": "real", "Float64": "real", "Float32": "real",
    "Integer": "integer", "Int8": "integer", "UInt8": "integer", "Int16": "integer", "UInt16": "integer",
    "Int32": "integer", "UInt32": "integer", "Int64": "integer", "UInt64": "integer",
    "Boolean": "boolean", "String": "string", "Binary": "binary", "Enumeration": "enumeration",
    "Clock": "clock",
}
NUMERIC_KINDS = ("real", "integer", "boolean", "enumeration")  # what a condition can read


@dataclass(frozen=True)
class VariableSpec:
    """One variable of a component (an FMI 3.0 array appears as its elements `name[1]`, `name[2]`, ...)."""

    name: str
    causality: str  # parameter, calculatedParameter, structuralParameter, input, output, local
    type: str  # the model's own type name: Real, Integer, Boolean, String, Enumeration; Float64, Int32, ...
    unit: str = "1"  # "" when the model declares none (it then connects to any unit)
    description: str = ""
    variability: str = "continuous"
    start: float | str | None = None
    min: float | None = None
    max: float | None = None
    initial: str | None = None  # exact, approx, calculated (None: not given, e.g. a block's)
    declared_type: str | None = None  # the type definition's name (enumerations)
    items: tuple = ()  # an enumeration's (item name, value) pairs
    value_reference: int | None = None
    array: str | None = None  # an FMI 3.0 array element: the array's name ...
    element: int = 0  # ... and its position in the array's values (row-major, from 0)

    @property
    def kind(self) -> str:
        """real, integer, boolean, string, binary, enumeration or clock (see KINDS)."""
        return KINDS.get(self.type, "real")

    @property
    def settable(self) -> bool:
        """A start value can be given: parameters and inputs, and (FMI 2.0 and 3.0) any other
        non-constant variable whose start is `exact` or `approx` — the initial value of a state."""
        if self.causality in ("parameter", "input"):
            return True
        return (self.causality in ("local", "output") and self.variability != "constant"
                and self.initial in ("exact", "approx"))

    @property
    def tunable(self) -> bool:
        return self.causality == "parameter" and self.variability == "tunable"


class DescriptionError(ValueError):
    """A model cannot be used: not readable, not Co-Simulation, an unsupported FMI version or feature."""


@dataclass(frozen=True)
class DefaultExperiment:
    """An FMU's <DefaultExperiment>: what the model's author suggests where a scenario is silent."""

    start: float | None = None  # [s]
    stop: float | None = None  # [s]
    step: float | None = None  # [s]
    tolerance: float | None = None


@dataclass(frozen=True)
class ModelDescription:
    """A model as the engine sees it before any instance exists."""

    name: str  # the FMU's model identifier, or the block's registered name
    kind: str  # "fmu" or "block"
    variables: dict[str, VariableSpec]
    feedthrough: dict[str, tuple[str, ...]]  # output -> the inputs it depends on directly
    description: str = ""
    path: Path | None = None  # the FMU file
    fmi: object = None  # fmpy's parsed model description (FMUs), reused by the slave
    block_class: type | None = None  # the PythonBlock subclass (blocks)
    sampled: bool = False  # a sampled Python block: evaluated at every communication point
    fmi_version: str = ""  # "2.0" or "3.0" (FMUs)
    default_experiment: DefaultExperiment = field(default_factory=DefaultExperiment)
    enumerations: dict = field(default_factory=dict)  # type name -> {item name: value}
    units: dict = field(default_factory=dict)  # the FMU's <UnitDefinitions>: unit -> (SI exponents, factor)

    @property
    def evaluates_at_communication_points(self) -> bool:
        """Outputs must be refreshed at each communication point after the inputs are set: direct
        feed-through, or a sampled block."""
        return self.sampled or any(self.feedthrough.values())

    @property
    def can_get_and_set_state(self) -> bool:
        """An FMU that saves and restores its state (fmi2Get/SetFMUstate, fmi3Get/SetFMUState): a step can be redone."""
        return self.kind == "fmu" and bool(getattr(self.fmi.coSimulation, "canGetAndSetFMUstate", False))

    @property
    def can_handle_variable_step(self) -> bool:
        """The FMU accepts communication steps of different sizes (canHandleVariableCommunicationStepSize)."""
        return self.kind != "fmu" or bool(getattr(self.fmi.coSimulation, "canHandleVariableCommunicationStepSize",
                                                  False))

    def default_recorded(self) -> list[str]:
        """What is recorded when a scenario does not say: every input and output, and for blocks
        also their locals (a block's internal signals are cheap to read and what one wants to see)."""
        kinds = ("input", "output", "local") if self.kind == "block" else ("input", "output")
        return [name for name, spec in self.variables.items() if spec.causality in kinds]


_FMU_CACHE: dict[tuple, ModelDescription] = {}
SUPPORTED_FMI = ("2.0", "3.0")


def read_fmu(path: str | Path) -> ModelDescription:
    """The description of an FMI 2.0 or 3.0 Co-Simulation FMU, read from its modelDescription.xml;
    raises DescriptionError (saying what is not supported) for anything cosim cannot run."""
    from fmpy import read_model_description

    path = Path(path).resolve()
    try:
        stat = path.stat()
    except OSError as exc:
        raise DescriptionError(f"cannot read {path}: {exc}") from exc
    key = (str(path), stat.st_size, stat.st_mtime_ns)
    cached = _FMU_CACHE.get(key)
    if cached is not None:
        return cached
    declared = _declared_version(path)
    if declared is not None and not declared.startswith(("2.", "3.")):  # before parsing it by a schema it does not follow
        raise DescriptionError(f"{path}: FMI {declared}; cosim runs FMI 2.0 and FMI 3.0 Co-Simulation FMUs")
    try:
        md = read_model_description(str(path))
    except Exception as exc:  # not a zip, no modelDescription.xml, invalid XML, ...
        raise DescriptionError(f"cannot read the model description of {path}: {exc}") from exc
    version = "3.0" if str(md.fmiVersion).startswith("3.") else str(md.fmiVersion)
    if version not in SUPPORTED_FMI:
        raise DescriptionError(f"{path}: FMI {md.fmiVersion}; cosim runs FMI 2.0 and FMI 3.0 Co-Simulation FMUs")
    if md.coSimulation is None:
        others = [name for name, part in (("Model Exchange", md.modelExchange),
                                          ("Scheduled Execution", getattr(md, "scheduledExecution", None))) if part]
        raise DescriptionError(f"{path}: not a Co-Simulation FMU (it offers only {' and '.join(others) or 'no interface'}); "
                               "cosim steps Co-Simulation FMUs")
    clocked = [v.name for v in md.modelVariables if v.type == "Clock" or getattr(v, "clocks", None)]
    if clocked:
        raise DescriptionError(f"{path}: variables {clocked[:5]} are clocks or clocked (FMI 3.0 synchronous "
                               "clocks need event mode, which cosim does not drive); not supported")
    unknown = sorted({v.type for v in md.modelVariables if v.type not in KINDS})
    if unknown:
        raise DescriptionError(f"{path}: variable types {unknown} are not FMI 2.0 or 3.0 types")
    enumerations = {t.name: {item.name: int(item.value) for item in t.items}
                    for t in md.typeDefinitions if t.type == "Enumeration"}
    variables: dict[str, VariableSpec] = {}
    elements: dict[str, list[str]] = {}  # a variable's name -> its names in `variables` (arrays: elements)
    for v in md.modelVariables:
        if v.causality == "independent":  # time: the master's, never read or set
            continue
        names = _variable_specs(v, variables, enumerations)
        elements[v.name] = names
    feedthrough = {}
    inputs = [n for n, s in variables.items() if s.causality == "input"]
    for unknown_ in md.outputs:
        deps = unknown_.dependencies
        # no dependencies attribute means "depends on everything" (FMI 2.0, 2.2.8; FMI 3.0, 2.4.8)
        depends = tuple(n for d in deps if d.causality == "input" for n in elements.get(d.name, [])) \
            if deps is not None else tuple(inputs)
        for name in elements.get(unknown_.variable.name, []):
            feedthrough[name] = depends
    fields = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")  # FMI's BaseUnit exponents (cosim.units' order)
    units = {u.name: (tuple(int(getattr(u.baseUnit, f)) for f in fields), float(u.baseUnit.factor))
             for u in md.unitDefinitions if u.baseUnit is not None
             and not float(u.baseUnit.offset)}  # an offset unit (degC) connects only to itself
    de = md.defaultExperiment
    default = DefaultExperiment(*(_as_float(getattr(de, a)) if de is not None else None
                                  for a in ("startTime", "stopTime", "stepSize", "tolerance")))
    description = ModelDescription(name=md.coSimulation.modelIdentifier, kind="fmu", variables=variables,
                                   feedthrough=feedthrough, description=md.description or "", path=path, fmi=md,
                                   fmi_version=version, default_experiment=default, enumerations=enumerations,
                                   units=units)
    _FMU_CACHE[key] = description
    return description


def _declared_version(path: Path) -> str | None:
    """The fmiVersion attribute of the FMU's modelDescription.xml, or None when it cannot be read."""
    import contextlib
    import zipfile
    from xml.etree import ElementTree

    try:
        with contextlib.ExitStack() as stack:
            if path.is_dir():  # an extracted FMU
                handle = stack.enter_context(open(path / "modelDescription.xml", "rb"))
            else:
                handle = stack.enter_context(stack.enter_context(zipfile.ZipFile(path)).open("modelDescription.xml"))
            for _, element in ElementTree.iterparse(handle, events=("start",)):
                return element.get("fmiVersion")  # the root element's
    except (OSError, KeyError, zipfile.BadZipFile, ElementTree.ParseError):
        return None
    return None


def _variable_specs(v, variables: dict, enumerations: dict) -> list[str]:
    """Add fmpy's ModelVariable `v` to `variables` (an array as its elements); returns the names added."""
    declared = v.declaredType
    unit = v.unit or (declared.unit if declared is not None else None) or ""
    if KINDS[v.type] != "real":
        unit = "1"  # counts, flags, text: dimensionless, never unit-checked
    shape = tuple(v.shape or ())
    low, high = _as_float(v.min), _as_float(v.max)
    if any(bound is not None and math.isnan(bound) for bound in (low, high)) or (
            low is not None and high is not None and low > high):  # no value could be set or checked against it
        raise DescriptionError(f"variable '{v.name}' declares min = {v.min} and max = {v.max}: not a range")
    common = dict(causality=v.causality, type=v.type, unit=unit, description=v.description or "",
                  variability=v.variability, min=low, max=high, initial=v.initial,
                  declared_type=declared.name if declared is not None else None, value_reference=v.valueReference,
                  items=tuple(enumerations.get(declared.name, {}).items()) if declared is not None else ())
    if not shape:
        variables[v.name] = VariableSpec(name=v.name, start=_start(v.type, v.start), **common)
        return [v.name]
    size = math.prod(shape)
    starts = (v.start.split() if isinstance(v.start, str) else []) or [None]
    names = []
    for k in range(size):
        index, rest = [], k
        for extent in reversed(shape):  # row-major: the last index runs fastest (FMI 3.0, 2.4.7.1)
            index.append(rest % extent + 1)
            rest //= extent
        name = f"{v.name}[{','.join(str(i) for i in reversed(index))}]"
        start = starts[k] if k < len(starts) else starts[-1]  # one start value serves every element
        variables[name] = VariableSpec(name=name, start=_start(v.type, start), array=v.name, element=k, **common)
        names.append(name)
    return names


def _start(vtype: str, value):
    """A start value as the engine holds it: a string for String and Binary, else a float."""
    if KINDS.get(vtype) in ("string", "binary"):
        return value
    return _as_float(value)


def describe_block(cls: type, name: str | None = None) -> ModelDescription:
    """The description of a Python block class (its declared variables), without an instance."""
    specs = cls.declared_variables()
    return ModelDescription(name=name or getattr(cls, "block_name", cls.__name__), kind="block",
                            variables={spec.name: spec for spec in specs}, feedthrough=dict(cls.FEEDTHROUGH),
                            description=(cls.__doc__ or "").strip().split("\n\n")[0], block_class=cls,
                            sampled=True)


def _as_float(value):
    if value is None:
        return None
    if isinstance(value, str):
        if value in ("true", "false"):
            return 1.0 if value == "true" else 0.0
        try:
            return float(value)
        except ValueError:
            return None
    return float(value)
