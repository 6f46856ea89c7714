"""The variable table of a model folder, ``variables.toml``: read, checked, resolved.

One ``[[variable]]`` row per variable, in value-reference order; keys are the fields of
:class:`Variable`. ``type`` is one of FMI 2.0's Real (default), Integer, Boolean, String and
Enumeration, which an FMI 3.0 build maps to Float64, Int32, Boolean, String and Enumeration (its
values Int64), or one of FMI 3.0's own: Float32, Int8, UInt8, Int16, UInt16, UInt32, Int64, UInt64
and Binary:

- a Real or Float32 needs a ``unit`` from ``cosim/units.py``; ``unit = ""`` declares none (no unit
  attribute); no other type has a unit;
- an Enumeration has ``items = ["red", "green", "blue"]`` (values 1..n) and/or a ``declared_type``
  naming its type (default ``<name>_type``); variables of one declared type share its items, given
  once; its start is a value or an item name;
- a String is a parameter, an input or an output (the framework owns its memory; a model assigns only
  outputs), its start a string; a Binary the same, its start hex digits (``start = "0aff"``);
- an integer type's start and limits lie in its range (Integer: 32 bits; TOML integers are 64-bit
  signed, so a UInt64 start above 2**63 - 1 cannot be written);
- ``dimensions = [3]`` or ``[2, 2]`` makes an FMI 3.0 array (of a float, integer or Boolean type; not a
  state), its start a list of the elements (nested by rows, or flat in row-major order) or one value
  for all; the C member is an array ``double name[2][2]``;
- a local may declare ``initial = "exact"`` or ``"approx"`` with a start value: settable before the
  end of initialization (exact) or before initialization (approx), as FMI 2.0 has it;
- ``min``, ``max`` and ``positive`` are for the float and integer types, ``state`` and ``nominal`` for a
  scalar Real.

``[model] fmi`` lists the FMI versions the model builds as, ``[2, 3]`` by default; a model with an FMI
3.0-only type or an array must say ``fmi = [3]``. ``[model] on_call = true`` says that ``model.c``
defines the optional hook ``model_on_call`` (``fmu_framework.h``), which the framework then calls before
each FMI call it carries out; without it (``false``, the default) the model defines no such hook and
every call goes on as if it had returned FW_OK.

``[[storage]]`` rows (``name``, ``length``, ``description``) declare arrays of doubles that are the model's
own and no FMI variable: a history kept per element (a groove's depth per angle), a table computed
once. They are members of ``ModelVariables`` after the variables (``double name[length]``), so an FMU
state saves, restores and serializes them; instantiation and reset zero them; no model description
names them.

``[solver]`` gives the framework's two generated parameters their defaults: ``method`` ``"rk4"``
(default), ``"sdirk3"`` or ``"exact"`` (``solver_method`` 1, 2, 3) and ``step`` (``solver_step`` [s]).
``"exact"`` says that ``model.c`` defines the optional hook ``model_exact_step`` (``fmu_framework.h``):
the model's own exact solution over a whole doStep (``solver_step`` is then not used), its default;
``solver_method`` then accepts 3 besides the framework's RK4 and SDIRK3, which stay selectable. A model
without it declares ``solver_method`` in [1, 2].

:mod:`cosim.fmu_build` generates the C sources and (through :mod:`cosim.fmu_xml`) the model
description from the checked table.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from .units import UNITS

SOLVER_METHODS = {"rk4": 1, "sdirk3": 2, "exact": 3}

FMI2_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration")
FMI3_ONLY_TYPES = ("Float32", "Int8", "UInt8", "Int16", "UInt16", "UInt32", "Int64", "UInt64", "Binary")
TYPES = FMI2_TYPES + FMI3_ONLY_TYPES
FMI3_NAMES = {"Real": "Float64", "Integer": "Int32"}  # an FMI 3.0 build's name of a type, where it differs
FLOAT_TYPES = ("Real", "Float32")
INT_RANGES = {"Integer": (-2**31, 2**31 - 1), "Int8": (-2**7, 2**7 - 1), "UInt8": (0, 2**8 - 1),
              "Int16": (-2**15, 2**15 - 1), "UInt16": (0, 2**16 - 1), "UInt32": (0, 2**32 - 1),
              "Int64": (-2**63, 2**63 - 1), "UInt64": (0, 2**64 - 1)}
ARRAY_TYPES = FLOAT_TYPES + tuple(INT_RANGES) + ("Boolean",)
FLOAT32_MAX = 3.4028234663852886e38
FMI_VERSIONS = (2, 3)
CAUSALITIES = ("parameter", "calculatedParameter", "input", "output", "local")
VARIABILITIES = ("fixed", "tunable", "discrete", "continuous")
_NUMERIC_ONLY = ("min", "max", "positive")  # keys of the float and integer types only


class BuildError(RuntimeError):
    """A model source is inconsistent or the compiler failed; the message says where."""


@dataclass(frozen=True)
class Storage:
    """A ``[[storage]]`` row: an array of doubles of the model's own (no FMI variable)."""

    name: str
    length: int
    description: str


def _load_storage(path: Path, rows: list, names: set[str]) -> list[Storage]:
    out = []
    for k, row in enumerate(rows):
        where = f"{path}: storage '{row.get('name', f'#{k + 1}')}'"
        if set(row) != {"name", "length", "description"}:
            raise BuildError(f"{where}: a storage row has exactly the keys name, length and description")
        name, length = row["name"], row["length"]
        if not (isinstance(name, str) and name.isascii() and name.isidentifier()):
            raise BuildError(f"{where}: the name must be a C identifier (it names a struct member)")
        if name in names:
            raise BuildError(f"{where}: the name is taken by a variable or another storage row")
        if not (isinstance(length, int) and not isinstance(length, bool) and 1 <= length <= 1_000_000):
            raise BuildError(f"{where}: length must be a whole number from 1 to 1000000, got {length!r}")
        names.add(name)
        out.append(Storage(name, length, str(row["description"])))
    return out


@dataclass
class Variable:
    name: str
    type: str
    causality: str
    variability: str
    description: str
    unit: str = ""                     # Real and Float32 only; "" = none (no unit attribute)
    start: float | int | bool | str | list | None = None  # an array's: the flat list of its elements
    min: float | None = None
    max: float | None = None
    positive: bool = False
    state: bool = False
    nominal: float = 1.0
    depends: list[str] = field(default_factory=list)  # inputs this output feeds through from
    initial: str | None = None         # a local's: "exact" or "approx" (settable before initialization)
    items: list[str] | None = None     # an Enumeration's item names, values 1..n
    declared_type: str | None = None   # an Enumeration's type name (shared by variables that give it)
    dimensions: list[int] | None = None  # an FMI 3.0 array's extents (row-major); None for a scalar

    @property
    def size(self) -> int:
        """The number of values: 1, or an array's elements."""
        return math.prod(self.dimensions) if self.dimensions else 1

    @property
    def fmi3_only(self) -> bool:
        """A type or an array FMI 2.0 cannot carry."""
        return self.type in FMI3_ONLY_TYPES or self.dimensions is not None

    @property
    def fmi3_type(self) -> str:
        """The type's name in an FMI 3.0 model description."""
        return FMI3_NAMES.get(self.type, self.type)

    @property
    def initial_attr(self) -> str | None:
        """FMI 2.0 ``initial``: none for an input, exact for a parameter, else as given or calculated."""
        if self.causality == "input":
            return None
        if self.causality == "parameter":
            return "exact"
        return self.initial or "calculated"

    @property
    def has_start(self) -> bool:
        return self.causality in ("parameter", "input") or self.initial in ("exact", "approx")


@dataclass
class ModelTable:
    identifier: str
    description: str
    folder: Path
    variables: list[Variable]
    feedthrough: bool
    default_step: float
    enumerations: dict[str, list[str]] = field(default_factory=dict)  # declared type -> item names
    fmi_versions: tuple[int, ...] = FMI_VERSIONS  # what it builds as ([model] fmi)
    on_call: bool = False  # model.c defines the hook model_on_call ([model] on_call)
    exact_step: bool = False  # model.c defines the hook model_exact_step ([solver] method = "exact")
    storage: list[Storage] = field(default_factory=list)  # [[storage]]: the model's own arrays, no FMI variables

    @property
    def states(self) -> list[Variable]:
        return [v for v in self.variables if v.state]

    def index(self, name: str) -> int:
        for k, v in enumerate(self.variables):
            if v.name == name:
                return k
        raise KeyError(name)


def _default_variability(causality: str, vtype: str) -> str:
    if causality in ("parameter", "calculatedParameter"):
        return "fixed"
    return "continuous" if vtype in FLOAT_TYPES else "discrete"


def _flat(value) -> list:
    """A nested list (rows of an array's start) flattened in row-major order."""
    if isinstance(value, list):
        return [x for item in value for x in _flat(item)]
    return [value]


def _check_value(where: str, vtype: str, value) -> None:
    """One start value (an array's element) of a float, integer or Boolean type."""
    if vtype in FLOAT_TYPES:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise BuildError(f"{where}: the start value must be a number (type {vtype})")
        if vtype == "Float32" and not abs(value) <= FLOAT32_MAX:
            raise BuildError(f"{where}: start {value!r} is not a finite Float32")
    elif vtype in INT_RANGES:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or value != int(value):
            raise BuildError(f"{where}: the start value must be an integer (type {vtype}), got {value!r}")
        lo, hi = INT_RANGES[vtype]
        if not lo <= int(value) <= hi:
            raise BuildError(f"{where}: start {int(value)} is out of the range [{lo}, {hi}] of {vtype}")
    elif vtype == "Boolean" and value not in (True, False, 0, 1):
        raise BuildError(f"{where}: the start value of a Boolean is true or false, got {value!r}")


def _check_array(where: str, row: dict) -> None:
    dims, start = row["dimensions"], row.get("start")
    if not (isinstance(dims, list) and dims and all(isinstance(d, int) and not isinstance(d, bool) and d > 0
                                                    for d in dims)):
        raise BuildError(f"{where}: dimensions must be a list of positive integers, e.g. [3] or [2, 2]")
    if row["type"] not in ARRAY_TYPES:
        raise BuildError(f"{where}: an array is of a float, integer or Boolean type, not {row['type']}")
    if row.get("state") or "nominal" in row:
        raise BuildError(f"{where}: an array cannot be a state")
    if start is not None:
        values = _flat(start)
        if isinstance(start, list) and len(values) != math.prod(dims):
            raise BuildError(f"{where}: {len(values)} start values for {math.prod(dims)} elements {dims}")
        for value in values:
            _check_value(where, row["type"], value)


def _check_row(where: str, row: dict) -> None:
    """The per-type rules of one row of variables.toml (``row`` with type and variability filled in)."""
    vtype, causality, start = row["type"], row["causality"], row.get("start")
    if vtype not in TYPES:
        raise BuildError(f"{where}: type '{vtype}' is none of {sorted(TYPES)}")
    if causality not in CAUSALITIES or row["variability"] not in VARIABILITIES:
        raise BuildError(f"{where}: causality '{causality}' / variability '{row['variability']}' unknown")
    if row["variability"] == "continuous" and vtype not in FLOAT_TYPES:
        raise BuildError(f"{where}: only a Real or Float32 can be continuous")
    if vtype in FLOAT_TYPES:
        if "unit" not in row:
            raise BuildError(f"{where}: a {vtype} needs a unit (unit = \"\" for none)")
        if row["unit"] and row["unit"] not in UNITS:
            raise BuildError(f"{where}: unit '{row['unit']}' is not in cosim/units.py")
    elif "unit" in row:
        raise BuildError(f"{where}: only a Real has a unit (and an FMI 3.0 Float32)")
    if vtype != "Enumeration" and ("items" in row or "declared_type" in row):
        raise BuildError(f"{where}: only an Enumeration has items and a declared_type")
    if vtype not in FLOAT_TYPES + tuple(INT_RANGES) and any(key in row for key in _NUMERIC_ONLY):
        raise BuildError(f"{where}: min, max and positive are for Real and Integer variables "
                         "(and FMI 3.0's other float and integer types)")
    if vtype != "Real" and (row.get("state") or "nominal" in row):
        raise BuildError(f"{where}: only a Real can be a state (with a nominal)")
    if vtype in ("String", "Binary"):
        if causality == "local":  # the framework keeps the outputs a model assigns, not its locals
            raise BuildError(f"{where}: a {vtype} must be a parameter, input or output")
        if start is not None and not isinstance(start, str):
            raise BuildError(f"{where}: the start value of a {vtype} is a string"
                             + (" of hex digits" if vtype == "Binary" else ""))
        if vtype == "Binary" and start is not None:
            try:
                bytes.fromhex(start)
            except ValueError:
                raise BuildError(f"{where}: the start value of a Binary is a string of hex digits, "
                                 f"two per byte, got {start!r}") from None
    elif isinstance(start, str) and vtype != "Enumeration":
        raise BuildError(f"{where}: the start value must be a number (type {vtype})")
    if "dimensions" in row:
        _check_array(where, row)
    elif start is not None and vtype not in ("String", "Binary", "Enumeration"):
        if isinstance(start, list):
            raise BuildError(f"{where}: a list of start values needs dimensions (an FMI 3.0 array)")
        _check_value(where, vtype, start)
    for key in ("min", "max"):
        if key in row and vtype in INT_RANGES:
            _check_value(f"{where}: {key}", vtype, row[key])
    # the declared range is the range the FMU accepts: "positive" refuses 0, and an FMI min is inclusive
    if row.get("positive") and vtype in FLOAT_TYPES and not (isinstance(row.get("min"), (int, float))
                                                            and row["min"] > 0):
        raise BuildError(f"{where}: positive = true needs a min > 0 (FMI's min is inclusive: a min of 0 would "
                         "declare 0 accepted, which the FMU refuses); declare the smallest value it accepts")
    if row.get("positive") and vtype in INT_RANGES and isinstance(row.get("min"), int) and row["min"] < 1:
        raise BuildError(f"{where}: positive = true and min = {row['min']}: a positive integer is at least 1")
    initial = row.get("initial")
    if initial is not None:
        if causality != "local" or initial not in ("exact", "approx", "calculated"):
            raise BuildError(f"{where}: initial = \"exact\", \"approx\" or \"calculated\" is for a local only")
        if initial != "calculated" and start is None:
            raise BuildError(f"{where}: initial = \"{initial}\" needs a start value")
    if causality in ("parameter", "input") and start is None:
        raise BuildError(f"{where}: {causality} needs a start value")


def fmi_versions_of(path: Path, model: dict) -> tuple[int, ...]:
    versions = model.get("fmi", list(FMI_VERSIONS))
    if not (isinstance(versions, list) and versions and set(versions) <= set(FMI_VERSIONS)
            and len(set(versions)) == len(versions)):
        raise BuildError(f"{path}: [model] fmi must list the FMI versions it builds as: [2], [3] or [2, 3]; "
                         f"got {versions!r}")
    return tuple(sorted(versions))


def _resolve_enumerations(path: Path, variables: list[Variable]) -> dict[str, list[str]]:
    """Declared type -> items: each Enumeration gives items, a declared_type, or both (a type's items
    given once serve every variable of it). Start values given as item names become their values."""
    types: dict[str, list[str]] = {}
    enums = [v for v in variables if v.type == "Enumeration"]
    for v in enums:
        if v.items is None:
            continue
        if not v.items or not all(isinstance(i, str) and i for i in v.items) or len(set(v.items)) != len(v.items):
            raise BuildError(f"{path}: variable '{v.name}': items must be distinct non-empty names")
        v.declared_type = v.declared_type or f"{v.name}_type"
        if types.setdefault(v.declared_type, v.items) != v.items:
            raise BuildError(f"{path}: variable '{v.name}': type '{v.declared_type}' has other items elsewhere")
    for v in enums:
        if v.declared_type not in types:
            raise BuildError(f"{path}: variable '{v.name}': no items for type '{v.declared_type}'")
        items = types[v.declared_type]
        if isinstance(v.start, str):
            if v.start not in items:
                raise BuildError(f"{path}: variable '{v.name}': start '{v.start}' is none of {items}")
            v.start = items.index(v.start) + 1
        if v.start is not None and not 1 <= v.start <= len(items):
            raise BuildError(f"{path}: variable '{v.name}': start {v.start} is no item value 1..{len(items)}")
    return types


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
    allowed = set(Variable.__dataclass_fields__)
    for k, row in enumerate(data.get("variable", [])):
        where = f"{path}: variable '{row.get('name', f'#{k + 1}')}'"
        unknown = set(row) - allowed
        if unknown:
            raise BuildError(f"{where} has unknown keys {sorted(unknown)}")
        if not all(key in row for key in ("name", "causality", "description")):
            raise BuildError(f"{where}: name, causality and description are required")
        if not (row["name"].isascii() and row["name"].isidentifier()):
            raise BuildError(f"{where}: the name must be a C identifier (it names a struct member)")
        row = dict(row)
        row.setdefault("type", "Real")
        row.setdefault("variability", _default_variability(row["causality"], row["type"]))
        _check_row(where, row)
        if "dimensions" in row and row.get("start") is not None:  # the flat list of every element's start
            values = _flat(row["start"])
            row["start"] = values if isinstance(row["start"], list) else values * math.prod(row["dimensions"])
        variables.append(Variable(**row))
    enumerations = _resolve_enumerations(path, variables)
    versions = fmi_versions_of(path, model)
    on_call = model.get("on_call", False)
    if not isinstance(on_call, bool):
        raise BuildError(f"{path}: [model] on_call must be true or false, got {on_call!r}")
    for v in variables:
        if v.fmi3_only and 2 in versions:
            what = f"an array (dimensions {v.dimensions})" if v.dimensions else f"of type {v.type}"
            raise BuildError(f"{path}: variable '{v.name}' is {what}, which exists in FMI 3.0 only: the model "
                             "must say [model] fmi = [3]")
        if v.name == "time" and 3 in versions:
            raise BuildError(f"{path}: 'time' is the name of FMI 3.0's independent variable: rename the variable")
    # every model has the framework's two solver parameters
    method = solver.get("method", "rk4")
    if method not in SOLVER_METHODS:
        raise BuildError(f"{path}: [solver] method must be one of {', '.join(map(repr, SOLVER_METHODS))}, "
                         f"got {method!r}")
    exact = method == "exact"
    variables.append(
        Variable(
            "solver_step", "Real", "parameter", "fixed",
            "internal integrator substep; the macro step is split into ceil(H/solver_step) equal substeps"
            + (" (not used by solver_method 3, the exact step over the whole macro step)" if exact else ""),
            # min: declared as accepted (an FMI min is inclusive, so "positive" alone would declare 0);
            # 1 ns is a judgement: a 1 ms macro step in a million substeps
            unit="s", start=float(solver.get("step", 1e-5)), positive=True, min=1e-9,
        )
    )
    variables.append(
        Variable(
            "solver_method", "Integer", "parameter", "fixed",
            "internal integrator: 1 = explicit RK4, 2 = L-stable SDIRK3 (Alexander) with Newton"
            + (", 3 = the model's exact solution over each macro step (inputs held)" if exact else ""),
            start=float(SOLVER_METHODS[method]), min=1, max=3 if exact else 2,
        )
    )
    names = [v.name for v in variables]
    if len(set(names)) != len(names):
        raise BuildError(f"{path}: duplicate variable names")
    for v in variables:
        for dep in v.depends:
            if dep not in names:
                raise BuildError(f"{path}: output '{v.name}' depends on unknown variable '{dep}'")
    storage = _load_storage(path, data.get("storage", []), set(names))
    return ModelTable(
        identifier=model["identifier"],
        description=model["description"],
        folder=folder,
        variables=variables,
        feedthrough=any(v.depends for v in variables if v.causality == "output"),
        default_step=float(model.get("default_step", 1e-3)),
        enumerations=enumerations,
        fmi_versions=versions,
        on_call=on_call,
        exact_step=exact,
        storage=storage,
    )
