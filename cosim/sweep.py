"""`cosim sweep`: parameter sweeps — hundreds to thousands of co-simulations of one scenario over a
design of parameter values, on every core or a Dask cluster, that survive failures and
interruptions and land in one pandas frame.

Sweep spec (TOML, its own file beside the scenarios; a ``[sweep]`` table inside a scenario file is
not supported because scenario files reject unknown top-level tables)::

    title = "Insulation thickness sweep"
    scenario = "full_operation.toml"       # relative to this file

    [design]
    kind = "grid"          # grid | list | random | lhs
    replicates = 3         # runs per design point, each with its own seed
    seed = 1               # run seed = seed + replicate; also seeds random / lhs designs
    # n = 50               # number of points (random, lhs)
    # seed_parameter = "cable.seed"   # set to the run seed; default: the CablePlant's 'seed', "" for none

    [parameters]           # any component.parameter (or simulation.key)
    "cable.insulation_thickness" = { min = 2.5e-3, max = 3.4e-3, steps = 10 }
    # "cable.k_insulation" = { values = [3e4, 5e4, 1e5] }          # grid: explicit values
    # ... = { min = 3e4, max = 1e5, log = true }                    # random / lhs: log-uniform
    # ... = { min = 1, max = 5, steps = 5, integer = true }

    [links]                # set to a swept parameter's value in every run
    "controller.insulation_thickness_measured" = "cable.insulation_thickness"

    [overrides]            # applied to every run
    "cable.unevenness_amplitude" = 0.05

    [output]
    folder = "results/insulation_sweep"   # relative to the working directory, like a scenario's

Designs: ``grid`` — the Cartesian product of each parameter's values (``values`` or ``min``/``max``/
``steps``, evenly spaced, ``log = true`` for geometric); ``list`` — explicit points: every parameter
gives ``values`` of the same length, point k takes the k-th of each; ``random`` — ``n`` points,
uniform (or log-uniform) in ``[min, max]`` or drawn from ``values``; ``lhs`` — ``n`` points of a
Latin hypercube (scipy.stats.qmc) over the same ranges. Every design point is run ``replicates``
times; replicate r has the seed ``seed + r``, written to ``seed_parameter`` (by default the cable's
``seed``: the phase of its unevenness, which matters when ``unevenness_amplitude`` > 0) unless that
parameter is swept itself. With one replicate and seed 1 a run equals a plain ``cosim run``.

Every run has a stable id: a hash of its parameter values, replicate and seed. The folder holds

| file | what |
|---|---|
| ``sweep.json`` | the spec, the scenario's hash, the swept parameters and their units |
| ``summary.jsonl`` | one JSON line per finished run, appended (write + flush + fsync) as runs finish: run_id, index, replicate, seed, the parameters, every metric, status (ok / failed / error), error text, wall_time_s, worker |
| ``runs/<run_id>.parquet`` | the run's frame (also the rows before a failure), written to a temporary name and renamed before its summary line is appended |
| ``summary.csv`` | the summary as a table, rewritten at the end of each session |

A run is finished when its summary line exists. ``resume=True`` (``--resume``) runs only the design's
unfinished runs: nothing finished is recomputed and nothing is lost after Ctrl-C or ``kill -9`` (a
trailing partial line is ignored and cut off before the next append; a frame without its summary
line is recomputed). A run that fails — :class:`~cosim.runner.RunFailed` (status ``failed``, with
the rows before the failure) or a :class:`~cosim.scenario.ScenarioError` or any exception for just
that run (status ``error``) — is recorded with its error text and the others go on.

Executors: ``serial`` (in-process), ``pool`` (a process pool, default all cores), ``dask`` (a Dask
``LocalCluster`` — ``address=None`` or ``"local"`` — or an existing scheduler ``"tcp://host:port"``
or a ``distributed.Client``). Each worker process keeps one :class:`~cosim.scenario.SlaveCache`: its
FMUs are extracted and instantiated once and fmi2Reset between runs. The master is deterministic, so
a run gives bit-identical frames and metrics whichever executor ran it. Workers send the frame back
as Parquet bytes and the parent writes every file, so the workers of a remote cluster need the
package, the FMUs and the scenario files at the same paths but not the output folder.

From Python::

    import cosim.sweep
    result = cosim.sweep("scenarios/insulation_sweep.toml", executor="pool")   # the module is callable
    result.summary            # DataFrame, one row per run, in design order
    result.frame(run_id)      # that run's frame, read from its Parquet file when asked for
"""

from __future__ import annotations

import argparse
import copy
import hashlib
import io
import itertools
import json
import math
import os
import socket
import sys
import time
import types
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from .scenario import ScenarioError, line_of, nearest, read_toml

SPEC_KEYS = {"title", "description", "scenario", "design", "parameters", "links", "overrides", "output"}
DESIGN_KEYS = {"kind", "replicates", "seed", "n", "seed_parameter"}
KINDS = ("grid", "list", "random", "lhs")
PARAMETER_KEYS = {"grid": {"min", "max", "steps", "values", "log", "integer"},
                  "list": {"values"},
                  "random": {"min", "max", "values", "log", "integer"},
                  "lhs": {"min", "max", "values", "log", "integer"}}
OUTPUT_KEYS = {"folder"}
EXECUTORS = ("serial", "pool", "dask")
SUMMARY_FILE, SUMMARY_CSV, MANIFEST_FILE, RUNS_DIR = "summary.jsonl", "summary.csv", "sweep.json", "runs"
FIXED_COLUMNS = ["run_id", "index", "replicate", "seed"]
TAIL_COLUMNS = ["status", "error", "wall_time_s", "worker", "frame_file"]


class SweepError(RuntimeError):
    """The sweep cannot go on as asked (e.g. its folder holds another sweep)."""


# ---- the spec -----------------------------------------------------------------------------------------


@dataclass
class Run:
    """One co-simulation of the sweep."""

    run_id: str
    index: int
    replicate: int
    seed: int
    parameters: dict  # swept parameters (and links) -> value
    overrides: dict  # everything applied to the scenario for this run


@dataclass
class SweepSpec:
    path: Path | None
    text: str
    scenario: Path
    kind: str
    parameters: dict  # name -> its table from [parameters]
    replicates: int = 1
    seed: int = 1
    n: int | None = None
    seed_parameter: str | None = None
    links: dict = field(default_factory=dict)
    overrides: dict = field(default_factory=dict)
    folder: Path | None = None
    title: str = ""
    units: dict = field(default_factory=dict)  # parameter -> unit
    scenario_hash: str = ""

    @property
    def name(self) -> str:
        return self.path.stem if self.path else "sweep"

    def points(self) -> list[dict]:
        """The design points: one dict parameter -> value each, in a fixed order."""
        names = list(self.parameters)
        if self.kind == "grid":
            axes = [_grid_values(self.parameters[name]) for name in names]
            return [dict(zip(names, combo)) for combo in itertools.product(*axes)]
        if self.kind == "list":
            columns = [list(self.parameters[name]["values"]) for name in names]
            return [dict(zip(names, row)) for row in zip(*columns)]
        rng = np.random.default_rng(self.seed)
        if self.kind == "random":
            unit = rng.random((self.n, len(names)))
        else:
            from scipy.stats import qmc

            unit = qmc.LatinHypercube(d=len(names), seed=rng).random(self.n)
        return [{name: _scale(self.parameters[name], unit[i, j]) for j, name in enumerate(names)}
                for i in range(self.n)]

    def runs(self) -> list[Run]:
        runs = []
        for k, point in enumerate(self.points()):
            for r in range(self.replicates):
                seed = self.seed + r
                params = dict(point)
                for target, source in self.links.items():
                    params[target] = params[source]
                overrides = {**self.overrides, **params}
                if self.seed_parameter and self.seed_parameter not in params:
                    overrides[self.seed_parameter] = seed
                runs.append(Run(run_id=run_id(point, r, seed), index=k * self.replicates + r, replicate=r,
                                seed=seed, parameters=params, overrides=overrides))
        return runs

    def fingerprint(self) -> str:
        """What makes two sweeps' runs of the same id the same run: the scenario, the overrides,
        the links and the seed parameter (not the design: a grid can be refined into the same folder)."""
        digest = hashlib.sha256(self.scenario_hash.encode())
        digest.update(json.dumps([self.overrides, self.links, self.seed_parameter], sort_keys=True,
                                 default=repr).encode())
        return digest.hexdigest()[:16]


def run_id(point: dict, replicate: int, seed: int) -> str:
    """Stable id of a run: a hash of its parameter values (repr: exact for floats), replicate and seed."""
    canonical = json.dumps({"p": {k: repr(v) for k, v in sorted(point.items())}, "r": replicate, "s": seed},
                           sort_keys=True)
    return hashlib.sha256(canonical.encode()).hexdigest()[:12]


def _pretty(value: float) -> float:
    return float(f"{value:.12g}")


def _grid_values(spec: dict) -> list:
    if "values" in spec:
        return list(spec["values"])
    lo, hi, steps = spec["min"], spec["max"], spec.get("steps", 2)
    values = np.geomspace(lo, hi, steps) if spec.get("log") else np.linspace(lo, hi, steps)
    values = [_pretty(v) for v in values]
    if spec.get("integer") or (isinstance(lo, int) and isinstance(hi, int) and all(v == int(v) for v in values)):
        values = [int(round(v)) for v in values]
    return values


def _scale(spec: dict, u: float):
    if "values" in spec:
        values = list(spec["values"])
        return values[min(int(u * len(values)), len(values) - 1)]
    lo, hi = spec["min"], spec["max"]
    if spec.get("integer"):
        return int(lo + min(int(u * (hi - lo + 1)), hi - lo))
    if spec.get("log"):
        return float(math.exp(math.log(lo) + u * (math.log(hi) - math.log(lo))))
    return float(lo + u * (hi - lo))


def _flatten(table: dict, prefix: str = "", leaf=lambda value: not isinstance(value, dict)) -> dict:
    """{'cable': {'seed': 1}} (TOML's unquoted dotted keys) -> {'cable.seed': 1}."""
    out = {}
    for key, value in table.items():
        name = f"{prefix}{key}"
        if leaf(value):
            out[name] = value
        else:
            out.update(_flatten(value, name + ".", leaf))
    return out


def _is_parameter_table(value) -> bool:
    return not isinstance(value, dict) or bool(set(value) & {"min", "max", "steps", "values", "log", "integer"})


def load_spec(source: str | Path | dict, base_dir: str | Path | None = None, check: bool = True) -> SweepSpec:
    """Read and check a sweep spec: a path, TOML text or a dict (relative paths against `base_dir`,
    default: the spec file's folder, else the working directory). With `check`, the scenario is
    built once to check every parameter name (and the FMUs are built when their sources changed)."""
    if isinstance(source, dict):
        data, text, path = copy.deepcopy(source), json.dumps(source, sort_keys=True, default=repr), None
    else:
        data, text, path = read_toml(source, "sweep spec")
    base = Path(base_dir) if base_dir is not None else (path.parent if path else Path.cwd())

    def err(key: str, message: str, needle: str | None = None) -> ScenarioError:
        parts = [p.strip('"') for p in key.split(".", 1)] if key else []
        return ScenarioError(path, key, message, line_of(text, parts, needle) if path else None)

    def keys(table, allowed, prefix, what):
        if not isinstance(table, dict):
            raise err(prefix, f"expected a table ({what}), got {table!r}")
        for key in table:
            if key not in allowed:
                raise err(f"{prefix}.{key}" if prefix else key,
                          f"unknown key{nearest(key, allowed)}; {what} takes {sorted(allowed)}")

    def integer(value, key, minimum):
        if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
            raise err(key, f"expected an integer >= {minimum}, got {value!r}")
        return value

    keys(data, SPEC_KEYS, "", "a sweep spec")
    if "scenario" not in data or not isinstance(data["scenario"], str):
        raise err("scenario", "missing: the sweep spec needs scenario = \"file.toml\" (relative to the spec)")
    scenario = Path(data["scenario"])
    scenario = (scenario if scenario.is_absolute() else base / scenario).resolve()
    if not scenario.is_file():
        raise err("scenario", f"scenario file {scenario} does not exist", needle="scenario")
    design = data.get("design", {})
    keys(design, DESIGN_KEYS, "design", "[design]")
    kind = design.get("kind", "grid")
    if kind not in KINDS:
        raise err("design.kind", f"expected one of {list(KINDS)}{nearest(str(kind), KINDS)}, got {kind!r}")
    replicates = integer(design.get("replicates", 1), "design.replicates", 1)
    seed = integer(design.get("seed", 1), "design.seed", 0)
    n = None
    if kind in ("random", "lhs"):
        if "n" not in design:
            raise err("design.n", f"missing: a {kind} design needs n, the number of points")
        n = integer(design["n"], "design.n", 1)
    elif "n" in design:
        raise err("design.n", f"n is the number of points of a random or lhs design; a {kind} design takes "
                  "its points from [parameters]")

    raw = data.get("parameters")
    if not raw:
        raise err("parameters", "no parameters: add [parameters] with \"component.parameter\" = { min = ..., "
                  "max = ..., steps = ... } or { values = [...] }")
    keys(raw, set(raw), "parameters", "[parameters]")
    parameters = _flatten(raw, leaf=_is_parameter_table)
    allowed = PARAMETER_KEYS[kind]
    lengths = {}
    for name, spec in parameters.items():
        key = f'parameters."{name}"'
        if not isinstance(spec, dict):
            raise err(key, f"expected a table like {{ min = 1.0, max = 2.0{', steps = 5' if kind == 'grid' else ''} }}"
                      f" or {{ values = [...] }}, got {spec!r}", needle=name)
        for k in spec:
            if k not in allowed:
                raise err(f"{key}.{k}", f"unknown key{nearest(k, allowed)}; a parameter of a {kind} design takes "
                          f"{sorted(allowed)}", needle=name)
        if "values" in spec:
            values = spec["values"]
            if not isinstance(values, list) or not values:
                raise err(f"{key}.values", f"expected a non-empty list of values, got {values!r}", needle=name)
            if set(spec) & {"min", "max", "steps", "log"}:
                raise err(key, "give either values or min/max, not both", needle=name)
            if kind == "grid" and len(set(map(repr, values))) != len(values):
                raise err(f"{key}.values", f"values repeat: {values!r}", needle=name)
            lengths[name] = len(values)
            continue
        if kind == "list":
            raise err(f"{key}.values", "missing: a list design gives each parameter's values "
                      "(point k takes the k-th value of each)", needle=name)
        for k in ("min", "max"):
            if k not in spec:
                raise err(f"{key}.{k}", f"missing: give min and max{', and steps' if kind == 'grid' else ''}, "
                          "or values", needle=name)
            if isinstance(spec[k], bool) or not isinstance(spec[k], (int, float)) or not math.isfinite(spec[k]):
                raise err(f"{key}.{k}", f"expected a number, got {spec[k]!r}", needle=name)
        if spec["min"] > spec["max"]:
            raise err(key, f"min ({spec['min']!r}) is above max ({spec['max']!r})", needle=name)
        if spec.get("log") and spec["min"] <= 0:
            raise err(f"{key}.min", f"log spacing needs min > 0, got {spec['min']!r}", needle=name)
        for flag in ("log", "integer"):
            if flag in spec and not isinstance(spec[flag], bool):
                raise err(f"{key}.{flag}", f"expected true or false, got {spec[flag]!r}", needle=name)
        if kind == "grid":
            if "steps" not in spec:
                raise err(f"{key}.steps", "missing: a grid parameter needs steps (the number of values from min "
                          "to max) or values", needle=name)
            integer(spec["steps"], f"{key}.steps", 1)
            if spec["steps"] > 1 and spec["min"] == spec["max"]:
                raise err(key, "min equals max: the grid's values would repeat", needle=name)
    if kind == "list" and len(set(lengths.values())) > 1:
        raise err("parameters", f"a list design needs the same number of values for every parameter, got "
                  f"{lengths}")

    links = _flatten(data.get("links", {}))
    for target, source_name in links.items():
        if source_name not in parameters:
            raise err(f'links."{target}"', f"expected the name of a swept parameter{nearest(str(source_name), parameters)};"
                      f" the swept parameters are {sorted(parameters)}", needle=target)
        if target in parameters:
            raise err(f'links."{target}"', "is swept itself: a parameter is either swept or linked", needle=target)
    overrides = _flatten(data.get("overrides", {}))
    output = data.get("output", {})
    keys(output, OUTPUT_KEYS, "output", "[output]")
    folder = Path(output["folder"]) if "folder" in output else None
    spec = SweepSpec(path=path, text=text, scenario=scenario, kind=kind, parameters=parameters, replicates=replicates,
                     seed=seed, n=n, links=links, overrides=overrides, folder=folder, title=data.get("title", ""))
    spec.seed_parameter = design.get("seed_parameter")
    if spec.seed_parameter is not None and not isinstance(spec.seed_parameter, str):
        raise err("design.seed_parameter", f"expected 'component.parameter' or \"\", got {spec.seed_parameter!r}")
    spec.seed_parameter = spec.seed_parameter or None if "seed_parameter" in design else "auto"
    if kind in ("grid", "list") and len({run_id(p, 0, seed) for p in spec.points()}) != len(spec.points()):
        raise err("parameters", "the design repeats a point: every point must differ (use replicates for repeats)")
    _resolve_against_scenario(spec, err, check)
    return spec


def _resolve_against_scenario(spec: SweepSpec, err, check: bool) -> None:
    """Check every parameter name against the scenario's components, find the seed parameter and
    the parameters' units; the scenario is built once (FMUs built when their sources changed)."""
    from .runner import roles_of
    from .scenario import build, load

    scenario = load(spec.scenario, spec.overrides)  # an override of an unknown component fails here
    spec.scenario_hash = hashlib.sha256(spec.scenario.read_bytes()).hexdigest()
    if not check:
        spec.seed_parameter = None if spec.seed_parameter == "auto" else spec.seed_parameter
        return
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        execution, _ = build(scenario)
    try:
        components = {c.name: c for c in execution.components}
        roles = roles_of(execution)

        def check_name(name: str, key: str):
            head, _, var = name.partition(".")
            if head in ("simulation", "record", "output"):
                return ""
            if not var or head not in components:
                raise err(key, f"no component '{head}'{nearest(head, components)}; the components are "
                          f"{sorted(components)}", needle=name)
            comp = components[head]
            settable = [v for v, s in comp.variables.items() if s.causality in ("parameter", "input")]
            if var not in settable:
                raise err(key, f"{head} has no parameter '{var}'{nearest(var, settable)}", needle=name)
            return comp.variables[var].unit

        for name in spec.parameters:
            spec.units[name] = check_name(name, f'parameters."{name}"')
        for name in spec.links:
            spec.units[name] = check_name(name, f'links."{name}"')
        for name in spec.overrides:
            check_name(name, f'overrides."{name}"')
        if spec.seed_parameter == "auto":
            cable = roles.get("cable")
            spec.seed_parameter = f"{cable}.seed" if cable and "seed" in components[cable].variables else None
        elif spec.seed_parameter:
            check_name(spec.seed_parameter, "design.seed_parameter")
    finally:
        execution.close()


# ---- running one run (in a worker) ------------------------------------------------------------------

_CACHE = None  # this process's SlaveCache: FMUs extracted and instantiated once per worker


def worker_cache():
    global _CACHE
    if _CACHE is None:
        import atexit

        from .scenario import SlaveCache

        _CACHE = SlaveCache()
        atexit.register(_CACHE.close)  # free the instances and remove their extracted folders
    return _CACHE


def _init_worker():
    """Pool workers: leave Ctrl-C to the parent, and die with it (Linux) instead of running on."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        except OSError:
            pass


def execute(task: dict) -> dict:
    """Run one co-simulation; never raises for a failure of the run itself. Returns the summary
    row and the frame as Parquet bytes (None when no frame was computed)."""
    import warnings

    from .runner import RunFailed, run

    started = time.perf_counter()
    row = {"run_id": task["run_id"], "index": task["index"], "replicate": task["replicate"], "seed": task["seed"],
           **task["parameters"]}
    frame, status, error, metrics = None, "ok", "", {}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            result = run(task["scenario"], task["overrides"], write_files=False, cache=worker_cache())
        frame, metrics = result.frame, result.metrics
    except RunFailed as exc:
        frame, metrics, status, error = exc.result.frame, exc.result.metrics, "failed", str(exc)
    except Exception as exc:  # a ScenarioError for this run's values, or anything else: recorded
        status, error = "error", f"{type(exc).__name__}: {exc}"
        if not isinstance(exc, ScenarioError):
            import traceback

            error += "\n" + traceback.format_exc(limit=-3)
    payload = None
    if frame is not None:
        buffer = io.BytesIO()
        frame.to_parquet(buffer)
        payload = buffer.getvalue()
    row.update(metrics)
    if status != "ok" and "success" in row:
        row["success"] = 0.0
    row.update(status=status, error=error, wall_time_s=time.perf_counter() - started,
               worker=f"{socket.gethostname()}:{os.getpid()}")
    return {"row": row, "frame": payload}


# ---- the folder ---------------------------------------------------------------------------------------


def read_rows(folder: Path) -> list[dict]:
    """The summary lines of a sweep folder; a trailing partial line (a killed writer) is ignored and
    a run recorded twice (a retried run) counts once, its last record."""
    path = Path(folder) / SUMMARY_FILE
    if not path.is_file():
        return []
    rows: dict[str, dict] = {}
    for line in path.read_bytes().split(b"\n"):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except ValueError:
            continue  # a partial line
        if isinstance(row, dict) and "run_id" in row:
            rows[row["run_id"]] = row
    return list(rows.values())


class SummaryWriter:
    """Appends summary lines: one os.write per line on an O_APPEND file, then fsync."""

    def __init__(self, folder: Path):
        self.path = folder / SUMMARY_FILE
        if self.path.is_file():  # cut off a partial line a killed writer left
            data = self.path.read_bytes()
            if data and not data.endswith(b"\n"):
                with open(self.path, "r+b") as handle:
                    handle.truncate(data.rfind(b"\n") + 1)
        self.fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)

    def append(self, row: dict) -> None:
        line = (json.dumps(row, default=_json_default) + "\n").encode()
        os.write(self.fd, line)
        os.fsync(self.fd)

    def close(self):
        os.close(self.fd)


def _json_default(value):
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (np.floating,)):
        return float(value)
    return str(value)


def _atomic_write(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as handle:
        handle.write(data)
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(tmp, path)


def frame_file(folder: Path, run_id_: str) -> Path:
    return Path(folder) / RUNS_DIR / f"{run_id_}.parquet"


def _manifest(spec: SweepSpec, total: int) -> dict:
    return {"title": spec.title, "spec_file": str(spec.path) if spec.path else None, "spec_text": spec.text,
            "scenario_file": str(spec.scenario), "scenario_hash": spec.scenario_hash,
            "fingerprint": spec.fingerprint(), "kind": spec.kind, "parameters": list(spec.parameters),
            "links": spec.links, "overrides": spec.overrides, "seed_parameter": spec.seed_parameter,
            "replicates": spec.replicates, "seed": spec.seed, "units": spec.units, "runs": total}


# ---- the result ---------------------------------------------------------------------------------------


class SweepResult:
    """A sweep folder: `.summary` (one row per finished run, design order), `.frame(run_id)` (read
    lazily from runs/<run_id>.parquet), `.folder`, `.parameters` (the swept ones), `.metrics`."""

    def __init__(self, folder: str | Path, computed: list[str] | None = None, total: int | None = None,
                 interrupted: bool = False):
        self.folder = Path(folder)
        manifest = self.folder / MANIFEST_FILE
        if not manifest.is_file():
            raise SweepError(f"{self.folder} is not a sweep folder (no {MANIFEST_FILE})")
        self.manifest = json.loads(manifest.read_text())
        self.computed = list(computed or [])  # run ids computed by the session that returned this
        self.total = total if total is not None else self.manifest.get("runs")
        self.interrupted = interrupted
        self._summary = None

    @property
    def parameters(self) -> list[str]:
        return list(self.manifest["parameters"])

    @property
    def units(self) -> dict:
        return dict(self.manifest.get("units", {}))

    @property
    def summary(self) -> pd.DataFrame:
        if self._summary is None:
            self._summary = summary_frame(read_rows(self.folder), self.manifest)
        return self._summary

    @property
    def metrics(self) -> list[str]:
        known = set(FIXED_COLUMNS) | set(TAIL_COLUMNS) | set(self.parameters) | set(self.manifest.get("links", {}))
        return [c for c in self.summary.columns if c not in known and pd.api.types.is_numeric_dtype(self.summary[c])]

    def frame(self, run_id_: str) -> pd.DataFrame:
        path = frame_file(self.folder, run_id_)
        if not path.is_file():
            row = self.summary.loc[self.summary.run_id == run_id_]
            why = f" (status {row.status.iloc[0]}: {row.error.iloc[0].splitlines()[0]})" if len(row) else ""
            raise KeyError(f"no frame for run {run_id_}{why}")
        return pd.read_parquet(path)

    def frames(self, status: str | None = "ok"):
        """(run_id, frame) for every run (of `status`), read one at a time."""
        for _, row in self.summary.iterrows():
            if (status is None or row.status == status) and frame_file(self.folder, row.run_id).is_file():
                yield row.run_id, self.frame(row.run_id)

    def __len__(self):
        return len(self.summary)

    def __repr__(self):
        counts = self.summary.status.value_counts().to_dict() if len(self.summary) else {}
        return f"<SweepResult {self.folder}: {len(self)}/{self.total} runs {counts}>"


def summary_frame(rows: list[dict], manifest: dict) -> pd.DataFrame:
    frame = pd.DataFrame(rows)
    if frame.empty:
        return pd.DataFrame(columns=FIXED_COLUMNS + list(manifest.get("parameters", [])) + TAIL_COLUMNS)
    frame = frame.sort_values("index", kind="stable").reset_index(drop=True)
    params = [p for p in manifest.get("parameters", []) + list(manifest.get("links", {})) if p in frame]
    rest = [c for c in frame.columns if c not in FIXED_COLUMNS + params + TAIL_COLUMNS]
    frame["error"] = frame.get("error", pd.Series("", index=frame.index)).fillna("")
    frame["frame_file"] = frame.get("frame_file", pd.Series("", index=frame.index)).fillna("")
    return frame[[c for c in FIXED_COLUMNS + params + rest + TAIL_COLUMNS if c in frame]]


def open_sweep(folder: str | Path) -> SweepResult:
    """A written sweep folder (finished or not) as a SweepResult."""
    return SweepResult(folder)


# ---- progress -----------------------------------------------------------------------------------------


class Progress:
    """tqdm on a terminal (count, rate, ETA), else a plain line every `every` runs or 10 s; or a
    callable progress(done, total, row)."""

    def __init__(self, mode, total: int, initial: int, stream=None):
        self.stream = stream or sys.stderr
        self.total, self.done, self.initial = total, initial, initial
        self.failed = 0
        self.started = time.monotonic()
        self.last_line = self.started
        self.callback = mode if callable(mode) else None
        if mode == "auto":
            mode = "bar" if hasattr(self.stream, "isatty") and self.stream.isatty() else "log"
        self.mode = "callback" if self.callback else (mode if mode in ("bar", "log") else "off")
        self.every = max(1, math.ceil((total - initial) / 10))  # ~10 lines, and one at least every 10 s
        self.bar = None
        if self.mode == "bar":
            from tqdm import tqdm

            import shutil

            width = shutil.get_terminal_size((100, 24)).columns  # a terminal that reports 0 columns: 100
            self.bar = tqdm(total=total, initial=initial, unit="run", file=self.stream, smoothing=0.1,
                            ncols=width if width > 0 else 100, desc="sweep")
        elif self.mode == "log" and total > initial:
            self.log(f"{total - initial} runs to do ({initial} of {total} already finished)")

    def log(self, text: str):
        if self.mode in ("log", "bar"):
            (self.bar.write if self.bar else lambda t: print(t, file=self.stream, flush=True))(f"[sweep] {text}")

    def update(self, row: dict):
        self.done += 1
        self.failed += row["status"] != "ok"
        if self.bar is not None:
            self.bar.update(1)
            if self.failed:
                self.bar.set_postfix(failed=self.failed, refresh=False)
            if row["status"] != "ok":
                self.log(f"run {row['run_id']} {row['status']}: {row['error'].splitlines()[0][:160]}")
        elif self.mode == "log":
            now = time.monotonic()
            if row["status"] != "ok":
                self.log(f"run {row['run_id']} {row['status']}: {row['error'].splitlines()[0][:160]}")
            if (self.done - self.initial) % self.every == 0 or now - self.last_line > 10 or self.done == self.total:
                self.last_line = now
                elapsed = now - self.started
                n = self.done - self.initial
                rate = n / elapsed if elapsed > 0 else 0.0
                eta = (self.total - self.done) / rate if rate > 0 else math.inf
                self.log(f"{self.done}/{self.total} runs ({self.failed} failed) {60 * rate:.1f} runs/min, "
                         f"ETA {_duration(eta)}")
        elif self.callback:
            self.callback(self.done, self.total, row)

    def close(self):
        if self.bar is not None:
            self.bar.close()


def _duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    seconds = int(round(seconds))
    return f"{seconds // 3600}:{seconds // 60 % 60:02d}:{seconds % 60:02d}" if seconds >= 3600 else \
        f"{seconds // 60}:{seconds % 60:02d}"


# ---- executors ----------------------------------------------------------------------------------------


class _Serial:
    def map_unordered(self, tasks):
        for task in tasks:
            yield execute(task)

    def close(self, interrupted=False):
        pass


class _Futures:
    """A bounded window of submitted runs on a concurrent.futures executor or a Dask client;
    yields results as they complete. `restart` (a process pool) replaces a broken pool: the runs in
    flight when a worker process died are submitted again, and recorded as errors when they were in
    flight at two such deaths."""

    def __init__(self, submit, wait, window: int, on_close, restart=None, broken=()):
        self.submit, self.wait, self.window, self.on_close = submit, wait, window, on_close
        self.restart, self.broken = restart, broken
        self.pending = {}

    def map_unordered(self, tasks):
        tasks = iter(tasks)
        exhausted = False
        while True:
            while not exhausted and len(self.pending) < self.window:
                task = next(tasks, None)
                if task is None:
                    exhausted = True
                    break
                self.pending[self.submit(task)] = task
            if not self.pending:
                return
            for future in self.wait(list(self.pending)):
                task = self.pending.pop(future)
                try:
                    out = future.result()
                except Exception as exc:  # the worker died (BrokenProcessPool, KilledWorker) or similar
                    if self.restart is None or not isinstance(exc, self.broken):
                        yield _infrastructure_failure(task, exc)
                        continue
                    retry = [task] + list(self.pending.values())
                    self.pending.clear()
                    self.submit = self.restart()
                    for again in retry:
                        again["crashes"] = again.get("crashes", 0) + 1
                        if again["crashes"] >= 2:
                            yield _infrastructure_failure(again, exc)
                        else:
                            self.pending[self.submit(again)] = again
                    break  # the other futures of this wait belong to the old pool
                yield out

    def close(self, interrupted=False):
        self.on_close(interrupted, self.pending)


def _infrastructure_failure(task: dict, exc: BaseException) -> dict:
    row = {"run_id": task["run_id"], "index": task["index"], "replicate": task["replicate"], "seed": task["seed"],
           **task["parameters"], "status": "error", "error": f"{type(exc).__name__}: {exc} (the worker running it "
           "failed)", "wall_time_s": math.nan, "worker": ""}
    return {"row": row, "frame": None}


def _pool(workers: int | None, mp_context: str):
    import concurrent.futures as cf
    import multiprocessing
    from concurrent.futures.process import BrokenProcessPool

    workers = workers or os.cpu_count() or 1
    state = {}

    def start():
        state["pool"] = cf.ProcessPoolExecutor(max_workers=workers, initializer=_init_worker,
                                               mp_context=multiprocessing.get_context(mp_context))
        return lambda task: state["pool"].submit(execute, task)

    def restart():
        state["pool"].shutdown(wait=False, cancel_futures=True)
        return start()

    def wait(futures):
        return cf.wait(futures, return_when=cf.FIRST_COMPLETED).done

    def close(interrupted, pending):
        state["pool"].shutdown(wait=True, cancel_futures=True)  # the runs in flight finish first

    return _Futures(start(), wait, 2 * workers, close, restart, (BrokenProcessPool,)), workers


def _executor(executor, workers, futures_wait):
    import concurrent.futures as cf

    def close(interrupted, pending):
        for future in pending:
            future.cancel()

    window = 2 * (workers or getattr(executor, "_max_workers", None) or os.cpu_count() or 1)
    return _Futures(lambda task: executor.submit(execute, task), futures_wait or (
        lambda fs: cf.wait(fs, return_when=cf.FIRST_COMPLETED).done), window, close)


def _dask(address, workers: int | None):
    import logging

    from distributed import Client, LocalCluster, wait

    cluster = None
    if isinstance(address, Client):
        client, own = address, False
    elif address in (None, "", "local"):
        cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.ERROR)
        client, own = Client(cluster), True
    else:
        client, own = Client(address), True
    n = workers or max(1, sum(client.nthreads().values()))

    def close(interrupted, pending):
        client.cancel(list(pending))
        if own:
            client.close()
            if cluster is not None:
                cluster.close()

    def wait_any(futures):
        return wait(futures, return_when="FIRST_COMPLETED").done

    return _Futures(lambda task: client.submit(execute, task, pure=False), wait_any, 2 * n, close), n


# ---- the sweep ----------------------------------------------------------------------------------------


def sweep(spec: str | Path | dict | SweepSpec, executor="pool", *, workers: int | None = None,
          address=None, folder: str | Path | None = None, resume: bool = False, overwrite: bool = False,
          retry_failed: bool = False, progress="auto", mp_context: str = "spawn") -> SweepResult:
    """Run a sweep and return its SweepResult.

    executor: "serial", "pool" (a process pool of `workers`, default all cores), "dask" (a
    LocalCluster of `workers` when `address` is None or "local", else the scheduler at `address` or
    a distributed.Client), or any concurrent.futures.Executor / distributed.Client.
    folder: output folder (default: the spec's [output].folder, else results/sweep_<spec name>).
    resume: run only the runs the folder does not hold yet (with `retry_failed` also those that
    failed); without it a folder that already holds runs is an error unless `overwrite` (which
    deletes its summary and frames first).
    progress: "auto" (a bar on a terminal, else log lines), "bar", "log", False, or a callable
    progress(done, total, row).
    On Ctrl-C the runs finished so far are kept (the runs in flight are finished first on a pool)
    and KeyboardInterrupt is raised again."""
    if not isinstance(spec, SweepSpec):
        spec = load_spec(spec)
    folder = Path(folder) if folder is not None else (spec.folder or Path("results") / f"sweep_{spec.name}")
    runs = spec.runs()
    total = len(runs)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / RUNS_DIR).mkdir(exist_ok=True)
    manifest_path = folder / MANIFEST_FILE
    rows = read_rows(folder)
    if rows and not (resume or overwrite):
        raise SweepError(f"{folder} already holds {len(rows)} runs of a sweep: pass resume=True (--resume) to "
                         "continue it, or overwrite=True (--overwrite) to start again")
    if overwrite:
        for path in [folder / SUMMARY_FILE, folder / SUMMARY_CSV, *(folder / RUNS_DIR).glob("*.parquet")]:
            path.unlink(missing_ok=True)
        rows = []
    manifest = _manifest(spec, total)
    if rows and manifest_path.is_file():
        old = json.loads(manifest_path.read_text())
        if old.get("fingerprint") != manifest["fingerprint"]:
            raise SweepError(f"{folder} holds a sweep of a different scenario, overrides, links or seed parameter "
                             f"({old.get('scenario_file')}): its runs would not be comparable; use another folder "
                             "or --overwrite")
    _atomic_write(manifest_path, json.dumps(manifest, indent=2, default=_json_default).encode())

    finished = {r["run_id"] for r in rows if not (retry_failed and r.get("status") != "ok")}
    todo = [r for r in runs if r.run_id not in finished]
    design_ids = {r.run_id for r in runs}
    initial = sum(1 for i in finished if i in design_ids)
    scenario_path = str(spec.scenario)
    tasks = ({"run_id": r.run_id, "index": r.index, "replicate": r.replicate, "seed": r.seed,
              "parameters": r.parameters, "overrides": r.overrides, "scenario": scenario_path} for r in todo)

    if todo:  # build stale FMUs once here, not in every worker at once
        from .fmu_build import ensure_built

        ensure_built()
    if isinstance(executor, str) and executor not in EXECUTORS:
        raise ValueError(f"executor: expected one of {list(EXECUTORS)} or an executor object, got {executor!r}")
    bar = Progress(progress if progress not in (None, False, True) else ("auto" if progress else "off"),
                   total, initial)
    computed: list[str] = []
    interrupted = False
    backend = None
    writer = SummaryWriter(folder)

    def record(out: dict):
        row = out["row"]
        row["frame_file"] = ""
        if out["frame"] is not None:
            _atomic_write(frame_file(folder, row["run_id"]), out["frame"])
            row["frame_file"] = f"{RUNS_DIR}/{row['run_id']}.parquet"
        writer.append(row)
        computed.append(row["run_id"])
        bar.update(row)

    try:
        if not todo:
            backend = _Serial()
        elif executor == "serial":
            backend = _Serial()
        elif executor == "pool":
            backend, n = _pool(workers, mp_context)
            bar.log(f"process pool of {n} workers")
        elif executor == "dask":
            backend, n = _dask(address, workers)
            bar.log(f"Dask: {n} worker threads ({address or 'LocalCluster'})")
        elif type(executor).__module__.startswith("distributed"):
            backend, n = _dask(executor, workers)
        else:
            backend = _executor(executor, workers, None)
        for out in backend.map_unordered(tasks):
            record(out)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        try:
            if backend is not None:
                pending = getattr(backend, "pending", {})
                backend.close(interrupted)
                for future, _ in list(pending.items()):  # finished while shutting down: keep them
                    try:
                        if future.done() and not future.cancelled():
                            record(future.result())
                    except BaseException:
                        pass
        finally:
            writer.close()
            bar.close()
            rows = read_rows(folder)
            _atomic_write(folder / SUMMARY_CSV, summary_frame(rows, manifest).to_csv(index=False).encode())
    result = SweepResult(folder, computed=computed, total=total, interrupted=interrupted)
    if interrupted:
        print(f"[sweep] interrupted: {len(result)} of {total} runs are in {folder}; continue with --resume",
              file=sys.stderr)
        raise KeyboardInterrupt
    return result


# ---- command line -------------------------------------------------------------------------------------


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The arguments of `cosim sweep` (also `python -m cosim.sweep`)."""
    p.add_argument("spec", help="sweep spec, e.g. scenarios/insulation_sweep.toml")
    p.add_argument("-o", "--output", help="output folder (default: [output].folder, else results/sweep_<spec>)")
    p.add_argument("--executor", choices=EXECUTORS, help="serial, pool (default) or dask; --dask implies dask")
    p.add_argument("-j", "--workers", type=int, help="worker processes (default: all cores)")
    p.add_argument("--dask", metavar="ADDRESS", help="run on Dask: 'local' for a LocalCluster of --workers "
                   "processes, or tcp://host:port for an existing scheduler")
    p.add_argument("--resume", action="store_true", help="continue the sweep in the output folder: only runs it "
                   "does not hold yet are computed")
    p.add_argument("--retry-failed", action="store_true", help="with --resume, also recompute failed runs")
    p.add_argument("--overwrite", action="store_true", help="delete the folder's summary and frames and start again")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar or progress lines")


def command(args) -> int:
    """`cosim sweep`: exit code 0 when every run succeeded, 1 when some failed, 2 for a mistake in
    the spec or the folder, 130 when interrupted."""
    executor = "dask" if args.dask else (args.executor or "pool")
    try:
        spec = load_spec(args.spec)
        result = sweep(spec, executor, workers=args.workers, address=args.dask, folder=args.output,
                       resume=args.resume, overwrite=args.overwrite, retry_failed=args.retry_failed,
                       progress=False if args.quiet else "auto")
    except ScenarioError as exc:
        print(f"cosim sweep: error: {exc}", file=sys.stderr)
        return 2
    except SweepError as exc:
        print(f"cosim sweep: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    summary = result.summary
    counts = summary.status.value_counts().to_dict()
    wall = summary.wall_time_s.sum()
    print(f"sweep         {spec.path}  ({spec.kind}, {len(spec.points())} points x {spec.replicates} replicates)")
    print(f"folder        {result.folder}")
    print(f"runs          {len(summary)} of {result.total}: " + ", ".join(f"{v} {k}" for k, v in counts.items())
          + f"; {len(result.computed)} computed now")
    print(f"run time      {wall:.1f} s summed over runs")
    if "success" in summary:
        print(f"success       {summary.success.fillna(0).mean():.1%} of runs")
    for _, row in summary[summary.status != "ok"].head(10).iterrows():
        print(f"  {row.status:<6} {row.run_id}: {row.error.splitlines()[0] if row.error else ''}")
    return 0 if counts.get("ok", 0) == len(summary) else 1


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m cosim.sweep", description=__doc__.split("\n\n")[0])
    add_arguments(parser)
    return command(parser.parse_args(argv))


class _CallableModule(types.ModuleType):
    """`cosim.sweep(spec, ...)` calls :func:`sweep`; the module's other names stay reachable."""

    def __call__(self, *args, **kwargs):
        return sweep(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule

if __name__ == "__main__":  # run through the package module, so that workers unpickle cosim.sweep.execute
    from cosim.sweep import main as _main

    sys.exit(_main())
