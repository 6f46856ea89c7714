"""Export model sets as FMI 2.0 and FMI 3.0 Co-Simulation FMUs: ``models_src/`` into ``fmus/`` (FMI
3.0: ``fmus/fmi3/``) and any other set.

A *model set* is a source directory whose subfolders each hold one model of the same shape::

    <set>/<folder>/<Model>.mo      the model in Modelica: the readable specification
    <set>/<folder>/model.c         its equations for the shared framework (the hooks of fmu_framework.h;
                                   the optional model_on_call only with ``[model] on_call = true``,
                                   model_exact_step only with ``[solver] method = "exact"``)
    <set>/<folder>/variables.toml  the variable table; ``[model] identifier`` names the FMU
    <set>/<folder>/README.md       a short readme

The models are discovered from ``<set>/*/variables.toml`` (:func:`model_folders`); nothing lists them
by hand. The FMI framework is ``models_src/framework/`` for every set. Two sets belong to the
repository: the plant models in ``models_src/`` (built into ``fmus/``) and the small domain-neutral
test models in ``tests/models/`` (built into ``build/test_fmus/``); any other set builds into
``build/fmus/<set name>-<hash of its path>/`` unless an ``out_dir`` is given (:func:`default_out_dir`).
An FMU is FMI 2.0 unless ``fmi_version=3`` is asked for (``cosim build --fmi 3``): the same model
identifier from the same sources with the FMI 3.0 layer of the framework (``fmi3_api.c``), into the
``fmi3/`` subfolder of the set's directory. A model whose table declares ``[model] fmi = [3]`` (it uses
an FMI 3.0-only type or an array) builds as FMI 3.0 only, one with ``fmi = [2]`` as FMI 2.0 only.

From the variable table (read and checked by :mod:`cosim.fmu_table`, which documents its syntax)
this module generates ``model_variables.h`` (the C struct and value references), ``model_table.c``
(the table the framework reads) and, through :mod:`cosim.fmu_xml`, ``modelDescription.xml``, so the
C code and the model description cannot drift apart. The platform binary is compiled by fmpy's
CMake tooling from the very sources that go into the FMU, which therefore rebuilds elsewhere.

Each FMU is keyed by a content hash of its model folder, the framework files it carries and these
generators (:func:`source_hash`), recorded per output directory and FMI version: any command that needs
the FMUs calls :func:`ensure_built`, which rebuilds only those whose hash changed.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import tomllib
import uuid
import zipfile
from pathlib import Path

from . import fmu_xml
from .fmu_table import FMI_VERSIONS, INT_RANGES, BuildError, ModelTable, Variable, fmi_versions_of, load_table

ROOT = Path(__file__).resolve().parent.parent
MODELS_SRC = ROOT / "models_src"
FMU_DIR = ROOT / "fmus"
FRAMEWORK_DIR = MODELS_SRC / "framework"
TEST_MODELS = ROOT / "tests" / "models"
TEST_FMU_DIR = ROOT / "build" / "test_fmus"
HASH_FILE = ".build_hash.json"

# ---- code generation ------------------------------------------------------------------------------

_C_TYPES = {"Real": "double", "Integer": "int", "Boolean": "int", "Enumeration": "int", "String": "const char *",
            "Float32": "float", "Int8": "int8_t", "UInt8": "uint8_t", "Int16": "int16_t", "UInt16": "uint16_t",
            "UInt32": "uint32_t", "Int64": "int64_t", "UInt64": "uint64_t", "Binary": "FwBinary"}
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
_INITIAL_C = {None: "INITIAL_NONE", "exact": "INITIAL_EXACT", "approx": "INITIAL_APPROX",
              "calculated": "INITIAL_CALCULATED"}


def _c_double(value: float | None) -> str:
    return "0.0" if value is None else repr(float(value))


def _c_value(vtype: str, value) -> str:
    """A C literal of one value of a float, integer or Boolean type (a member of that type)."""
    if vtype == "Real":
        return _c_double(value)
    if vtype == "Float32":
        return repr(float(value)) + "f"  # the decimal converted to float by the compiler, as an importer does
    if vtype == "Boolean":
        return "1" if value else "0"
    value = int(value)
    if vtype == "Int64":
        return f"INT64_C({value})" if value > -2**63 else "(-INT64_C(9223372036854775807) - 1)"
    return f"UINT64_C({value})" if vtype == "UInt64" else str(value)


def _c_string(text: str) -> str:
    """A C string literal of ``text`` (UTF-8): printable ASCII as is, the rest as octal escapes; '?'
    escaped too, so that no trigraph can form."""
    out = []
    for byte in text.encode():
        char = chr(byte)
        if char in '"\\?':
            out.append("\\" + char)
        elif 32 <= byte < 127:
            out.append(char)
        else:
            out.append(f"\\{byte:03o}")
    return '"' + "".join(out) + '"'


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


def _member_comment(v: Variable) -> str:
    kind = f"[{v.unit}] " if v.unit else f"{v.declared_type}: " if v.type == "Enumeration" else ""
    if v.type in ("Binary", *INT_RANGES) and v.type != "Integer":
        kind = f"{v.type}: {kind}"
    return f"/* {kind}{v.causality}: {v.description.replace('*/', '* /')} */"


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
        f"#define MODEL_ON_CALL {1 if table.on_call else 0} /* [model] on_call: model.c defines model_on_call */",
        f"#define MODEL_EXACT_STEP {1 if table.exact_step else 0} "
        "/* [solver] method = \"exact\": model.c defines model_exact_step */",
        "",
    ]
    if any(v.fmi3_only for v in table.variables):  # include fmu_framework.h first: it defines FwBinary
        lines += ["#include <stdint.h>", ""]
    lines.append("typedef struct {")
    for v in table.variables:
        c_type = _C_TYPES[v.type]
        dims = "".join(f"[{d}]" for d in v.dimensions or ())
        lines.append(f"    {c_type}{'' if c_type.endswith('*') else ' '}{v.name}{dims}; {_member_comment(v)}")
    for row in table.storage:
        lines.append(f"    double {row.name}[{row.length}]; /* storage: {row.description.replace('*/', '* /')} */")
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


def _start_data(v: Variable) -> tuple[list[str], str]:
    """The definitions of a variable's start values in its member's C type (FMI 3.0-only types and
    arrays), and the row's pointer to them ("NULL": the row's `start` or `start_string` serve)."""
    if not v.fmi3_only or v.start is None:
        return [], "NULL"
    name = f"fw_start_{v.name}"
    if v.type == "Binary":
        data = bytes.fromhex(v.start)
        if not data:
            return [f"static const FwBinary {name}[1] = {{{{NULL, 0}}}};"], name
        text = ", ".join(f"0x{b:02x}" for b in data)
        return [f"static const unsigned char fw_bytes_{v.name}[{len(data)}] = {{{text}}};",
                f"static const FwBinary {name}[1] = {{{{fw_bytes_{v.name}, {len(data)}}}}};"], name
    values = v.start if isinstance(v.start, list) else [v.start]
    text = ", ".join(_c_value(v.type, x) for x in values)
    return [f"static const {_C_TYPES[v.type]} {name}[{len(values)}] = {{{text}}};"], name


def _table_row(table: ModelTable, v: Variable, start_data: str) -> str:
    lo, hi = v.min, v.max
    if v.type == "Enumeration":  # its item values 1..n bound it
        lo, hi = 1, len(table.enumerations[v.declared_type])
    start, start_string = (None, _c_string(v.start or "")) if v.type == "String" else (v.start, "NULL")
    if start_data != "NULL" or v.type == "Binary":
        start = None
    return (
        f"    {{\"{v.name}\", {_c_string(v.unit)}, TYPE_{v.type.upper()}, {_CAUSALITY_C[v.causality]}, "
        f"{_VARIABILITY_C[v.variability]}, {_INITIAL_C[v.initial_attr]}, offsetof(ModelVariables, {v.name}), "
        f"{_c_double(start)}, {start_string}, {_c_double(lo)}, {_c_double(hi)}, {int(lo is not None)}, "
        f"{int(hi is not None)}, {int(v.positive)}, {v.size}, {start_data}}},"
    )


def generate_table_source(table: ModelTable) -> str:
    lines = [
        f"/* Generated by cosim.fmu_build from {table.folder.name}/variables.toml: do not edit. */",
        "#include <stddef.h>",
        "#include \"fmu_framework.h\"",
        "",
    ]
    starts = [_start_data(v) for v in table.variables]
    for definitions, _ in starts:
        lines += definitions
    lines += [
        *([""] if any(d for d, _ in starts) else []),
        "const VariableInfo fw_variables[N_VARIABLES] = {",
        *[_table_row(table, v, pointer) for v, (_, pointer) in zip(table.variables, starts)],
        "};",
    ]
    offsets = ", ".join(f"offsetof(ModelVariables, {v.name})" for v in table.states) or "0"
    nominals = ", ".join(_c_double(v.nominal) for v in table.states) or "1.0"
    lines.append(f"const size_t fw_state_offsets[N_STATES_ALLOC] = {{{offsets}}};")
    lines.append(f"const double fw_state_nominals[N_STATES_ALLOC] = {{{nominals}}};")
    if not table.states:
        lines.append("const size_t fw_n_states = 0;")
    lines.append("")
    return "\n".join(lines)


# the framework's sources (models_src/framework/): the core, then one FMI layer per version
CORE_SOURCES = ["fmu_framework.c", "fmu_access.c", "fmu_memory.c", "fmu_state.c", "fmu_solver.c"]
API_SOURCES = {2: "fmi2_api.c", 3: "fmi3_api.c"}


def source_files(fmi_version: int = 2) -> list[str]:
    """The C sources an FMU of that FMI version carries and compiles: the framework's core and FMI layer,
    the model's equations and its generated table."""
    return [*CORE_SOURCES, API_SOURCES[fmi_version], "model.c", "model_table.c"]


SOURCE_FILES = source_files(2)


def generate_model_description(table: ModelTable, token: str, fmi_version: int = 2) -> str:
    if fmi_version == 3:
        return fmu_xml.generate_model_description_fmi3(table, token)
    return fmu_xml.generate_model_description(table, token, SOURCE_FILES)


# ---- model sets ----------------------------------------------------------------------------------


def _shown(path: Path) -> str:
    """A path as messages and hashes name it: relative to the repository root when inside it."""
    path = Path(path).resolve()
    try:
        return str(path.relative_to(ROOT))
    except ValueError:
        return str(path)


_MODEL_DATA: dict = {}  # (path, mtime, size) -> _model_data's answer: every scenario load asks for every model's


def _model_data(toml_path: Path) -> tuple[str, tuple[int, ...]]:
    """A model's identifier and the FMI versions it builds as, from its variables.toml (read again
    whenever the file changed)."""
    try:
        stat = toml_path.stat()
        key = (str(toml_path), stat.st_mtime_ns, stat.st_size)
        if key in _MODEL_DATA:
            return _MODEL_DATA[key]
        data = tomllib.loads(toml_path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise BuildError(f"{toml_path}: {exc}") from exc
    identifier = data.get("model", {}).get("identifier")
    if not (isinstance(identifier, str) and identifier.isascii() and identifier.isidentifier()):
        raise BuildError(f"{toml_path}: [model] identifier must be a C identifier, got {identifier!r}")
    _MODEL_DATA[key] = answer = (identifier, fmi_versions_of(toml_path, data.get("model", {})))
    return answer


def _identifier(toml_path: Path) -> str:
    return _model_data(toml_path)[0]


def _check_version(fmi_version) -> int:
    if fmi_version not in FMI_VERSIONS:
        raise BuildError(f"FMI version {fmi_version!r}: cosim builds FMI 2.0 (2) and FMI 3.0 (3) FMUs")
    return fmi_version


def _versions_refused(folder: Path, fmi_version: int) -> str | None:
    """Why the model of `folder` has no build of that FMI version, or None."""
    versions = _model_data(folder / "variables.toml")[1]
    if fmi_version in versions:
        return None
    return (f"{_identifier(folder / 'variables.toml')} builds as FMI {' and '.join(f'{v}.0' for v in versions)} "
            f"only ([model] fmi = {list(versions)} in {_shown(folder)}/variables.toml): no FMI {fmi_version}.0 build")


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


def model_identifiers(source_dir: Path = MODELS_SRC, fmi_version: int | None = None) -> list[str]:
    """The model identifiers (FMU names) of one set, sorted: all, or those that build as
    ``fmi_version`` (2 or 3)."""
    folders = model_folders(source_dir)
    if fmi_version is None:
        return list(folders)
    return [i for i, folder in folders.items() if _versions_refused(folder, _check_version(fmi_version)) is None]


def default_out_dir(source_dir: Path = MODELS_SRC, fmi_version: int = 2) -> Path:
    """Where a set's FMUs go unless told otherwise: ``fmus/`` for ``models_src/``,
    ``build/test_fmus/`` for ``tests/models/``, else ``build/fmus/<set name>-<8 hex of its path>/``
    (distinct per set; ``build/`` is not versioned); FMI 3.0 FMUs into its ``fmi3/`` subfolder."""
    source_dir = Path(source_dir).resolve()
    if source_dir == MODELS_SRC:
        base = FMU_DIR
    elif source_dir == TEST_MODELS:
        base = TEST_FMU_DIR
    else:
        tag = hashlib.sha256(str(source_dir).encode()).hexdigest()[:8]
        base = ROOT / "build" / "fmus" / f"{source_dir.name}-{tag}"
    return base / "fmi3" if _check_version(fmi_version) == 3 else base


# ---- building -------------------------------------------------------------------------------------


# the modules that generate an FMU's sources: part of its content hash
GENERATOR_FILES = [Path(__file__).resolve().with_name(name)
                   for name in ("fmu_build.py", "fmu_table.py", "fmu_xml.py", "units.py")]


def _framework_files(fmi_version: int = 2) -> list[Path]:
    """The framework's files an FMU of that version carries: all but the other versions' FMI layers."""
    others = {name for version, name in API_SOURCES.items() if version != fmi_version}
    return sorted(p for p in FRAMEWORK_DIR.iterdir() if p.suffix in (".c", ".h") and p.name not in others)


def source_hash(folder: Path, fmi_version: int = 2) -> str:
    """Content hash of everything one FMU is built from: its model folder, the framework files of its
    FMI version, this generator. The folder's path is part of it, so same-named models of two sets
    differ."""
    folder = Path(folder).resolve()
    if not folder.is_dir():
        raise BuildError(f"{_shown(folder)}: no such model folder")
    digest = hashlib.sha256(f"FMI {_check_version(fmi_version)}.0".encode())
    files = sorted(p for p in folder.rglob("*") if p.is_file())
    for path in files + _framework_files(fmi_version) + GENERATOR_FILES:
        digest.update(_shown(path).encode())
        digest.update(path.read_bytes())
    digest.update(sys.platform.encode())
    return digest.hexdigest()


def _instantiation_token(table: ModelTable, model_c: bytes, fmi_version: int) -> str:
    digest = hashlib.sha256((table.folder / "variables.toml").read_bytes() + model_c)
    for path in _framework_files(fmi_version):
        digest.update(path.read_bytes())
    if fmi_version != 2:
        digest.update(f"FMI {fmi_version}.0".encode())
    return "{" + str(uuid.UUID(digest.hexdigest()[:32])) + "}"


# a definition of an optional hook in model.c (a line that starts it)
_ON_CALL_DEFINITION = re.compile(rb"^[ \t]*FwStatus[ \t]+model_on_call[ \t]*\(", re.MULTILINE)
_EXACT_STEP_DEFINITION = re.compile(rb"^[ \t]*int[ \t]+model_exact_step[ \t]*\(", re.MULTILINE)


def _check_optional_hooks(table: ModelTable, model_c: bytes) -> None:
    """model.c defines model_on_call exactly when its table says ``[model] on_call = true``, and
    model_exact_step exactly when it says ``[solver] method = "exact"``: a hook the framework would never
    call, or a call of one not defined, is an error of the model folder."""
    where = f"{_shown(table.folder)}/"
    for hook, declared, line in (("model_on_call", table.on_call, "[model] on_call = true"),
                                 ("model_exact_step", table.exact_step, '[solver] method = "exact"')):
        pattern = _ON_CALL_DEFINITION if hook == "model_on_call" else _EXACT_STEP_DEFINITION
        defined = pattern.search(model_c) is not None
        if defined and not declared:
            raise BuildError(f"{where}model.c defines {hook}, but variables.toml does not say {line} "
                             "(the framework would never call it)")
        if declared and not defined:
            raise BuildError(f"{where}variables.toml says {line}, but model.c defines no {hook}")


def _stage(folder: Path, staging: Path, fmi_version: int) -> ModelTable:
    table = load_table(folder)
    refused = _versions_refused(folder, fmi_version)
    if refused:
        raise BuildError(refused)
    model_c = (folder / "model.c").read_bytes()
    _check_optional_hooks(table, model_c)
    token = _instantiation_token(table, model_c, fmi_version)
    sources = staging / "sources"
    sources.mkdir(parents=True)
    for path in _framework_files(fmi_version):
        shutil.copy2(path, sources / path.name)
    shutil.copy2(folder / "model.c", sources / "model.c")
    (sources / "model_variables.h").write_text(generate_header(table, token))
    (sources / "model_table.c").write_text(generate_table_source(table))
    if fmi_version == 3:  # FMI 3.0 lists the sources in a build description of their own
        (sources / "buildDescription.xml").write_text(fmu_xml.generate_build_description(table, source_files(3)))
    docs = staging / "documentation"
    docs.mkdir()
    for path in folder.iterdir():
        if path.suffix in (".mo", ".md", ".toml"):
            shutil.copy2(path, docs / path.name)
    (staging / "modelDescription.xml").write_text(generate_model_description(table, token, fmi_version))
    return table


def _compile(staging: Path, build_dir: Path) -> None:
    """Compile the platform binary with fmpy's CMake project (C99, linked against libm; on Linux a symbol
    left undefined is a link error, not a failure when an importer loads the FMU)."""
    from fmpy.build import build_platform_binary

    options = {"CMAKE_C_STANDARD:STRING": "99", "CMAKE_C_STANDARD_LIBRARIES:STRING": "-lm"}
    if sys.platform.startswith("linux"):
        options["CMAKE_SHARED_LINKER_FLAGS:STRING"] = "-Wl,--no-undefined"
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


def build_fmu(folder: Path, out_dir: Path | None = None, fmi_version: int = 2) -> Path:
    """Build one FMU (FMI 2.0, or 3.0 with ``fmi_version=3``) from the model folder ``folder`` into
    ``out_dir`` (default: the set's :func:`default_out_dir` of that version) and return its path.
    Does not record the content hash: use :func:`ensure_built` for that."""
    folder = Path(folder).resolve()
    _check_version(fmi_version)
    if not (folder / "variables.toml").is_file():
        raise BuildError(f"{_shown(folder)}/: not a model folder (no variables.toml)")
    identifier = _identifier(folder / "variables.toml")
    refused = _versions_refused(folder, fmi_version)
    if refused:
        raise BuildError(refused)
    out_dir = Path(out_dir) if out_dir is not None else default_out_dir(folder.parent, fmi_version)
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f"cosim-build-{identifier}-") as tmp:
        staging = Path(tmp) / identifier
        _stage(folder, staging, fmi_version)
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


def _record_key(identifier: str, fmi_version: int) -> str:
    """The hash record's key: the identifier (FMI 2.0), with the version for FMI 3.0 (one record per
    version even where both share an output directory)."""
    return identifier if fmi_version == 2 else f"{identifier} (FMI {fmi_version}.0)"


def _stale(out_dir: Path, folders: dict[str, Path], identifiers, fmi_version: int) -> list[str]:
    recorded = _read_hashes(out_dir)
    return [
        identifier for identifier in identifiers
        if recorded.get(_record_key(identifier, fmi_version)) != source_hash(folders[identifier], fmi_version)
        or not (out_dir / f"{identifier}.fmu").is_file()
    ]


def ensure_built(identifiers=None, out_dir: Path | None = None, force: bool = False, log=None,
                 source_dir: Path = MODELS_SRC, fmi_version: int = 2) -> list[Path]:
    """Build the FMUs of the set ``source_dir`` whose sources changed since their last build
    (content hash, recorded in ``out_dir``) and return the paths of all requested FMUs, in the
    order requested (default: every model of the set that builds as ``fmi_version``, sorted by
    identifier; one that does not, asked for by name, is an error). ``fmi_version`` 2 (FMI 2.0) or 3
    (FMI 3.0); ``out_dir`` defaults to :func:`default_out_dir` of the set and version. A lock file
    serialises concurrent builders (pytest workers, sweeps)."""
    import fcntl

    _check_version(fmi_version)
    folders = model_folders(source_dir)
    if not folders:
        raise BuildError(f"{_shown(source_dir)}/ holds no models (no */variables.toml)")
    if isinstance(identifiers, str):
        identifiers = [identifiers]
    if not identifiers:
        identifiers = model_identifiers(source_dir, fmi_version)
        if not identifiers:
            raise BuildError(f"no model of {_shown(source_dir)}/ builds as FMI {fmi_version}.0")
    identifiers = list(identifiers)
    unknown = [i for i in identifiers if i not in folders]
    if unknown:
        raise BuildError(f"unknown model {unknown}; the models of {_shown(source_dir)}/ are {list(folders)}")
    for identifier in identifiers:
        refused = _versions_refused(folders[identifier], fmi_version)
        if refused:
            raise BuildError(refused)
    out_dir = Path(out_dir) if out_dir is not None else default_out_dir(source_dir, fmi_version)
    log = log or (lambda msg: print(msg, file=sys.stderr))
    out_dir.mkdir(parents=True, exist_ok=True)
    version = "" if fmi_version == 2 else f" (FMI {fmi_version}.0)"
    if force or _stale(out_dir, folders, identifiers, fmi_version):
        with open(out_dir / ".build.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            # another process may have built them meanwhile
            stale = identifiers if force else _stale(out_dir, folders, identifiers, fmi_version)
            for identifier in stale:
                log(f"building {identifier}.fmu{version} from {_shown(folders[identifier])}/")
                build_fmu(folders[identifier], out_dir, fmi_version)
                recorded = _read_hashes(out_dir)
                recorded[_record_key(identifier, fmi_version)] = source_hash(folders[identifier], fmi_version)
                (out_dir / HASH_FILE).write_text(json.dumps(recorded, indent=2, sort_keys=True))
    return [out_dir / f"{identifier}.fmu" for identifier in identifiers]


def fmu_path(identifier: str, source_dir: Path = MODELS_SRC, fmi_version: int = 2) -> Path:
    """Path of a built FMU of a set by model identifier, building it first when its sources changed."""
    return ensure_built([identifier], source_dir=source_dir, fmi_version=fmi_version)[0]
