"""Export model sets as FMI 2.0 Co-Simulation FMUs: ``models_src/`` into ``fmus/`` and any other set.

A *model set* is a source directory whose subfolders each hold one model of the same shape::

    <set>/<folder>/<Model>.mo      the model in Modelica: the readable specification
    <set>/<folder>/model.c         its equations for the shared framework (five hooks)
    <set>/<folder>/variables.toml  the variable table; ``[model] identifier`` names the FMU
    <set>/<folder>/README.md       a short readme

The models are discovered from ``<set>/*/variables.toml`` (:func:`model_folders`); nothing lists them
by hand. The FMI framework is ``models_src/framework/`` for every set. Two sets belong to the
repository: the plant models in ``models_src/`` (built into ``fmus/``) and the small domain-neutral
test models in ``tests/models/`` (built into ``build/test_fmus/``); any other set builds into
``build/fmus/<set name>-<hash of its path>/`` unless an ``out_dir`` is given (:func:`default_out_dir`).

From the variable table this module generates ``model_variables.h`` (the C struct and value
references), ``model_table.c`` (the table the framework reads) and ``modelDescription.xml``, so the
C code and the model description cannot drift apart. The platform binary is compiled by fmpy's
CMake tooling from the very sources that go into the FMU, which therefore rebuilds elsewhere.

Each FMU is keyed by a content hash of its model folder, the framework and this generator
(:func:`source_hash`), recorded per output directory: any command that needs the FMUs calls
:func:`ensure_built`, which rebuilds only those whose hash changed.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import tomllib
import uuid
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import quoteattr

from .units import BASE_UNIT_FIELDS, UNITS

ROOT = Path(__file__).resolve().parent.parent
MODELS_SRC = ROOT / "models_src"
FMU_DIR = ROOT / "fmus"
FRAMEWORK_DIR = MODELS_SRC / "framework"
TEST_MODELS = ROOT / "tests" / "models"
TEST_FMU_DIR = ROOT / "build" / "test_fmus"
HASH_FILE = ".build_hash.json"

SOLVER_METHODS = {"rk4": 1, "sdirk3": 2}

_C_TYPES = {"Real": "double", "Integer": "int", "Boolean": "int"}
_CAUSALITY_C = {
    "parameter": "CAUSALITY_PARAMETER",
    "calculatedParameter": "CAUSALITY_CALCULATED_PARAMETER",
    "input": "CAUSALITY_INPUT",
    "output": "CAUSALITY_OUTPUT",
    "local": "CAUSALITY_LOCAL",
}
_VARIABILITY_C = {
    "fixed": "VARIABILITY_FIXED",
    "tunable": "VARIABILITY_TUNABLE",
    "discrete": "VARIABILITY_DISCRETE",
    "continuous": "VARIABILITY_CONTINUOUS",
}


class BuildError(RuntimeError):
    """A model source is inconsistent or the compiler failed; the message says where."""


@dataclass
class Variable:
    name: str
    type: str
    causality: str
    variability: str
    description: str
    unit: str = "1"
    start: float | None = None
    min: float | None = None
    max: float | None = None
    positive: bool = False
    state: bool = False
    nominal: float = 1.0
    depends: list[str] = field(default_factory=list)  # inputs this output feeds through from

    @property
    def c_type(self) -> str:
        return _C_TYPES[self.type]


@dataclass
class ModelTable:
    identifier: str
    description: str
    folder: Path
    variables: list[Variable]
    feedthrough: bool
    default_step: float

    @property
    def states(self) -> list[Variable]:
        return [v for v in self.variables if v.state]

    def index(self, name: str) -> int:
        for k, v in enumerate(self.variables):
            if v.name == name:
                return k
        raise KeyError(name)


def _default_variability(causality: str, vtype: str) -> str:
    if causality == "parameter":
        return "fixed"
    if causality == "calculatedParameter":
        return "fixed"
    return "continuous" if vtype == "Real" else "discrete"


def load_table(folder: Path) -> ModelTable:
    """Read and check ``variables.toml`` of one model folder."""
    path = folder / "variables.toml"
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise BuildError(f"{path}: {exc}") from exc
    model = data.get("model", {})
    solver = data.get("solver", {})
    variables: list[Variable] = []
    allowed = set(Variable.__dataclass_fields__) - {"variability"} | {"variability"}
    for k, row in enumerate(data.get("variable", [])):
        unknown = set(row) - allowed
        if unknown:
            raise BuildError(f"{path}: variable #{k + 1} has unknown keys {sorted(unknown)}")
        vtype = row.get("type", "Real")
        causality = row["causality"]
        row = dict(row)
        row.setdefault("variability", _default_variability(causality, vtype))
        row.setdefault("type", vtype)
        if "description" not in row:
            raise BuildError(f"{path}: variable '{row['name']}' has no description")
        if vtype == "Real" and "unit" not in row:
            raise BuildError(f"{path}: variable '{row['name']}' has no unit")
        var = Variable(**row)
        if var.unit not in UNITS:
            raise BuildError(f"{path}: variable '{var.name}': unit '{var.unit}' is not in cosim/units.py")
        if var.causality in ("parameter", "input") and var.start is None:
            raise BuildError(f"{path}: {var.causality} '{var.name}' needs a start value")
        variables.append(var)
    # every model has the framework's two solver parameters
    method = solver.get("method", "rk4")
    variables.append(
        Variable(
            "solver_step", "Real", "parameter", "fixed",
            "internal integrator substep; the macro step is split into ceil(H/solver_step) equal substeps",
            unit="s", start=float(solver.get("step", 1e-5)), positive=True,
        )
    )
    variables.append(
        Variable(
            "solver_method", "Integer", "parameter", "fixed",
            "internal integrator: 1 = explicit RK4, 2 = L-stable SDIRK3 (Alexander) with Newton",
            start=float(SOLVER_METHODS[method]), min=1, max=2,
        )
    )
    names = [v.name for v in variables]
    if len(set(names)) != len(names):
        raise BuildError(f"{path}: duplicate variable names")
    for v in variables:
        for dep in v.depends:
            if dep not in names:
                raise BuildError(f"{path}: output '{v.name}' depends on unknown variable '{dep}'")
    return ModelTable(
        identifier=model["identifier"],
        description=model["description"],
        folder=folder,
        variables=variables,
        feedthrough=any(v.depends for v in variables if v.causality == "output"),
        default_step=float(model.get("default_step", 1e-3)),
    )


# ---- code generation ------------------------------------------------------------------------------


def _c_double(value: float | None) -> str:
    return "0.0" if value is None else repr(float(value))


def _n_states_lines(table: ModelTable) -> list[str]:
    """``N_STATES``: the literal count; for a model without states a constant *variable* (defined in
    model_table.c) instead, since the framework's state loops ``k < N_STATES`` over an unsigned index
    would compare with a literal 0 and fail the warning-free build (-Wtype-limits)."""
    if table.states:
        return [f"#define N_STATES {len(table.states)}"]
    return [
        "#include <stddef.h>",
        "extern const size_t fw_n_states; /* = 0, in model_table.c: no states */",
        "#define N_STATES fw_n_states",
    ]


def generate_header(table: ModelTable, token: str) -> str:
    lines = [
        f"/* Generated by cosim.fmu_build from {table.folder.name}/variables.toml: do not edit. */",
        "#ifndef MODEL_VARIABLES_H",
        "#define MODEL_VARIABLES_H",
        f"#define MODEL_IDENTIFIER_STRING \"{table.identifier}\"",
        f"#define INSTANTIATION_TOKEN \"{token}\"",
        f"#define N_VARIABLES {len(table.variables)}",
        *_n_states_lines(table),
        f"#define N_STATES_ALLOC {max(1, len(table.states))}",
        f"#define MODEL_FEEDTHROUGH {1 if table.feedthrough else 0}",
        "",
        "typedef struct {",
    ]
    for v in table.variables:
        lines.append(f"    {v.c_type} {v.name}; /* [{v.unit}] {v.causality}: {v.description} */")
    lines.append("} ModelVariables;")
    lines.append("")
    for k, v in enumerate(table.variables):
        lines.append(f"#define VR_{v.name} {k}")
    for k, v in enumerate(table.states):
        lines.append(f"#define STATE_{v.name} {k} /* index into the state vector */")
    lines += [
        "",
        "extern const double fw_state_nominals[N_STATES_ALLOC];",
        "#endif",
        "",
    ]
    return "\n".join(lines)


def generate_table_source(table: ModelTable) -> str:
    lines = [
        f"/* Generated by cosim.fmu_build from {table.folder.name}/variables.toml: do not edit. */",
        "#include <stddef.h>",
        "#include \"fmu_framework.h\"",
        "",
        "const VariableInfo fw_variables[N_VARIABLES] = {",
    ]
    for v in table.variables:
        lines.append(
            f"    {{\"{v.name}\", \"{v.unit}\", TYPE_{v.type.upper()}, {_CAUSALITY_C[v.causality]}, "
            f"{_VARIABILITY_C[v.variability]}, offsetof(ModelVariables, {v.name}), {_c_double(v.start)}, "
            f"{_c_double(v.min)}, {_c_double(v.max)}, {int(v.min is not None)}, {int(v.max is not None)}, "
            f"{int(v.positive)}}},"
        )
    lines.append("};")
    offsets = ", ".join(f"offsetof(ModelVariables, {v.name})" for v in table.states) or "0"
    nominals = ", ".join(_c_double(v.nominal) for v in table.states) or "1.0"
    lines.append(f"const size_t fw_state_offsets[N_STATES_ALLOC] = {{{offsets}}};")
    lines.append(f"const double fw_state_nominals[N_STATES_ALLOC] = {{{nominals}}};")
    if not table.states:
        lines.append("const size_t fw_n_states = 0;")
    lines.append("")
    return "\n".join(lines)


SOURCE_FILES = ["fmu_framework.c", "model.c", "model_table.c"]


def _fmt(value: float) -> str:
    return repr(float(value))


def generate_model_description(table: ModelTable, token: str) -> str:
    units = sorted({v.unit for v in table.variables if v.type == "Real"})
    out = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        "<fmiModelDescription",
        '  fmiVersion="2.0"',
        f'  modelName="{table.identifier}"',
        f'  guid="{token}"',
        f"  description={quoteattr(table.description)}",
        '  generationTool="cosim.fmu_build (models_src framework)"',
        '  variableNamingConvention="structured"',
        '  numberOfEventIndicators="0">',
        f'  <CoSimulation modelIdentifier="{table.identifier}" canHandleVariableCommunicationStepSize="true"'
        ' canGetAndSetFMUstate="true" canSerializeFMUstate="true" canNotUseMemoryManagementFunctions="true"'
        ' providesDirectionalDerivative="false">',
        "    <SourceFiles>",
        *[f'      <File name="{name}"/>' for name in SOURCE_FILES],
        "    </SourceFiles>",
        "  </CoSimulation>",
        "  <UnitDefinitions>",
    ]
    for unit in units:
        exps, factor = UNITS[unit]
        attrs = " ".join(f'{n}="{e}"' for n, e in zip(BASE_UNIT_FIELDS, exps) if e)
        factor_attr = f' factor="{_fmt(factor)}"' if factor != 1.0 else ""
        out.append(f'    <Unit name="{unit}"><BaseUnit {attrs}{factor_attr}/></Unit>')
    out += [
        "  </UnitDefinitions>",
        "  <LogCategories>",
        '    <Category name="logDebug" description="debug messages (when logging is on)"/>',
        '    <Category name="logWarning" description="warnings"/>',
        '    <Category name="logDiscard" description="discarded calls"/>',
        '    <Category name="logError" description="errors: the variable, its value and what was expected"/>',
        '    <Category name="logFatal" description="fatal errors"/>',
        "  </LogCategories>",
        f'  <DefaultExperiment startTime="0.0" stopTime="1.0" stepSize="{_fmt(table.default_step)}"/>',
        "  <ModelVariables>",
    ]
    for k, v in enumerate(table.variables):
        initial = ""
        if v.causality in ("output", "local", "calculatedParameter"):
            initial = ' initial="calculated"'
        elif v.causality == "parameter":
            initial = ' initial="exact"'
        out.append(
            f'    <ScalarVariable name="{v.name}" valueReference="{k}" description={quoteattr(v.description)}'
            f' causality="{v.causality}" variability="{v.variability}"{initial}>'
        )
        attrs = []
        if v.type == "Real":
            attrs.append(f'unit="{v.unit}"')
        if v.start is not None and v.causality in ("parameter", "input"):
            start = ("true" if v.start else "false") if v.type == "Boolean" else (
                str(int(v.start)) if v.type == "Integer" else _fmt(v.start))
            attrs.append(f'start="{start}"')
        if v.type != "Boolean":
            lo = 0.0 if v.positive and v.min is None else v.min
            if lo is not None:
                attrs.append(f'min="{int(lo) if v.type == "Integer" else _fmt(lo)}"')
            if v.max is not None:
                attrs.append(f'max="{int(v.max) if v.type == "Integer" else _fmt(v.max)}"')
        if v.type == "Real" and v.state:
            attrs.append(f'nominal="{_fmt(v.nominal)}"')
        out.append(f"      <{v.type} {' '.join(attrs)}/>")
        out.append("    </ScalarVariable>")
    out += ["  </ModelVariables>", "  <ModelStructure>", "    <Outputs>"]
    outputs = [(k, v) for k, v in enumerate(table.variables) if v.causality == "output"]
    for k, v in outputs:
        deps = " ".join(str(table.index(d) + 1) for d in v.depends)
        kinds = " ".join("dependent" for _ in v.depends)
        dep_attr = f' dependencies="{deps}" dependenciesKind="{kinds}"'
        out.append(f'      <Unknown index="{k + 1}"{dep_attr}/>')
    out += ["    </Outputs>", "    <InitialUnknowns>"]
    for k, v in enumerate(table.variables):
        if v.causality in ("output", "calculatedParameter"):
            out.append(f'      <Unknown index="{k + 1}"/>')
    out += ["    </InitialUnknowns>", "  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(out)


# ---- model sets ----------------------------------------------------------------------------------


def _shown(path: Path) -> str:
    """A path as messages and hashes name it: relative to the repository root when inside it."""
    path = Path(path).resolve()
    try:
        return str(path.relative_to(ROOT))
    except ValueError:
        return str(path)


def _identifier(toml_path: Path) -> str:
    try:
        data = tomllib.loads(toml_path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise BuildError(f"{toml_path}: {exc}") from exc
    identifier = data.get("model", {}).get("identifier")
    if not (isinstance(identifier, str) and identifier.isascii() and identifier.isidentifier()):
        raise BuildError(f"{toml_path}: [model] identifier must be a C identifier, got {identifier!r}")
    return identifier


def model_folders(source_dir: Path = MODELS_SRC) -> dict[str, Path]:
    """The models of one set: identifier -> model folder, sorted by identifier, discovered from
    ``source_dir/*/variables.toml`` (the framework folder has none)."""
    source_dir = Path(source_dir).resolve()
    if not source_dir.is_dir():
        raise BuildError(f"{_shown(source_dir)}: no such model source directory")
    found: dict[str, Path] = {}
    for toml_path in sorted(source_dir.glob("*/variables.toml")):
        identifier = _identifier(toml_path)
        if identifier in found:
            raise BuildError(f"{_shown(toml_path)}: identifier '{identifier}' is also the model of "
                             f"{_shown(found[identifier])}/")
        found[identifier] = toml_path.parent
    return dict(sorted(found.items()))


def model_identifiers(source_dir: Path = MODELS_SRC) -> list[str]:
    """The model identifiers (FMU names) of one set, sorted."""
    return list(model_folders(source_dir))


def default_out_dir(source_dir: Path = MODELS_SRC) -> Path:
    """Where a set's FMUs go unless told otherwise: ``fmus/`` for ``models_src/``,
    ``build/test_fmus/`` for ``tests/models/``, else ``build/fmus/<set name>-<8 hex of its path>/``
    (distinct per set; ``build/`` is not versioned)."""
    source_dir = Path(source_dir).resolve()
    if source_dir == MODELS_SRC:
        return FMU_DIR
    if source_dir == TEST_MODELS:
        return TEST_FMU_DIR
    tag = hashlib.sha256(str(source_dir).encode()).hexdigest()[:8]
    return ROOT / "build" / "fmus" / f"{source_dir.name}-{tag}"


# ---- building -------------------------------------------------------------------------------------


def source_hash(folder: Path) -> str:
    """Content hash of everything one FMU is built from: its model folder, the framework, this
    generator. The folder's path is part of it, so same-named models of two sets differ."""
    folder = Path(folder).resolve()
    if not folder.is_dir():
        raise BuildError(f"{_shown(folder)}: no such model folder")
    digest = hashlib.sha256()
    files = sorted(p for p in folder.rglob("*") if p.is_file())
    files += sorted(p for p in FRAMEWORK_DIR.rglob("*") if p.is_file())
    for path in files + [Path(__file__).resolve(), Path(__file__).resolve().with_name("units.py")]:
        digest.update(_shown(path).encode())
        digest.update(path.read_bytes())
    digest.update(sys.platform.encode())
    return digest.hexdigest()


def _instantiation_token(table: ModelTable, model_c: bytes) -> str:
    digest = hashlib.sha256((table.folder / "variables.toml").read_bytes() + model_c)
    digest.update((FRAMEWORK_DIR / "fmu_framework.c").read_bytes())
    digest.update((FRAMEWORK_DIR / "fmu_framework.h").read_bytes())
    return "{" + str(uuid.UUID(digest.hexdigest()[:32])) + "}"


def _stage(folder: Path, staging: Path) -> ModelTable:
    table = load_table(folder)
    model_c = (folder / "model.c").read_bytes()
    token = _instantiation_token(table, model_c)
    sources = staging / "sources"
    sources.mkdir(parents=True)
    for name in ("fmu_framework.c", "fmu_framework.h"):
        shutil.copy2(FRAMEWORK_DIR / name, sources / name)
    shutil.copy2(folder / "model.c", sources / "model.c")
    (sources / "model_variables.h").write_text(generate_header(table, token))
    (sources / "model_table.c").write_text(generate_table_source(table))
    docs = staging / "documentation"
    docs.mkdir()
    for path in folder.iterdir():
        if path.suffix in (".mo", ".md", ".toml"):
            shutil.copy2(path, docs / path.name)
    (staging / "modelDescription.xml").write_text(generate_model_description(table, token))
    return table


def _compile(staging: Path, build_dir: Path) -> None:
    """Compile the platform binary with fmpy's CMake project (C99, linked against libm)."""
    from fmpy.build import build_platform_binary

    options = {"CMAKE_C_STANDARD:STRING": "99", "CMAKE_C_STANDARD_LIBRARIES:STRING": "-lm"}
    log = build_dir / "build.log"
    # fmpy runs cmake through subprocess.check_call: capture its output in a log by redirecting fds
    with open(log, "w") as handle:
        saved_out, saved_err = os.dup(1), os.dup(2)
        sys.stdout.flush()
        sys.stderr.flush()
        os.dup2(handle.fileno(), 1)
        os.dup2(handle.fileno(), 2)
        try:
            build_platform_binary(staging, build_dir=build_dir, all_warnings=True, cmake_options=options)
            error = None
        except (subprocess.CalledProcessError, OSError) as exc:
            error = exc
        finally:
            os.dup2(saved_out, 1)
            os.dup2(saved_err, 2)
            os.close(saved_out)
            os.close(saved_err)
    if error is not None:
        raise BuildError(f"compiling {staging.name} failed ({error}); compiler output:\n{log.read_text()[-4000:]}")
    warnings = [line for line in log.read_text().splitlines() if "warning:" in line]
    if warnings:
        raise BuildError(f"compiling {staging.name} gave warnings:\n" + "\n".join(warnings[:20]))


def _zip(staging: Path, target: Path) -> None:
    tmp = target.with_suffix(".fmu.tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
        for path in sorted(staging.rglob("*")):
            if path.is_file():
                zf.write(path, path.relative_to(staging).as_posix())
    tmp.replace(target)  # atomic: a reader never sees a half-written FMU


def build_fmu(folder: Path, out_dir: Path | None = None) -> Path:
    """Build one FMU from the model folder ``folder`` into ``out_dir`` (default: the set's
    :func:`default_out_dir`) and return its path. Does not record the content hash: use
    :func:`ensure_built` for that."""
    folder = Path(folder).resolve()
    if not (folder / "variables.toml").is_file():
        raise BuildError(f"{_shown(folder)}/: not a model folder (no variables.toml)")
    identifier = _identifier(folder / "variables.toml")
    out_dir = Path(out_dir) if out_dir is not None else default_out_dir(folder.parent)
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f"cosim-build-{identifier}-") as tmp:
        staging = Path(tmp) / identifier
        _stage(folder, staging)
        build_dir = Path(tmp) / "build"
        build_dir.mkdir()
        _compile(staging, build_dir)
        target = out_dir / f"{identifier}.fmu"
        _zip(staging, target)
    return target


def _read_hashes(out_dir: Path) -> dict[str, str]:
    try:
        return dict(json.loads((out_dir / HASH_FILE).read_text()))
    except (OSError, ValueError, TypeError):
        return {}


def _stale(out_dir: Path, folders: dict[str, Path], identifiers) -> list[str]:
    recorded = _read_hashes(out_dir)
    return [
        identifier for identifier in identifiers
        if recorded.get(identifier) != source_hash(folders[identifier])
        or not (out_dir / f"{identifier}.fmu").is_file()
    ]


def ensure_built(identifiers=None, out_dir: Path | None = None, force: bool = False, log=None,
                 source_dir: Path = MODELS_SRC) -> list[Path]:
    """Build the FMUs of the set ``source_dir`` whose sources changed since their last build
    (content hash, recorded in ``out_dir``) and return the paths of all requested FMUs, in the
    order requested (default: every model of the set, sorted by identifier). ``out_dir`` defaults
    to :func:`default_out_dir` of the set. A lock file serialises concurrent builders (pytest
    workers, sweeps)."""
    import fcntl

    folders = model_folders(source_dir)
    if not folders:
        raise BuildError(f"{_shown(source_dir)}/ holds no models (no */variables.toml)")
    if isinstance(identifiers, str):
        identifiers = [identifiers]
    identifiers = list(identifiers or folders)
    unknown = [i for i in identifiers if i not in folders]
    if unknown:
        raise BuildError(f"unknown model {unknown}; the models of {_shown(source_dir)}/ are {list(folders)}")
    out_dir = Path(out_dir) if out_dir is not None else default_out_dir(source_dir)
    log = log or (lambda msg: print(msg, file=sys.stderr))
    out_dir.mkdir(parents=True, exist_ok=True)
    if force or _stale(out_dir, folders, identifiers):
        with open(out_dir / ".build.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            # another process may have built them meanwhile
            stale = identifiers if force else _stale(out_dir, folders, identifiers)
            for identifier in stale:
                log(f"building {identifier}.fmu from {_shown(folders[identifier])}/")
                build_fmu(folders[identifier], out_dir)
                recorded = _read_hashes(out_dir)
                recorded[identifier] = source_hash(folders[identifier])
                (out_dir / HASH_FILE).write_text(json.dumps(recorded, indent=2, sort_keys=True))
    return [out_dir / f"{identifier}.fmu" for identifier in identifiers]


def fmu_path(identifier: str, source_dir: Path = MODELS_SRC) -> Path:
    """Path of a built FMU of a set by model identifier, building it first when its sources changed."""
    return ensure_built([identifier], source_dir=source_dir)[0]
