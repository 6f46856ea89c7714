"""Sweep specs and their designs: which runs a sweep consists of, checked against the scenario's
system structure without instantiating any FMU.

A spec names a scenario, a design over any 'component.parameter' (or 'simulation.key'), optional
variants, links and overrides (the format: :mod:`cosim.sweep`). :func:`load_spec` checks every key
and value — every name against the structure, every design point's values against the declared
types and ranges — so that a spec that loads runs without a mistake of the user's own.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..checks import Checker, ScenarioError, flatten, flatten_overrides, join, nearest, read_toml
from ..scenario import referenced_files

SPEC_KEYS = {"title", "description", "scenario", "design", "parameters", "links", "overrides", "variants", "output"}
DESIGN_KEYS = {"kind", "replicates", "seed", "draw_seed", "n", "seed_parameter"}
KINDS = ("grid", "list", "random", "lhs")
DISTRIBUTIONS = ("uniform", "loguniform", "normal")
PARAMETER_KEYS = {"grid": {"min", "max", "steps", "values", "log", "integer"},
                  "list": {"values"},
                  "random": {"min", "max", "values", "log", "integer", "distribution", "mean", "std", "plus"},
                  "lhs": {"min", "max", "values", "log", "integer"}}
TABLE_MARKERS = {"min", "max", "steps", "values", "log", "integer", "distribution", "mean", "std", "plus"}
OUTPUT_KEYS = {"folder"}


@dataclass
class Run:
    """One co-simulation of the sweep."""

    run_id: str
    index: int  # position in the design order
    point: int  # the design point
    replicate: int
    seed: int
    parameters: dict  # swept parameters (and links) -> value
    overrides: dict  # everything applied to the scenario for this run (variant, spec overrides, parameters)
    variant: str = ""


@dataclass
class SweepSpec:
    path: Path | None
    text: str
    scenario: Path
    kind: str
    parameters: dict  # name -> its table from [parameters]
    replicates: int = 1
    seed: int = 1
    draw_seed: int | None = None  # seeds random and lhs draws; default: seed
    n: int | None = None
    seed_parameter: str | None = None
    links: dict = field(default_factory=dict)
    overrides: dict = field(default_factory=dict)
    variants: dict = field(default_factory=dict)  # name -> overrides; every point runs in every variant
    folder: Path | None = None
    title: str = ""
    units: dict = field(default_factory=dict)  # parameter -> unit
    scenario_hash: str = ""  # the scenario's content: see content_hash
    variable_units: dict = field(default_factory=dict)  # 'component.variable' -> unit, of the scenario
    analysis: dict = field(default_factory=dict)  # kind, key_metrics, outcome of the scenario's analysis

    @property
    def name(self) -> str:
        return self.path.stem if self.path else "sweep"

    def points(self) -> list[dict]:
        """The design points: one dict parameter -> value each, in a fixed order."""
        names = list(self.parameters)
        if not names:
            return [{}]
        if self.kind == "grid":
            axes = [grid_values(self.parameters[name]) for name in names]
            return [dict(zip(names, combo)) for combo in itertools.product(*axes)]
        if self.kind == "list":
            columns = [list(self.parameters[name]["values"]) for name in names]
            return [dict(zip(names, row)) for row in zip(*columns)]
        rng = np.random.default_rng(self.seed if self.draw_seed is None else self.draw_seed)
        if self.kind == "random":  # point by point, parameter by parameter, in declaration order
            points = []
            for _ in range(self.n):
                point: dict = {}
                for name in names:
                    point[name] = draw(self.parameters[name], rng, point)
                points.append(point)
            return points
        from scipy.stats import qmc

        unit = qmc.LatinHypercube(d=len(names), seed=rng).random(self.n)
        return [{name: scale(self.parameters[name], unit[i, j]) for j, name in enumerate(names)}
                for i in range(self.n)]

    def runs(self) -> list[Run]:
        """Every run: each design point x replicate, in every variant (variants innermost, so that
        the runs of one point and seed are next to each other and paired)."""
        runs = []
        variants = list(self.variants.items()) or [("", {})]
        per_seed = self.kind in ("random", "lhs")  # a drawn point is a new case: its own seed
        fingerprint = self.fingerprint()
        index = 0
        for k, point in enumerate(self.points()):
            for r in range(self.replicates):
                seed = self.seed + (k * self.replicates + r if per_seed else r)
                params = dict(point)
                for target, source in self.links.items():
                    params[target] = params[source]
                for variant, variant_overrides in variants:
                    overrides = {**variant_overrides, **self.overrides, **params}
                    if self.seed_parameter and self.seed_parameter not in params:
                        overrides[self.seed_parameter] = seed
                    runs.append(Run(run_id=run_id(fingerprint, point, r, seed, variant, variant_overrides),
                                    index=index, point=k, replicate=r, seed=seed, parameters=params,
                                    overrides=overrides, variant=variant))
                    index += 1
        return runs

    def fingerprint(self) -> str:
        """What every run of the sweep shares, and its run id covers: the scenario's content
        (`scenario_hash`), the overrides, the links and the seed parameter. A folder holds the runs
        of one fingerprint (not of one design: a grid can be refined into the same folder)."""
        digest = hashlib.sha256(self.scenario_hash.encode())
        digest.update(json.dumps([self.overrides, self.links, self.seed_parameter], sort_keys=True,
                                 default=repr).encode())
        return digest.hexdigest()[:16]


def run_id(fingerprint: str, point: dict, replicate: int, seed: int, variant: str = "",
           variant_overrides: dict | None = None) -> str:
    """Stable id of a run, 12 hexadecimal digits: a hash of everything that determines it — the
    sweep's fingerprint (the scenario's content, the spec's overrides, links and seed parameter:
    :meth:`SweepSpec.fingerprint`), the parameter values (repr: exact for floats), the replicate, the
    seed, and the variant with its overrides. Two sweeps that differ in any of these share no id."""
    content = {"f": fingerprint, "p": {k: repr(v) for k, v in sorted(point.items())}, "r": replicate, "s": seed}
    if variant:
        content["v"] = [variant, json.dumps(variant_overrides or {}, sort_keys=True, default=repr)]
    return hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()[:12]


def content_hash(structures) -> str:
    """The scenario's content as the system structures read from it (the base one and each
    variant's) see it: the scenario document's text (of a scenario with ``ssp = ...`` or of an
    archive, with the archive's hash in it), the files inside every FMU the structures use (names,
    sizes and CRC-32s: a rebuild of the same sources, whose archive differs only in its time stamps,
    is the same FMU) and the bytes of a CSV reference profile. Not covered: the code of Python
    blocks (``block = "module:Class"``), which is imported by name."""
    digest = hashlib.sha256()
    texts, fmus, files = set(), set(), set()
    for structure in structures:
        scenario = structure.scenario
        texts.add(scenario.text)
        fmus.update(Path(c.model.path) for c in structure.components.values() if c.kind == "fmu")
        files.update(path for path in referenced_files(scenario).values() if path.suffix != ".fmu")  # a CSV profile
    for text in sorted(texts):
        digest.update(hashlib.sha256(text.encode()).digest())
    for path in sorted(fmus):
        try:
            with zipfile.ZipFile(path) as archive:
                members = sorted((i.filename, i.file_size, i.CRC) for i in archive.infolist())
            digest.update(json.dumps(members).encode())
        except (OSError, zipfile.BadZipFile):  # not an archive (the structure has read it): its path then
            files.add(path)
    for path in sorted(files):
        digest.update(hashlib.sha256(path.read_bytes()).digest() if path.is_file() else str(path).encode())
    return digest.hexdigest()


def _pretty(value: float) -> float:
    return float(f"{value:.12g}")


def grid_values(spec: dict) -> list:
    if "values" in spec:
        return list(spec["values"])
    lo, hi, steps = spec["min"], spec["max"], spec.get("steps", 2)
    values = np.geomspace(lo, hi, steps) if spec.get("log") else np.linspace(lo, hi, steps)
    values = [_pretty(v) for v in values]
    if spec.get("integer") or (isinstance(lo, int) and isinstance(hi, int) and all(v == int(v) for v in values)):
        values = [int(round(v)) for v in values]
    return values


def scale(spec: dict, u: float):
    """The value at the quantile-like position u in [0, 1) of a uniform, log-uniform, integer or
    discrete parameter."""
    if "values" in spec:
        values = list(spec["values"])
        return values[min(int(u * len(values)), len(values) - 1)]
    lo, hi = spec["min"], spec["max"]
    if spec.get("integer"):
        return int(lo + min(int(u * (hi - lo + 1)), hi - lo))
    if spec.get("log") or spec.get("distribution") == "loguniform":
        return float(math.exp(math.log(lo) + u * (math.log(hi) - math.log(lo))))
    return float(lo + u * (hi - lo))


def draw(spec: dict, rng, point: dict):
    """One random draw of a parameter: uniform / log-uniform / discrete from one uniform number,
    normal from one standard normal; `plus` adds the value another parameter of the point took
    (a measurement error on top of a drawn quantity)."""
    if spec.get("distribution") == "normal":
        value = spec.get("mean", 0.0) + spec["std"] * rng.standard_normal()
    else:
        value = scale(spec, rng.random())
    if "plus" in spec:
        value = point[spec["plus"]] + value
    return value


def _is_parameter_table(value) -> bool:
    return not isinstance(value, dict) or bool(set(value) & TABLE_MARKERS)


# ---- reading and checking ------------------------------------------------------------------------


def load_spec(source: str | Path | dict, base_dir: str | Path | None = None) -> SweepSpec:
    """Read and check a sweep spec: a path, TOML text or a dict (relative paths against `base_dir`,
    default: the spec file's folder, else the working directory). Every name and every design
    point is checked against the scenario's system structure (no FMU is instantiated; plant FMUs
    are built when their sources changed)."""
    if isinstance(source, dict):
        data, text, path = copy.deepcopy(source), json.dumps(source, sort_keys=True, default=repr), None
    else:
        data, text, path = read_toml(source, "sweep spec")
    base = Path(base_dir) if base_dir is not None else (path.parent if path else Path.cwd())
    check = Checker(path, text)
    check.table(data, "", "a sweep spec", SPEC_KEYS)
    if "scenario" not in data or not isinstance(data["scenario"], str):
        raise check.error("scenario", "missing: the sweep spec needs scenario = \"file.toml\" (relative to the spec)")
    scenario = Path(data["scenario"])
    scenario = (scenario if scenario.is_absolute() else base / scenario).resolve()
    if not scenario.is_file():
        raise check.error("scenario", f"scenario file {scenario} does not exist", needle="scenario")
    design = check.table(data.get("design", {}), "design", "[design]", DESIGN_KEYS)
    kind = check.choice(design.get("kind", "grid"), KINDS, "design.kind")
    replicates = check.number(design.get("replicates", 1), "design.replicates", integer=True, minimum=1)
    seed = check.number(design.get("seed", 1), "design.seed", integer=True, minimum=0)
    draw_seed = None
    if "draw_seed" in design:
        draw_seed = check.number(design["draw_seed"], "design.draw_seed", integer=True, minimum=0)
    n = None
    if kind in ("random", "lhs"):
        if "n" not in design:
            raise check.error("design.n", f"missing: a {kind} design needs n, the number of points", line_key="design")
        n = check.number(design["n"], "design.n", integer=True, minimum=1)
    elif "n" in design:
        raise check.error("design.n", f"n is the number of points of a random or lhs design; a {kind} design takes "
                          "its points from [parameters]")
    variants = _variants(check, data.get("variants", {}))
    parameters = _parameters(check, data.get("parameters"), kind, allow_empty=bool(variants))
    links = flatten(check.table(data.get("links", {}), "links", "[links]"))
    for target, source_name in links.items():
        key = join("links", target)
        if source_name not in parameters:
            raise check.error(key, f"expected the name of a swept parameter{nearest(str(source_name), parameters)}; "
                              f"the swept parameters are {sorted(parameters)}")
        if target in parameters:
            raise check.error(key, "is swept itself: a parameter is either swept or linked")
    overrides = flatten_overrides(check.table(data.get("overrides", {}), "overrides", "[overrides]"))
    for name, variant in variants.items():  # a key set twice would be decided by precedence, silently
        for key in variant:
            if key in overrides or key in parameters or key in links:
                where = "[overrides]" if key in overrides else "[parameters]" if key in parameters else "[links]"
                raise check.error(join("variants", name), f"sets '{key}', which {where} sets too: give it in one "
                                  "place")
    output = check.table(data.get("output", {}), "output", "[output]", OUTPUT_KEYS)
    folder = Path(check.string(output["folder"], "output.folder", "a folder path")) if "folder" in output else None
    seed_parameter = design.get("seed_parameter")
    if seed_parameter is not None:
        check.string(seed_parameter, "design.seed_parameter", "'component.parameter' (or \"\" for none)")
    spec = SweepSpec(path=path, text=text, scenario=scenario, kind=kind, parameters=parameters, replicates=replicates,
                     seed=seed, draw_seed=draw_seed, n=n, seed_parameter=seed_parameter or None, links=links,
                     overrides=overrides, variants=variants, folder=folder, title=str(data.get("title", "")))
    points = spec.points()
    if kind in ("grid", "list") and len({repr(sorted(p.items())) for p in points}) != len(points):
        raise check.error("parameters", "the design repeats a point: every point must differ (use replicates for "
                          "repeats)")
    check_against_structure(spec, check)
    return spec


def _variants(check: Checker, table) -> dict:
    check.table(table, "variants", "[variants]")
    variants = {}
    for name, overrides in table.items():
        check.table(overrides, join("variants", name), f"variant '{name}' (overrides: \"component.parameter\" = value)")
        variants[str(name)] = flatten_overrides(overrides)
    return variants


def _parameters(check: Checker, raw, kind: str, allow_empty: bool) -> dict:
    if not raw:
        if allow_empty:
            return {}
        raise check.error("parameters", "no parameters: add [parameters] with \"component.parameter\" = { min = ..., "
                          "max = ..., steps = ... } or { values = [...] }")
    check.table(raw, "parameters", "[parameters]")
    parameters = flatten(raw, leaf=_is_parameter_table)
    allowed = PARAMETER_KEYS[kind]
    lengths = {}
    for name, spec in parameters.items():
        key = join("parameters", name)
        if not isinstance(spec, dict):
            raise check.error(key, f"expected a table like {{ min = 1.0, max = 2.0{', steps = 5' if kind == 'grid' else ''} }}"
                              f" or {{ values = [...] }}, got {spec!r}", needle=name)
        for k in spec:
            if k not in allowed:
                raise check.error(join(key, k), f"unknown key{nearest(k, allowed)}; a parameter of a {kind} design "
                                  f"takes {sorted(allowed)}", needle=name)
        if "plus" in spec:
            earlier = list(parameters)[:list(parameters).index(name)]
            if spec["plus"] not in earlier:
                raise check.error(join(key, "plus"), f"expected a parameter declared before this one"
                                  f"{nearest(str(spec['plus']), earlier)}; those are {earlier}", needle=name)
        distribution = spec.get("distribution", "loguniform" if spec.get("log") else "uniform")
        if "distribution" in spec:
            check.choice(spec["distribution"], DISTRIBUTIONS, join(key, "distribution"), "a distribution, one of")
        if distribution == "normal":
            if set(spec) & {"min", "max", "values", "log", "integer"}:
                raise check.error(key, "a normal distribution takes mean and std (and plus), not min/max/values",
                                  needle=name)
            check.number(spec.get("mean", 0.0), join(key, "mean"), needle=name)
            if "std" not in spec:
                raise check.error(join(key, "std"), "missing: a normal distribution needs std", needle=name)
            check.number(spec["std"], join(key, "std"), minimum=0, needle=name)
            continue
        if set(spec) & {"mean", "std"}:
            raise check.error(key, f"mean and std belong to distribution = \"normal\", not to a {distribution} one",
                              needle=name)
        if "values" in spec:
            values = spec["values"]
            if not isinstance(values, list) or not values:
                raise check.error(join(key, "values"), f"expected a non-empty list of values, got {values!r}",
                                  needle=name)
            if set(spec) & {"min", "max", "steps", "log", "distribution"}:
                raise check.error(key, "give either values or min/max, not both", needle=name)
            if kind == "grid" and len(set(map(repr, values))) != len(values):
                raise check.error(join(key, "values"), f"values repeat: {values!r}", needle=name)
            lengths[name] = len(values)
            continue
        if kind == "list":
            raise check.error(join(key, "values"), "missing: a list design gives each parameter's values (point k "
                              "takes the k-th value of each)", needle=name)
        for k in ("min", "max"):
            if k not in spec:
                raise check.error(join(key, k), f"missing: give min and max{', and steps' if kind == 'grid' else ''}, "
                                  "or values", needle=name)
            check.number(spec[k], join(key, k), needle=name)
        if spec["min"] > spec["max"]:
            raise check.error(key, f"min ({spec['min']!r}) is above max ({spec['max']!r})", needle=name)
        if (spec.get("log") or distribution == "loguniform") and spec["min"] <= 0:
            raise check.error(join(key, "min"), f"log spacing needs min > 0, got {spec['min']!r}", needle=name)
        for flag in ("log", "integer"):
            if flag in spec:
                check.boolean(spec[flag], join(key, flag))
        if kind == "grid":
            if "steps" not in spec:
                raise check.error(join(key, "steps"), "missing: a grid parameter needs steps (the number of values "
                                  "from min to max) or values", needle=name)
            check.number(spec["steps"], join(key, "steps"), integer=True, minimum=1, needle=name)
            if spec["steps"] > 1 and spec["min"] == spec["max"]:
                raise check.error(key, "min equals max: the grid's values would repeat", needle=name)
    if kind == "list" and len(set(lengths.values())) > 1:
        raise check.error("parameters", f"a list design needs the same number of values for every parameter, got "
                          f"{lengths}")
    return parameters


def check_against_structure(spec: SweepSpec, check: Checker) -> None:
    """Every name of the spec against the scenario's system structure, and every run's values
    against the variables' declared types and ranges; fills the units and the analysis."""
    from ..analysis import GenericAnalysis, find_analysis
    from ..runner import structure_of
    from ..checks import value_problem
    from ..scenario import SETTING_TABLES

    def load(overrides: dict, key: str):
        try:
            return structure_of(spec.scenario, overrides)
        except ScenarioError as exc:
            raise check.error(key, f"the scenario does not accept it: {exc}") from exc

    base = load(spec.overrides, "overrides")
    structures = {"": base}
    for name, overrides in spec.variants.items():
        structures[name] = load({**overrides, **spec.overrides}, join("variants", name))
    spec.scenario_hash = content_hash(structures.values())  # before any run id

    def variable(name: str, key: str, structure):
        head, _, var = name.partition(".")
        if head in SETTING_TABLES:
            return None
        components = structure.components
        if not var or head not in components:
            raise check.error(key, f"no component '{head}'{nearest(head, components)}; the components are "
                              f"{sorted(components)}", needle=name)
        settable = [v for v, s in components[head].variables.items() if s.settable]
        if var not in settable:
            raise check.error(key, f"{head} has no parameter '{var}'{nearest(var, settable)}", needle=name)
        return components[head].variables[var]

    for structure in structures.values():
        for name in spec.parameters:
            variable(name, join("parameters", name), structure)
        for name in spec.links:
            variable(name, join("links", name), structure)
        if spec.seed_parameter:
            variable(spec.seed_parameter, "design.seed_parameter", structure)
    for name in [*spec.parameters, *spec.links]:
        var = variable(name, "parameters", base)
        spec.units[name] = var.unit if var is not None else ""
    swept_settings = [n for n in [*spec.parameters, *spec.links] if n.partition(".")[0] in SETTING_TABLES]
    checked_settings = set()
    for run in spec.runs():
        structure = structures[run.variant]
        values = {**run.parameters, **({spec.seed_parameter: run.seed} if spec.seed_parameter else {})}
        for name, value in values.items():
            var = variable(name, "parameters", structure)
            if var is not None:
                problem = value_problem(var, name, value)
                if problem:
                    where = f"design point {run.point}" + (f", variant '{run.variant}'" if run.variant else "")
                    key = "design.seed_parameter" if name == spec.seed_parameter and name not in run.parameters \
                        else join("parameters" if name in spec.parameters else "links", name)
                    raise check.error(key, f"{where}: {problem}", needle=name)
        if swept_settings:  # e.g. simulation.stop: the whole structure must accept it
            settings = tuple((n, repr(run.parameters[n])) for n in swept_settings)
            if (run.variant, settings) not in checked_settings:
                checked_settings.add((run.variant, settings))
                load(run.overrides, join("parameters", swept_settings[0]))
    spec.variable_units = base.units
    cls, _ = find_analysis(base.analysis.kind)
    cls = cls or GenericAnalysis
    spec.analysis = {"kind": base.analysis.kind, "key_metrics": list(cls.KEY_METRICS), "outcome": cls.OUTCOME}
