"""Model descriptions: what the engine knows of a component's model *without instantiating it* —
its variables (causality, type, unit, range, start), which outputs feed through directly from which
inputs, and where the model comes from (an FMU file or a Python block class).

Reading an FMU's description reads its ``modelDescription.xml`` only: nothing is extracted and no
binary is loaded. Descriptions are cached by file (path, size, modification time), so that a sweep
checking hundreds of design points reads each FMU once.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class VariableSpec:
    """One variable of a component."""

    name: str
    causality: str  # parameter, calculatedParameter, input, output, local, independent
    type: str  # Real, Integer, Boolean, String, Enumeration
    unit: str = "1"
    description: str = ""
    variability: str = "continuous"
    start: float | None = None
    min: float | None = None
    max: float | None = None

    @property
    def settable(self) -> bool:
        """A start value can be given (parameters and inputs)."""
        return self.causality in ("parameter", "input")

    @property
    def tunable(self) -> bool:
        return self.causality == "parameter" and self.variability == "tunable"


class DescriptionError(ValueError):
    """A model cannot be used: not readable, not Co-Simulation, an unsupported FMI version."""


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

    @property
    def evaluates_at_communication_points(self) -> bool:
        """Outputs must be refreshed at each communication point after the inputs are set: direct
        feed-through, or a sampled block."""
        return self.sampled or any(self.feedthrough.values())

    @property
    def can_get_and_set_state(self) -> bool:
        """An FMU that saves and restores its state (fmi2Get/SetFMUstate): a step can be redone."""
        return self.kind == "fmu" and bool(getattr(self.fmi.coSimulation, "canGetAndSetFMUstate", False))

    def default_recorded(self) -> list[str]:
        """What is recorded when a scenario does not say: every input and output, and for blocks
        also their locals (a block's internal signals are cheap to read and what one wants to see)."""
        kinds = ("input", "output", "local") if self.kind == "block" else ("input", "output")
        return [name for name, spec in self.variables.items() if spec.causality in kinds]


_FMU_CACHE: dict[tuple, ModelDescription] = {}


def read_fmu(path: str | Path) -> ModelDescription:
    """The description of an FMI 2.0 Co-Simulation FMU, read from its modelDescription.xml."""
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
    try:
        md = read_model_description(str(path))
    except Exception as exc:  # not a zip, no modelDescription.xml, invalid XML, ...
        raise DescriptionError(f"cannot read the model description of {path}: {exc}") from exc
    if md.coSimulation is None:
        raise DescriptionError(f"{path}: not a Co-Simulation FMU (no <CoSimulation> element)")
    if md.fmiVersion != "2.0":
        raise DescriptionError(f"{path}: FMI {md.fmiVersion}; cosim runs FMI 2.0 Co-Simulation FMUs")
    variables = {
        v.name: VariableSpec(
            name=v.name, causality=v.causality, type=v.type,
            unit=(v.unit or (v.declaredType.unit if v.declaredType is not None else None) or "1"),
            description=v.description or "", variability=v.variability, start=_as_float(v.start),
            min=_as_float(v.min), max=_as_float(v.max))
        for v in md.modelVariables
    }
    feedthrough = {}
    inputs = [v.name for v in md.modelVariables if v.causality == "input"]
    for unknown in md.outputs:
        deps = unknown.dependencies
        # no dependencies attribute means "depends on everything" (FMI 2.0, 2.2.8)
        feedthrough[unknown.variable.name] = tuple(
            d.name for d in deps if d.causality == "input") if deps is not None else tuple(inputs)
    description = ModelDescription(name=md.coSimulation.modelIdentifier, kind="fmu", variables=variables,
                                   feedthrough=feedthrough, description=md.description or "", path=path, fmi=md)
    _FMU_CACHE[key] = description
    return description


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
