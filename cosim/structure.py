"""The system structure: a scenario file read into a validated description of the co-simulation —
components with their model descriptions, connections, settings, events, the reference profile,
recording, output and analysis — with no FMU extracted or instantiated (libcosim's
``system_structure`` is the model).

Every check a user can fail happens here, once: :func:`load` raises a
:class:`~cosim.checks.ScenarioError` naming the file, the key path, the line and what was expected
(an unknown name with the nearest valid one). An :class:`~cosim.master.Execution` is built from a
valid structure and checks nothing again. From Python::

    structure = cosim.load("scenarios/default.toml", {"simulation.stop": 1.0})
    structure.components["spring"].model.variables     # VariableSpec rows
    structure.variables()                               # one DataFrame of every variable
    structure.connections, structure.events, structure.settings, structure.recorded

The file format is documented in the README ("Scenario files").
"""

from __future__ import annotations

import fnmatch
import math
import warnings
from dataclasses import replace
from pathlib import Path

from .checks import Checker, connection_problem, join, named_tables, nearest, value_problem
from .descriptions import NUMERIC_KINDS, DescriptionError, ModelDescription, VariableSpec, describe_block, read_fmu
from .dependencies import feedthrough_plan, stepping_order
from .scenario import Scenario, ScenarioWarning, fmu_file, read
from .system import (AnalysisSpec, Bound, ComponentSpec, Connection, Event, OutputSpec,  # noqa: F401 (re-exported)
                     Settings, SystemStructure)

TOP_KEYS = {"title", "description", "connections", "simulation", "components", "reference", "events",
            "record", "output", "analysis", "bounds", "ssp"}
SIMULATION_KEYS = {"start", "stop", "step", "algorithm", "extrapolation", "order", "feedthrough", "kernel"}
FEEDTHROUGH = ("evaluate", "delayed")  # FMUs' direct feed-through evaluated at communication points, or not
COMPONENT_KEYS = {"fmu", "block", "parameters", "step_multiple"}
EVENT_KEYS = {"time", "when", "delay", "locate", "set", "value"}
RECORD_KEYS = {"variables", "decimation", "sample_period"}
TIME_RESOLUTION = 1e3  # a macro step spans at least this many float64 spacings of the run's times
OUTPUT_KEYS = {"folder", "format"}
ANALYSIS_KEYS = {"kind", "signals"}
ALGORITHMS = ("jacobi", "gauss-seidel")
FORMATS = ("parquet", "csv")
KERNELS = ("auto", "compiled", "python")  # Settings.kernel
REFERENCE_COMPONENT = "reference"


def whole_steps(period: float, step: float) -> int | None:
    """`period` [s] as a whole number (at least 1) of macro steps of `step` [s]; None when it is not one."""
    steps = round(period / step)
    return steps if steps >= 1 and abs(steps * step - period) <= 1e-9 * period else None


# ---- loading -------------------------------------------------------------------------------------


def load(source: str | Path | dict | Scenario, overrides: dict | None = None) -> SystemStructure:
    """Read and check a scenario; no FMU is instantiated (plant FMUs are built when their
    sources changed). Warnings (unconnected inputs, events that never happen) are issued as
    ScenarioWarning and kept in `.warnings`."""
    scenario = read(source, overrides)
    return _Loader(scenario).structure()


class _Loader:
    def __init__(self, scenario: Scenario):
        self.scenario = scenario
        self.check = scenario.checker()
        self.problems: list[str] = []
        self.notes: list[str] = []  # facts worth keeping with the results (e.g. unit checks skipped)

    def warn(self, message: str) -> None:
        self.problems.append(message)
        warnings.warn(message, ScenarioWarning, stacklevel=4)

    def structure(self) -> SystemStructure:
        check, data = self.check, self.scenario.data
        check.table(data, "", "a scenario", TOP_KEYS)
        for key in ("title", "description"):
            if key in data:
                check.string(data[key], key, "a quoted string")
        components = self.components(data)
        settings, n_steps = self.settings(data.get("simulation", {}), components)
        self.check_step_multiples(components, n_steps)
        self.check_sample_periods(components, settings)
        if REFERENCE_COMPONENT in components and "reference" in data:
            self.check_profile(components[REFERENCE_COMPONENT], settings)
        connections, driven = self.connections(data, components)
        for comp in components.values():
            for var, spec in comp.variables.items():
                ref = f"{comp.name}.{var}"
                if spec.causality == "input" and ref not in driven and var not in comp.start_values:
                    self.warn(f"input {ref} is not connected: it keeps its start value {spec.start}")
        events = self.events(data.get("events", []), components, driven, settings)
        recorded, decimation = self.recording(data.get("record", {}), components, settings, n_steps)
        # a condition reads recorded values: what a condition reads is recorded
        recorded += [ref for ev in events if ev.condition is not None for ref in ev.condition.references
                     if ref not in recorded]
        recorded = list(dict.fromkeys(recorded))
        settings = replace(settings, decimation=decimation,
                           step_multiples={c.name: c.step_multiple for c in components.values()})
        output = self.output(data.get("output", {}))
        try:
            ft_order, loops = feedthrough_plan(list(components.values()), connections)
        except ValueError as exc:  # an algebraic loop that cannot be iterated, named by its cycle
            if settings.feedthrough == "evaluate":
                raise check.error("connections", str(exc)) from exc
            ft_order, loops = [], []
        if settings.feedthrough == "delayed":  # libcosim's: outputs read after the step, loops one step late
            ft_order, loops = [name for name in ft_order if components[name].kind == "block"], []
        order = self.order(data.get("simulation", {}), settings, components, connections, loops)
        structure = SystemStructure(
            scenario=self.scenario, components=components, connections=connections, settings=settings,
            n_steps=n_steps, events=events, recorded=recorded, output=output,
            analysis=AnalysisSpec(), feedthrough_order=ft_order, order=order, warnings=self.problems,
            algebraic_loops=loops, notes=self.notes, bounds=self.bounds(data.get("bounds", {}), components, recorded,
                                                                        connections))
        structure.analysis = self.analysis(data.get("analysis", {}), structure)
        unrecorded = [f"{name} ({ref})" for name, ref in structure.analysis.signals.items() if ref not in recorded
                      and structure.variable(ref).causality != "parameter"]
        if unrecorded:
            self.warn(f"the '{structure.analysis.kind}' analysis reads signals that are not recorded: "
                      f"{', '.join(unrecorded)}; the metrics and figures that need them are left out")
        return structure

    # -- [simulation]

    def settings(self, sim, components) -> tuple[Settings, int]:
        """[simulation]; where it is silent, the FMUs' DefaultExperiment: the first FMU's start and
        stop (in declaration order), the smallest of their step sizes."""
        check = self.check
        check.table(sim, "simulation", "[simulation]", SIMULATION_KEYS)
        values = {}
        for key, attribute, pick in (("start", "start", "first"), ("stop", "stop", "first"), ("step", "step", "min")):
            if key in sim:
                values[key] = check.number(sim[key], f"simulation.{key}", positive=key == "step")
                continue
            offers = [(getattr(c.model.default_experiment, attribute), c.name) for c in components.values()
                      if c.kind == "fmu" and getattr(c.model.default_experiment, attribute) is not None]
            if not offers:
                if key == "start":
                    values[key] = 0.0
                    continue
                raise check.error(f"simulation.{key}", f"missing; [simulation] needs '{key}' [s] (no FMU of the "
                                  "scenario gives it in a DefaultExperiment)", line_key="simulation")
            value, source = min(offers) if pick == "min" else offers[0]
            if key == "step" and not value > 0:
                raise check.error("simulation.step", f"{source}'s DefaultExperiment stepSize {value} is not positive; "
                                  "give [simulation] step", line_key="simulation")
            values[key] = float(value)
            self.notes.append(f"simulation.{key} = {value:g} s from the DefaultExperiment of {source}")
        start, stop, step = values["start"], values["stop"], values["step"]
        if stop <= start:
            raise check.error("simulation.stop", f"stop ({stop}) must be after start ({start})")
        latest = max(abs(start), abs(stop))
        if step < TIME_RESOLUTION * math.ulp(latest):  # t0 + k H would not tell the steps apart
            raise check.error("simulation.step", f"a macro step of {step:g} s is too short for times up to "
                              f"{latest:g} s, where float64 times lie {math.ulp(latest):g} s apart: the step must span "
                              f"at least {TIME_RESOLUTION:g} of those (shorten the run or lengthen the step)")
        n_steps = round((stop - start) / step)
        if n_steps < 1 or abs(n_steps * step - (stop - start)) > 1e-9 * max(1, n_steps) * step:
            raise check.error("simulation.stop", f"stop - start = {stop - start:g} s must be a whole number of "
                              f"macro steps of {step:g} s")
        algorithm = check.choice(sim.get("algorithm", "gauss-seidel"), ALGORITHMS, "simulation.algorithm")
        extrapolation = sim.get("extrapolation", 0)
        if extrapolation not in (0, 1, 2) or type(extrapolation) is not int:  # not 1.0, not true
            raise check.error("simulation.extrapolation", f"expected 0 (hold), 1 (linear) or 2 (quadratic), got "
                              f"{extrapolation!r}")
        feedthrough = check.choice(sim.get("feedthrough", "evaluate"), FEEDTHROUGH, "simulation.feedthrough")
        self.extrapolation = int(extrapolation)
        if feedthrough == "evaluate":
            for comp in components.values():
                if comp.kind == "fmu" and comp.model.fmi_version == "3.0" and any(comp.feedthrough.values()):
                    self.warn(f"{comp.name} (FMI 3.0) feeds inputs through to outputs: cosim reads them after "
                              "setting the inputs in Step Mode, which FMI 3.0 does not promise to answer; an FMU "
                              "that refuses it needs [simulation] feedthrough = \"delayed\"")
        return Settings(start=float(start), stop=float(stop), step=float(step), algorithm=algorithm,
                        extrapolation=int(extrapolation), feedthrough=feedthrough,
                        kernel=check.choice(sim.get("kernel", "auto"), KERNELS, "simulation.kernel")), int(n_steps)

    def order(self, sim, settings, components, connections, loops) -> list[str]:
        if settings.algorithm != "gauss-seidel":
            return list(components)
        order = sim.get("order")
        if order is None:
            return stepping_order(list(components.values()), connections, loops)
        if not isinstance(order, list) or sorted(map(str, order)) != sorted(components) or len(set(order)) != len(order):
            raise self.check.error("simulation.order", f"must list every component once: {sorted(components)}")
        return list(order)

    # -- [components.*] and [reference]

    def components(self, data) -> dict[str, ComponentSpec]:
        check = self.check
        specs = data.get("components")
        if not specs:
            raise check.error("components", "no components: add [components.NAME] tables with fmu or block")
        check.table(specs, "components", "[components]")
        components: dict[str, ComponentSpec] = {}
        for name, spec in specs.items():
            key = join("components", name)
            check.table(spec, key, f"component '{name}'", COMPONENT_KEYS)
            if ("fmu" in spec) == ("block" in spec):
                raise check.error(key, "give exactly one of 'fmu' (a model of the project, or an .fmu path) and "
                                  "'block' (a Python block)")
            if name == REFERENCE_COMPONENT and "reference" in data:
                raise check.error(key, f"the name '{name}' is taken by the [reference] profile")
            model = self.fmu(name, spec["fmu"]) if "fmu" in spec else self.block(name, spec["block"])
            multiple = check.number(spec.get("step_multiple", 1), f"{key}.step_multiple", positive=True, integer=True)
            if multiple > 1:
                if model.kind == "block":
                    raise check.error(f"{key}.step_multiple", "a Python block is sampled: give it a sample_period "
                                      "(a multiple of the macro step) instead of a step_multiple")
                if model.evaluates_at_communication_points:
                    raise check.error(f"{key}.step_multiple", f"{name} feeds inputs through to outputs directly, so "
                                      "it is evaluated at every communication point: it cannot step only every "
                                      f"{multiple}th macro step")
            params = check.table(spec.get("parameters", {}), f"{key}.parameters", "parameters")
            values = {}
            for var, value in params.items():
                pkey = f"{key}.parameters.{var}"
                if var not in model.variables:
                    settable = [v for v, s in model.variables.items() if s.settable]
                    raise check.error(pkey, f"{name} has no parameter '{var}'{nearest(var, settable)}")
                values[var] = self.value(name, model.variables[var], value, pkey)
            components[name] = ComponentSpec(name, model, values, int(multiple))
        reference = data.get("reference")
        if reference is not None:
            components[REFERENCE_COMPONENT] = self.reference(reference, components)
        self.capabilities(components)
        return components

    def capabilities(self, components) -> None:
        """The FMUs' capability flags that decide whether the scenario can run at all."""
        by_file: dict = {}
        for comp in components.values():
            if comp.kind == "fmu":
                by_file.setdefault(comp.model.path, []).append(comp.name)
        for path, names in by_file.items():
            flags = components[names[0]].model.fmi.coSimulation
            if len(names) > 1 and flags.canBeInstantiatedOnlyOncePerProcess:
                raise self.check.error(f"components.{names[1]}.fmu", f"{path.name} can be instantiated only once per "
                                       f"process (canBeInstantiatedOnlyOncePerProcess), and {names} use it")
            if flags.needsExecutionTool:
                raise self.check.error(f"components.{names[0]}.fmu", f"{path.name} needs its execution tool "
                                       "(needsExecutionTool): it is a tool coupling, not a self-contained FMU")

    def check_step_multiples(self, components, n_steps: int) -> None:
        for comp in components.values():
            if n_steps % comp.step_multiple:
                raise self.check.error(f"components.{comp.name}.step_multiple", f"the run has {n_steps} macro steps, "
                                       f"not a whole number of {comp.name}'s steps of {comp.step_multiple}: its last "
                                       "step would end after the stop time")

    def check_sample_periods(self, components, settings: Settings) -> None:
        """A block is sampled on the macro-step grid: its sample_period [s] is 0 (every macro step) or a
        whole number of macro steps."""
        for comp in components.values():
            spec = comp.variables.get("sample_period")
            if comp.kind != "block" or spec is None:
                continue
            period = comp.start_values.get("sample_period", spec.start) or 0.0
            if period and whole_steps(period, settings.step) is None:
                raise self.check.error(f"components.{comp.name}.parameters.sample_period",
                                       f"{period:g} s is not a whole number of macro steps of {settings.step:g} s "
                                       "(0 samples every macro step)")

    def check_profile(self, source: ComponentSpec, settings: Settings) -> None:
        """The reference profile stays finite over the run (a ramp's slope times the run's length may
        not): its kinds are linear or held between their points, so the run's ends decide."""
        for time in (settings.start, settings.stop):
            value = source.profile(time)
            if not math.isfinite(value):
                raise self.check.error("reference", f"the profile reaches {value} at t = {time:g} s: its values "
                                       "must stay finite over the run", line_key="reference")

    def fmu(self, name: str, spec) -> ModelDescription:
        check, key = self.check, f"components.{name}.fmu"
        try:
            path = fmu_file(self.scenario, spec)
        except ValueError as exc:
            raise check.error(key, str(exc)) from exc
        try:
            return read_fmu(path)
        except DescriptionError as exc:
            raise check.error(key, f"cannot load FMU {path}: {exc}") from exc

    def block(self, name: str, ref) -> ModelDescription:
        from .blocks import PythonBlock, find_block

        check, key = self.check, f"components.{name}.block"
        if isinstance(ref, str) and ":" in ref:  # a user's block: "package.module:ClassName"
            import importlib

            module_name, _, class_name = ref.partition(":")
            try:
                module = importlib.import_module(module_name)
            except ImportError as exc:
                raise check.error(key, f"cannot import module '{module_name}': {exc}") from exc
            cls = getattr(module, class_name, None)
            if not (isinstance(cls, type) and issubclass(cls, PythonBlock)):
                raise check.error(key, f"'{class_name}' in {module_name} is not a cosim.blocks.PythonBlock subclass")
            return describe_block(cls, ref)
        cls, known = find_block(ref)
        if cls is None:
            raise check.error(key, f"unknown block {ref!r}{nearest(str(ref), known)}; the blocks are {sorted(known)}")
        return describe_block(cls, ref)

    def reference(self, reference, components) -> ComponentSpec:
        from .blocks import ProfileSource
        from .profiles import ProfileError, make_profile

        check = self.check
        if not isinstance(reference, dict) or "target" not in reference:
            raise check.error("reference.target", "[reference] needs 'target' = 'component.input' and a 'kind'",
                              line_key="reference")
        target_comp, target_var = self.variable(components, reference["target"], "reference.target")
        try:
            profile = make_profile(reference, self.scenario.locate)
        except ProfileError as exc:
            raise check.error(f"reference.{exc.key}", str(exc)) from exc
        model = describe_block(ProfileSource, "reference")
        unit = target_comp.variables[target_var].unit  # the profile is in the unit of the input it drives
        model = replace(model, variables={**model.variables, "value": replace(model.variables["value"], unit=unit)})
        return ComponentSpec(REFERENCE_COMPONENT, model, {}, 1, profile)

    def value(self, component: str, spec: VariableSpec, value, key: str):
        """A start or event value of the variable's type, inside its declared range."""
        problem = value_problem(spec, f"{component}.{spec.name}", value)
        if problem:
            raise self.check.error(key, problem)
        if spec.kind == "enumeration" and isinstance(value, str):  # an item's name: its value
            return dict(spec.items)[value]
        return value

    def variable(self, components, ref, key: str, needle=None, line_key=None, check=None) -> tuple[ComponentSpec, str]:
        """Split 'component.variable' and check both exist (errors by `check`, default the file's)."""
        check = check or self.check
        if not isinstance(ref, str) or "." not in ref:
            raise check.error(key, f"expected 'component.variable', got {ref!r}", needle, line_key)
        name, var = ref.split(".", 1)
        if name not in components:
            raise check.error(key, f"unknown component '{name}'{nearest(name, components)}; the components are "
                              f"{sorted(components)}", needle, line_key)
        comp = components[name]
        if var not in comp.variables:
            raise check.error(key, f"{name} has no variable '{var}'{nearest(var, comp.variables)}", needle, line_key)
        return comp, var

    # -- connections

    def connections(self, data, components) -> tuple[list[Connection], dict[str, str]]:
        check = self.check
        items = data.get("connections", [])
        if not isinstance(items, list):
            raise check.error("connections", "expected a list of 'a.out -> b.in' strings")
        texts = [(f"connections[{k}]", text) for k, text in enumerate(items)]
        if REFERENCE_COMPONENT in components and "reference" in data:
            texts.append(("reference.target", f"{REFERENCE_COMPONENT}.value -> {data['reference']['target']}"))
        connections: list[Connection] = []
        driven: dict[str, str] = {}
        for key, text in texts:
            in_list = key.startswith("connections")
            needle = text if in_list and isinstance(text, str) else None
            line_key = "connections" if in_list else None
            if not isinstance(text, str) or text.count("->") != 1:
                raise check.error(key, f"expected 'component.output -> component.input', got {text!r}", needle,
                                  line_key)
            left, right = (part.strip() for part in text.split("->"))
            src_comp, src_var = self.variable(components, left, key, needle, line_key)
            dst_comp, dst_var = self.variable(components, right, key, needle, line_key)
            src, dst = src_comp.variables[src_var], dst_comp.variables[dst_var]
            if src.causality != "output":
                raise check.error(key, f"{left} is a {src.causality}, not an output", needle, line_key)
            if dst.causality != "input":
                raise check.error(key, f"{right} is a {dst.causality}, not an input", needle, line_key)
            problem = connection_problem(left, src, right, dst, {**src_comp.model.units, **dst_comp.model.units})
            if problem:
                raise check.error(key, problem, needle, line_key)
            if src.kind == "real" and "" in (src.unit, dst.unit):
                unitless = " and ".join(ref for ref, spec in ((left, src), (right, dst)) if not spec.unit)
                self.notes.append(f"{left} -> {right}: units not checked ({unitless} declares no unit)")
            if right in driven:
                raise check.error(key, f"input {right} is driven twice: by {driven[right]} and by {left}", needle,
                                  line_key)
            if dst_var in dst_comp.start_values:
                raise check.error(f"components.{dst_comp.name}.parameters.{dst_var}",
                                  f"input {right} is connected (from {left}); it cannot also be given a value")
            driven[right] = left
            connections.append(Connection(src_comp.name, src_var, dst_comp.name, dst_var))
        return connections, driven

    # -- [[events]]

    def events(self, items, components, driven, settings: Settings) -> list[Event]:
        check = self.check
        if not isinstance(items, list):
            raise check.error("events", "expected [[events]] tables")
        events = []
        for k, ev in enumerate(items):
            key = f"events[{k}]"
            check.table(ev, key, "an event", EVENT_KEYS)
            check.require(ev, ("set", "value"), key, "an event")
            if ("time" in ev) == ("when" in ev):
                raise check.error(key, "an event needs either 'time' (a scheduled event) or 'when' (a condition "
                                  "over variables, e.g. when = \"mass.x < 0\"), not both", line_key=key)
            comp, var = self.variable(components, ev["set"], f"{key}.set")
            spec, ref = comp.variables[var], f"{comp.name}.{var}"
            free_input = spec.causality == "input" and ref not in driven
            if not (spec.tunable or free_input):
                raise check.error(f"{key}.set", f"{ref} is not a tunable parameter or an unconnected input (it is "
                                  f"a {spec.variability} {spec.causality}"
                                  f"{', connected from ' + driven[ref] if ref in driven else ''})")
            value = self.value(comp.name, spec, ev["value"], f"{key}.value")
            value = float(value) if spec.kind == "real" else value  # a bool, an integer, a str as given
            if "when" in ev:
                events.append(self.condition_event(ev, key, components, comp.name, var, value))
                continue
            if "delay" in ev:
                raise check.error(f"{key}.delay", "'delay' belongs to a condition event ('when'); a scheduled "
                                  "event happens at its 'time'")
            time = check.number(ev["time"], f"{key}.time")
            if not settings.start <= time <= settings.stop:  # e.g. a run shortened by an override
                self.warn(f"{key} at t = {time} s lies outside [{settings.start}, {settings.stop}] s: it never happens")
                continue
            step = round((time - settings.start) / settings.step)
            if abs(settings.start + step * settings.step - time) > 1e-9 * max(1.0, abs(time)):
                raise check.error(f"{key}.time", f"t = {time} s is not on a macro-step boundary (a multiple of the "
                                  f"step {settings.step} s after the start)")
            events.append(Event(float(time), comp.name, var, value, int(step)))
        # scheduled events by step (stable: declaration order within a step); condition events after them
        events.sort(key=lambda ev: (ev.condition is not None, ev.step))
        return events

    def condition_event(self, ev, key, components, name, var, value) -> Event:
        """A [[events]] table with 'when': its condition checked against the components' variables."""
        from .conditions import ConditionError, parse

        check = self.check
        try:
            condition = parse(ev["when"])
        except ConditionError as exc:
            raise check.error(f"{key}.when", str(exc)) from None
        for ref in condition.references:
            self.variable(components, ref, f"{key}.when", needle=ref)
            spec = components[ref.split(".", 1)[0]].variables[ref.split(".", 1)[1]]
            if spec.kind not in NUMERIC_KINDS:
                raise check.error(f"{key}.when", f"{ref} is a {spec.type}, not a number: a condition compares numbers")
        delay = check.number(ev.get("delay", 0.0), f"{key}.delay", minimum=0.0)
        locate = check.boolean(ev.get("locate", False), f"{key}.locate")
        if locate:
            self.check_locatable(key, components, delay)
        return Event(math.nan, name, var, value, -1, condition=condition, delay=float(delay), locate=locate)

    def check_locatable(self, key: str, components, delay: float) -> None:
        from .conditions import locate_problems

        why = locate_problems(components.values(), delay, self.extrapolation)
        if why:
            raise self.check.error(f"{key}.locate", "cannot locate the condition inside a macro step: "
                                   + "; ".join(why) + " (without 'locate' it is applied at the boundary where "
                                   "it first holds)")

    # -- [record], [output], [analysis]

    def recording(self, record, components, settings: Settings, n_steps: int) -> tuple[list[str], int]:
        check = self.check
        check.table(record, "record", "[record]", RECORD_KEYS)
        if "sample_period" in record:  # [s]: the decimation as a time
            if "decimation" in record:
                raise check.error("record.sample_period", "give either 'decimation' (every n-th macro step) or "
                                  "'sample_period' [s], not both")
            period = check.number(record["sample_period"], "record.sample_period", positive=True)
            decimation = whole_steps(period, settings.step)
            if decimation is None:
                raise check.error("record.sample_period", f"{period:g} s is not a whole number of macro steps of "
                                  f"{settings.step:g} s")
        else:
            decimation = check.number(record.get("decimation", 1), "record.decimation", positive=True, integer=True)
        if decimation > n_steps:
            self.warn(f"[record]: a decimation of {decimation} macro steps exceeds the run's {n_steps}: only the "
                      "first row is recorded")
        if "variables" not in record:
            return [f"{c.name}.{v}" for c in components.values() for v in c.model.default_recorded()], int(decimation)
        patterns = record["variables"]
        if not isinstance(patterns, list):
            raise check.error("record.variables", f"expected a list of 'component.variable' patterns, got {patterns!r}")
        everything = [f"{c.name}.{v}" for c in components.values() for v, s in c.variables.items()
                      if s.kind != "clock"]
        recorded: list[str] = []
        for k, pattern in enumerate(patterns):
            # an exact name first: an FMI 3.0 array element's brackets are no character class
            matches = ([pattern] if pattern in everything else fnmatch.filter(everything, pattern)) \
                if isinstance(pattern, str) else []
            if not matches:
                raise check.error(f"record.variables[{k}]", f"{pattern!r} matches no variable"
                                  f"{nearest(str(pattern), everything)}",
                                  f'"{pattern}"' if isinstance(pattern, str) else None, line_key="record.variables")
            recorded += [m for m in matches if m not in recorded]
        return recorded, int(decimation)

    def output(self, output) -> OutputSpec:
        check = self.check
        check.table(output, "output", "[output]", OUTPUT_KEYS)
        fmt = output.get("format", "parquet")
        if fmt not in FORMATS:
            raise check.error("output.format", f"expected 'parquet' or 'csv', got {fmt!r}")
        folder = output.get("folder")
        if folder is not None and not (isinstance(folder, str) and folder.strip()):
            raise check.error("output.folder", f"expected a folder path, got {folder!r}")
        return OutputSpec(Path(folder) if folder is not None else None, fmt)

    def analysis(self, table, structure: SystemStructure) -> AnalysisSpec:
        from .analysis import find_analysis

        check = self.check
        check.table(table, "analysis", "[analysis]", ANALYSIS_KEYS)
        kind = table.get("kind", "generic")
        cls, known = find_analysis(kind)
        if cls is None:
            raise check.error("analysis.kind", f"unknown analysis {kind!r}{nearest(str(kind), known)}; the analyses "
                              f"are {sorted(known)}")
        given = check.table(table.get("signals", {}), "analysis.signals", f"the signals of the '{kind}' analysis",
                            set(cls.SIGNALS))
        signals = {}
        for name, signal in cls.SIGNALS.items():
            key = f"analysis.signals.{name}"
            if name in given:
                comp, var = self.variable(structure.components, given[name], key)
                signals[name] = f"{comp.name}.{var}"
            else:  # the analysis's default, where the structure has it
                for ref in signal.defaults:
                    name_, _, var = ref.partition(".")
                    if name_ in structure.components and var in structure.components[name_].variables:
                        signals[name] = ref
                        break
        missing = [name for name, signal in cls.SIGNALS.items() if signal.required and name not in signals]
        if missing:
            raise check.error("analysis.signals", f"the '{kind}' analysis needs the signals {missing} "
                              f"('component.variable'); the defaults {[cls.SIGNALS[m].defaults for m in missing]} "
                              "are not in this scenario", line_key="analysis")
        return AnalysisSpec(kind, signals)

    # -- [bounds]

    def bounds(self, table, components, recorded, connections) -> dict[str, Bound]:
        """The plausibility bounds: every FMU output (Real or integer) that declares a min or max, and the
        scenario's [bounds], 'component.variable' = { min = ..., max = ... } (either optional); where both
        bound a variable, the tighter of each side holds (an output outside its declared range is wrong
        whatever the scenario says)."""
        bounds: dict[str, Bound] = {ref: bound for comp in components.values()
                                    for ref, bound in comp.declared_bounds().items()}
        self.check.table(table, "bounds", "[bounds]: 'component.variable' = { min = ..., max = ... }")
        written = named_tables(self.scenario.original.get("bounds", {}))
        read = set(recorded) | {f"{c.source}.{c.source_var}" for c in connections}  # what a run sees
        for ref, entry in named_tables(table).items():
            key, in_file = join("bounds", ref), written.get(ref) == entry
            check = self.check if in_file else Checker(self.scenario.path, "")  # an override has no line
            comp, var = self.variable(components, ref, key, needle=ref, check=check)
            spec, ref = comp.variables[var], f"{comp.name}.{var}"
            if spec.kind not in Bound.KINDS:
                raise check.error(key, f"{ref} is a {spec.type}: a bound is for a Real or integer variable", ref)
            if spec.causality not in ("output", "local", "input"):
                raise check.error(key, f"{ref} is a {spec.causality}: its value is range-checked where it is set; "
                                  "a bound is for an output, local or input, which change during the run", ref)
            low, high = check.interval(entry, key, "a bound", needle=ref)
            origin = (f"set by the override of bounds.{ref}" if not in_file else
                      f"set in {self.scenario.path} [bounds], line {check.line(key, ref)}" if self.scenario.path
                      else "set in the scenario's [bounds]")
            declared = bounds.get(ref)
            if declared is not None:
                if low > declared.high or high < declared.low:
                    raise check.error(key, f"[{low:g}, {high:g}] does not overlap the range {declared}", ref)
                sides = [origin if mine else declared.origin for mine in (low >= declared.low, high <= declared.high)]
                low, high = max(low, declared.low), min(high, declared.high)
                origin = "; ".join(dict.fromkeys(sides))
            bounds[ref] = Bound(low, high, origin)
            if ref not in read:
                self.warn(f"bounds.{ref}: {ref} is neither recorded nor a connected output, so no run reads it: "
                          "its bound is not checked (record it)")
        return bounds

