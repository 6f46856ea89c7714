"""The elements of a system structure — components with their model descriptions, connections,
settings, events, output and analysis — and the :class:`SystemStructure` they make up: a validated,
instance-free description of a co-simulation (libcosim's ``system_structure``). :mod:`cosim.structure`
reads a scenario into one; an :class:`~cosim.master.Execution` runs it."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from .dependencies import AlgebraicLoop
from .descriptions import ModelDescription, VariableSpec
from .scenario import Scenario


@dataclass(frozen=True)
class Connection:
    source: str  # component name
    source_var: str
    target: str
    target_var: str

    def __str__(self):
        return f"{self.source}.{self.source_var} -> {self.target}.{self.target_var}"


@dataclass(frozen=True)
class Event:
    """Set `component.variable` to `value` at the boundary `step` (t = start + step H), or — a condition
    event — at the first boundary where `condition` holds (or the first at or past `delay` [s] later)."""

    time: float  # [s]; nan for a condition event
    component: str
    variable: str
    value: object  # a number, bool or str of the variable's type
    step: int = 0
    condition: object = None  # cosim.conditions.Condition
    delay: float = 0.0  # [s]
    locate: bool = False  # a condition event located inside the macro step (rollback and bisection)


@dataclass
class Settings:
    start: float = 0.0  # [s]
    stop: float = 1.0  # [s]
    step: float = 1e-3  # [s] macro step H
    algorithm: str = "gauss-seidel"  # or "jacobi"
    extrapolation: int = 0  # 0, 1 or 2
    # "evaluate": an FMU's direct feed-through is evaluated at each communication point after its new
    # inputs (loops iterated); "delayed": its outputs are read right after its step, as libcosim does
    feedthrough: str = "evaluate"
    step_multiples: dict[str, int] = field(default_factory=dict)
    decimation: int = 1
    # the step kernel: "compiled" (cosim.step_kernel, the C library built on first use), "python" (the
    # master's own loop, the reference), "auto" (compiled where it can be built, else Python)
    kernel: str = "auto"



@dataclass(frozen=True)
class ComponentSpec:
    """One component: a model (FMU or block) under a name, with its start values."""

    name: str
    model: ModelDescription
    start_values: dict = field(default_factory=dict)
    step_multiple: int = 1
    profile: object = None  # the reference profile f(t) of the source component

    @property
    def variables(self) -> dict[str, VariableSpec]:
        return self.model.variables

    @property
    def feedthrough(self) -> dict[str, tuple[str, ...]]:
        return self.model.feedthrough

    @property
    def evaluates_at_communication_points(self) -> bool:
        return self.model.evaluates_at_communication_points

    @property
    def kind(self) -> str:
        return self.model.kind

    def declared_bounds(self) -> dict[str, "Bound"]:
        """'name.output' -> the Bound of every Real or integer output of an FMU that declares a min or max."""
        if self.kind != "fmu":
            return {}
        return {f"{self.name}.{var}": Bound(-math.inf if spec.min is None else spec.min,
                                            math.inf if spec.max is None else spec.max,
                                            f"declared by {self.model.path.name}")
                for var, spec in self.variables.items()
                if spec.causality == "output" and spec.kind in Bound.KINDS
                and (spec.min is not None or spec.max is not None)}


@dataclass(frozen=True)
class Bound:
    """A plausibility bound of one variable: a value outside [low, high] (in the variable's unit) ends a
    run as failed. `origin` says who claims it, e.g. "declared by SpringDamper.fmu" or "set in
    scenarios/x.toml [bounds], line 12"."""

    low: float = -math.inf  # -inf: none
    high: float = math.inf  # +inf: none
    origin: str = ""

    KINDS = ("real", "integer")  # the variable kinds a bound can hold (NaN lies in no bound)

    def __contains__(self, value) -> bool:
        return self.low <= value <= self.high

    def __str__(self):
        return f"[{self.low:g}, {self.high:g}] ({self.origin})"


@dataclass(frozen=True)
class OutputSpec:
    folder: Path | None  # None: results/<scenario name>
    format: str = "parquet"


@dataclass(frozen=True)
class AnalysisSpec:
    """Which metric set and figures a run gets, and the signals they read ('component.variable')."""

    kind: str = "generic"
    signals: dict = field(default_factory=dict)


@dataclass
class SystemStructure:
    """A validated, instance-free co-simulation: see the module docstring."""

    scenario: Scenario
    components: dict[str, ComponentSpec]
    connections: list[Connection]
    settings: Settings
    n_steps: int
    events: list[Event]
    recorded: list[str]
    output: OutputSpec
    analysis: AnalysisSpec
    feedthrough_order: list[str]  # components evaluated at communication points, in dependency order
    order: list[str]  # the stepping order (Gauss-Seidel: derived or given; Jacobi: declaration)
    warnings: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)  # kept in metadata.json: where the settings came from, ...
    algebraic_loops: list[AlgebraicLoop] = field(default_factory=list)  # solved at communication points
    # 'component.variable' -> its plausibility bound: every FMU output (Real or integer) that declares a
    # min or max, and every bound of the scenario's [bounds] table (the tighter where both give one)
    bounds: dict[str, Bound] = field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.scenario.name

    @property
    def title(self) -> str:
        return str(self.scenario.data.get("title", self.scenario.name))

    def variable(self, ref: str) -> VariableSpec:
        name, var = ref.split(".", 1)
        return self.components[name].variables[var]

    @property
    def units(self) -> dict[str, str]:
        return {f"{c.name}.{v}": spec.unit for c in self.components.values() for v, spec in c.variables.items()}

    def start_value(self, ref: str):
        """The value a variable starts with: the scenario's, else the model's start."""
        name, var = ref.split(".", 1)
        comp = self.components[name]
        return comp.start_values.get(var, comp.variables[var].start)

    def value_changes(self, ref: str) -> list[tuple[float, float]]:
        """(time, value) of every event that sets `ref`, in time order."""
        name, var = ref.split(".", 1)
        return [(ev.time, ev.value) for ev in self.events if ev.component == name and ev.variable == var]
    # (a condition event's time is nan: it happens when its condition holds)

    def variables(self):
        """Every variable of every component as a DataFrame (component, variable, causality,
        variability, initial, type, unit, start — the scenario's start value where it gives one —,
        min, max, description)."""
        import pandas as pd

        rows = []
        for comp in self.components.values():
            for name, spec in comp.variables.items():
                rows.append({"component": comp.name, "variable": name, "causality": spec.causality,
                             "variability": spec.variability, "initial": spec.initial, "type": spec.type,
                             "unit": spec.unit,
                             "start": comp.start_values.get(name, spec.start), "min": spec.min, "max": spec.max,
                             "description": spec.description})
        return pd.DataFrame(rows)

    def __repr__(self):
        comps = ", ".join(f"{c.name}={c.model.name}" for c in self.components.values())
        return (f"<SystemStructure {self.name}: {comps}; {len(self.connections)} connections, "
                f"{self.n_steps} steps of {self.settings.step:g} s>")


