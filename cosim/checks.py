"""Checks of user files (scenarios, sweep specs): one helper for every key and value, so that every
mistake reads the same way — the file, the key path, the line, what was expected and, for a
misspelt name, the nearest valid one.

A key path is written as the user would find it in the file: ``simulation.step``,
``components.spring.parameters.stiffness``, ``parameters."spring.seed".min``,
``events[2].time``, ``connections[3]``. :func:`line_of` finds its line in the TOML text.
"""

from __future__ import annotations

import difflib
import math
import re
import tomllib
from pathlib import Path


class ScenarioError(ValueError):
    """A user mistake in a scenario or sweep spec: file, key path, line and what was expected."""

    def __init__(self, file: str | Path | None, key: str, message: str, line: int | None = None):
        self.file, self.key, self.line, self.message = (str(file) if file else "<scenario>"), key, line, message
        where = self.file + (f":{line}" if line else "")
        super().__init__(f"{where}: {key}: {message}" if key else f"{where}: {message}")


def nearest(word: str, candidates) -> str:
    """' (did you mean 'x'?)' for the closest candidate, or ''."""
    match = difflib.get_close_matches(str(word), sorted(map(str, candidates)), n=1, cutoff=0.5)
    return f" (did you mean '{match[0]}'?)" if match else ""


def read_toml(source: str | Path, what: str) -> tuple[dict, str, Path | None]:
    """(data, text, path) of a TOML file or of TOML text. A Path, or a str of one line that ends in
    .toml, names an existing file or has no '=' (so cannot be TOML text of a key), is a file: one that
    does not exist, is a folder, cannot be read or is not UTF-8 is a ScenarioError naming it, as is
    invalid TOML (with its line)."""
    path = None
    if isinstance(source, Path) or (isinstance(source, str) and "\n" not in source and (
            source.endswith(".toml") or "=" not in source or _is_file(source))):
        path = Path(source)
        text = _file_text(path, what)
    else:
        text = str(source)
    try:
        return tomllib.loads(text), text, path
    except tomllib.TOMLDecodeError as exc:
        line = re.search(r"line (\d+)", str(exc))
        raise ScenarioError(path, "", f"not valid TOML: {exc}", int(line.group(1)) if line else None) from exc


def _is_file(text: str) -> bool:
    try:
        return Path(text).is_file()
    except OSError:  # e.g. a name too long for the file system: TOML text, not a path
        return False


def _file_text(path: Path, what: str) -> str:
    """The text of a user file; TOML is UTF-8 (TOML 1.0), so other bytes are an error naming the line."""
    try:
        data = path.read_bytes()
    except IsADirectoryError:
        raise ScenarioError(path, "", f"is a folder, not a {what}") from None
    except (FileNotFoundError, NotADirectoryError):
        raise ScenarioError(path, "", f"no such {what}") from None
    except OSError as exc:
        raise ScenarioError(path, "", f"cannot read the {what}: {exc.strerror or exc}") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise ScenarioError(path, "", f"not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start}); "
                            f"a {what} is TOML, which is UTF-8: save it as UTF-8", line) from None


_PART = re.compile(r'"([^"]*)"|([^.\[\]"]+)|\[(\d+)\]')


def key_parts(key: str) -> list:
    """'components.spring.parameters.k' -> ['components', 'spring', 'parameters', 'k'];
    'parameters."spring.seed".min' -> ['parameters', 'spring.seed', 'min']; 'events[2].time' ->
    ['events', 2, 'time'] (an int is the index into an array of tables)."""
    parts: list = []
    for quoted, bare, index in _PART.findall(key):
        parts.append(int(index) if index else (quoted if quoted or not bare else bare))
    return parts


def line_of(text: str, key: str, needle: str | None = None) -> int | None:
    """Best-effort line of a key path in TOML text: the most specific [header] (or the n-th
    [[header]] of an array of tables) that prefixes the path, then the first line after it that
    assigns the path's last name — or, with `needle`, that contains `needle`."""
    parts = key_parts(key)
    names = [p for p in parts if isinstance(p, str)]
    lines = text.splitlines()
    start, depth = 0, 0
    seen: dict[tuple, int] = {}
    for i, line in enumerate(lines):
        m = re.match(r"\s*(\[\[?)\s*([^\]]+?)\s*\]\]?\s*(#.*)?$", line)
        if not m:
            continue
        header = tuple(h.strip().strip('"') for h in m.group(2).split("."))
        occurrence = seen.get(header, -1) + 1
        seen[header] = occurrence
        # the path with array indices: [[events]] number k matches ['events', k, ...]
        if m.group(1) == "[[":
            wanted = _index_after(parts, header)
            if wanted is not None and wanted != occurrence:
                continue
        if tuple(names[:len(header)]) == header and len(header) >= depth:
            start, depth = i, len(header)
    last = names[-1] if names else None
    for i in range(start, len(lines)):
        if needle is not None:
            if needle in lines[i]:
                return i + 1
        elif last is not None and re.search(r"(^|[\s{,])\"?" + re.escape(last) + r"\"?\s*=", lines[i]):
            return i + 1
    return start + 1 if depth else None


def _index_after(parts: list, header: tuple) -> int | None:
    names = [p for p in parts if isinstance(p, str)]
    if tuple(names[:len(header)]) != header:
        return None
    seen_names = 0
    for k, p in enumerate(parts):
        if isinstance(p, str):
            seen_names += 1
            if seen_names == len(header):
                nxt = parts[k + 1] if k + 1 < len(parts) else None
                return nxt if isinstance(nxt, int) else None
    return None


def number_problem(value, *, positive: bool = False, integer: bool = False, minimum=None,
                   what: str | None = None) -> str | None:
    """What is wrong with `value` as a finite number (an int with `integer`, > 0 with `positive`,
    >= minimum), or None: the one number check of every user file."""
    kind = what or ("an integer" if integer else "a number")
    if isinstance(value, bool) or not isinstance(value, (int, float)) or (integer and not isinstance(value, int)):
        return f"expected {kind}, got {value!r}"
    if not math.isfinite(value):
        return f"expected a finite number, got {value!r}"
    if positive and not value > 0:
        return f"expected a value > 0, got {value!r}"
    if minimum is not None and value < minimum:
        return f"expected {kind} >= {minimum}, got {value!r}"
    return None


# the range of each FMI integer type (FMI 3.0's sized integers; FMI 2.0's Integer is a C int)
INTEGER_BOUNDS = {"Integer": (-2**31, 2**31 - 1), "Enumeration": (-2**63, 2**63 - 1),
                  **{f"{sign}Int{bits}": ((0, 2**bits - 1) if sign else (-2**(bits - 1), 2**(bits - 1) - 1))
                     for sign in ("", "U") for bits in (8, 16, 32, 64)}}


def value_problem(spec, ref: str, value) -> str | None:
    """What is wrong with setting `ref` (a variable of VariableSpec `spec`) to `value` (type,
    finiteness, the declared range, an enumeration's items), or None."""
    if not spec.settable:
        article = "an" if spec.causality[0] in "aeiou" else "a"
        return (f"{ref} is {article} {spec.causality} (initial {spec.initial or 'calculated'}): only parameters, "
                "inputs and variables with an exact or approximate start value (states) can be set")
    kind = spec.kind
    if kind == "boolean":
        return None if isinstance(value, bool) else f"{ref} is a Boolean: expected true or false, got {value!r}"
    if kind == "string":
        return None if isinstance(value, str) else f"{ref} is a String: expected a quoted string, got {value!r}"
    if kind == "binary":
        if isinstance(value, str):
            try:
                bytes.fromhex(value)
                return None
            except ValueError:
                pass
        return f"{ref} is a Binary: expected a string of hexadecimal digits, got {value!r}"
    if kind == "clock":
        return f"{ref} is a Clock: cosim does not drive clocks"
    if kind == "enumeration":
        names = {name: number for name, number in spec.items}
        if isinstance(value, str):
            return None if value in names else f"{ref} is the enumeration {spec.declared_type}: expected one of " \
                                               f"{sorted(names)} or their values, got {value!r}"
        if names and isinstance(value, int) and not isinstance(value, bool) and value not in names.values():
            return (f"{value!r} is not a value of the enumeration {spec.declared_type} of {ref} "
                    f"({', '.join(f'{n} = {v}' for n, v in spec.items)})")
    integer = kind != "real"
    what = f"an integer ({ref} is an {spec.type})" if integer else f"a number ({ref} [{spec.unit}] is a Real)"
    problem = number_problem(value, integer=integer, what=what)
    if problem:
        return problem
    low, high = INTEGER_BOUNDS.get(spec.type, (None, None))
    if low is not None and not low <= value <= high:
        return f"{value!r} does not fit {ref}, an {spec.type} ({low} to {high})"
    if (spec.min is not None and value < spec.min) or (spec.max is not None and value > spec.max):
        lo = "-inf" if spec.min is None else f"{spec.min:g}"
        hi = "inf" if spec.max is None else f"{spec.max:g}"
        return f"{value!r} is outside the declared range [{lo}, {hi}] {spec.unit} of {ref}"
    return None


def connection_problem(left: str, src, right: str, dst,
                       unit_definitions: dict | None = None) -> str | None:
    """What forbids connecting output `src` to input `dst`, or None: the kinds must agree (Real to
    Real — Float32 and Float64 alike —, integers to integers, Boolean, String, Binary, an Enumeration
    to one of the same type), and Real units must measure the same quantity unless one declares none
    (`src`, `dst`: their VariableSpecs)."""
    from .units import same_dimension

    if src.kind != dst.kind:
        return (f"type mismatch: {left} is {src.type}, {right} is {dst.type}; a connection joins variables of one "
                "kind (Real, integer, Boolean, String, Enumeration)")
    if src.kind == "integer" and src.type != dst.type:
        (low, high), (target_low, target_high) = INTEGER_BOUNDS[src.type], INTEGER_BOUNDS[dst.type]
        if low < target_low or high > target_high:
            return (f"{left} is an {src.type}, {right} an {dst.type}: a value of the first may not fit the second "
                    "(an integer connection may widen, not narrow)")
    if src.kind == "enumeration" and src.declared_type != dst.declared_type:
        return f"type mismatch: {left} is the enumeration {src.declared_type}, {right} is {dst.declared_type}"
    if src.kind == "real" and src.unit and dst.unit and not same_dimension(src.unit, dst.unit, unit_definitions):
        return f"unit mismatch: {left} is in [{src.unit}], {right} in [{dst.unit}]"
    return None


class Checker:
    """Errors and value checks for one user file (its path and text, for line numbers)."""

    def __init__(self, path: Path | None, text: str):
        self.path, self.text = path, text

    def error(self, key: str, message: str, needle: str | None = None, line_key: str | None = None) -> ScenarioError:
        """A ScenarioError at `key` (its line looked up by `line_key` when given)."""
        return ScenarioError(self.path, key, message, self.line(line_key if line_key is not None else key, needle))

    def line(self, key: str, needle: str | None = None) -> int | None:
        """The line of `key` (or of `needle` within its table) in the file, None for text without a file."""
        return line_of(self.text, key, needle) if self.path else None

    def table(self, value, key: str, what: str, allowed=None) -> dict:
        """`value` must be a table; with `allowed`, every key of it must be one of them."""
        if not isinstance(value, dict):
            raise self.error(key, f"expected a table ({what}), got {value!r}")
        if allowed is not None:
            for name in value:
                if name not in allowed:
                    raise self.error(join(key, name), f"unknown key{nearest(name, allowed)}; {what} takes "
                                     f"{sorted(allowed)}")
        return value

    def require(self, table: dict, names, key: str, what: str) -> None:
        for name in names:
            if name not in table:
                raise self.error(join(key, name), f"missing; {what} needs {sorted(names)}", line_key=key)

    def number(self, value, key: str, *, positive: bool = False, integer: bool = False, minimum=None,
               what: str | None = None, needle: str | None = None):
        """A finite number (an int with `integer`), > 0 with `positive`, >= minimum."""
        problem = number_problem(value, positive=positive, integer=integer, minimum=minimum, what=what)
        if problem:
            raise self.error(key, problem, needle)
        return value

    def interval(self, table, key: str, what: str, needle: str | None = None) -> tuple[float, float]:
        """(low, high) of a table { min = ..., max = ... }, either optional (-inf, +inf), at least one
        given, both finite and min < max."""
        shape = f"{what}: {{ min = ..., max = ... }} (either optional)"
        if not self.table(table, key, shape, ("min", "max")):
            raise self.error(key, f"empty; {shape}", needle)
        low, high = (self.number(table[side], join(key, side), needle=needle) if side in table else default
                     for side, default in (("min", -math.inf), ("max", math.inf)))
        if not low < high:
            raise self.error(key, f"min ({low:g}) must be below max ({high:g})", needle)
        return float(low), float(high)

    def choice(self, value, choices, key: str, what: str = "one of"):
        if value not in choices or isinstance(value, bool):
            raise self.error(key, f"expected {what} {list(choices)}{nearest(str(value), choices)}, got {value!r}")
        return value

    def boolean(self, value, key: str):
        if not isinstance(value, bool):
            raise self.error(key, f"expected true or false, got {value!r}")
        return value

    def string(self, value, key: str, what: str = "a string"):
        if not isinstance(value, str):
            raise self.error(key, f"expected {what}, got {value!r}")
        return value


def join(prefix: str, name) -> str:
    """The key path of `name` inside the table at `prefix` (names with dots are quoted)."""
    text = f'"{name}"' if isinstance(name, str) and ("." in name or not name) else str(name)
    return f"{prefix}.{text}" if prefix else text


def flatten(table: dict, prefix: str = "", leaf=lambda value: not isinstance(value, dict)) -> dict:
    """{'spring': {'seed': 1}} (TOML's unquoted dotted keys) -> {'spring.seed': 1}."""
    out = {}
    for key, value in table.items():
        name = f"{prefix}{key}"
        if leaf(value):
            out[name] = value
        else:
            out.update(flatten(value, name + ".", leaf))
    return out


def flatten_overrides(table: dict, prefix: str = "") -> dict:
    """Overrides as 'dotted.key' -> value, from TOML's nested tables or quoted dotted keys. A
    'components.NAME.KEY' or 'analysis.signals' given as a table (a component's parameters table,
    say) stays whole: it replaces that table; a quoted key keeps its full path
    ('components.NAME.parameters.X' sets the one parameter)."""
    out: dict = {}
    for key, value in table.items():
        name = f"{prefix}{key}"
        whole = (name.startswith("components.") and len(name.split(".")) >= 3) or name == "analysis.signals"
        if isinstance(value, dict) and value and not whole:
            out.update(flatten_overrides(value, name + "."))
        else:
            out[name] = value
    return out


def named_tables(table) -> dict:
    """A table of tables keyed by dotted names ('component.variable' = { ... }) as name -> its table.
    TOML's unquoted dotted keys (spring.x = {...}, or an override bounds.spring.x.max) nest the name, a
    quoted key ("spring.x" = {...}) does not; both are read, the tables of one name merged (later keys
    win: an override's after the file's). A level whose values are all tables is a part of a name."""
    entries: dict = {}

    def walk(level: dict, prefix: str) -> None:
        for name, value in level.items():
            full = f"{prefix}{name}"
            if isinstance(value, dict) and value and all(isinstance(v, dict) for v in value.values()):
                walk(value, full + ".")
            elif isinstance(value, dict) and isinstance(entries.get(full), dict):
                entries[full] = {**entries[full], **value}
            else:
                entries[full] = value

    if isinstance(table, dict):
        walk(table, "")
    return entries
