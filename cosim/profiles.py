"""Reference profiles r(t) of the scenario's ``[reference]`` table, in the unit of the input they drive.

Each kind takes its own keys (all times in s, values in the input's unit):

| kind | keys |
|---|---|
| constant | value |
| step | initial, final, time |
| sine | offset, amplitude, frequency [Hz], phase [rad] (default 0), start (default 0: before it, offset) |
| ramp | initial, slope [unit/s], start (default 0), final (optional cap) |
| piecewise | times = [...], values = [...] (linear in between, held outside) |
| csv | file (relative to the scenario file), time_column, value_column |
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Callable

import numpy as np

from .checks import nearest, number_problem

PROFILE_KEYS = {
    "constant": ({"value"}, set()),
    "step": ({"initial", "final", "time"}, set()),
    "sine": ({"offset", "amplitude", "frequency"}, {"phase", "start"}),
    "ramp": ({"initial", "slope"}, {"start", "final"}),
    "piecewise": ({"times", "values"}, set()),
    "csv": ({"file", "time_column", "value_column"}, set()),
}


class ProfileError(ValueError):
    """A profile's keys or values are wrong: the message says which and what was expected."""

    def __init__(self, key: str, message: str):
        self.key = key
        super().__init__(message)


def make_profile(spec: dict, locate: Callable[[str], Path]) -> Callable[[float], float]:
    """Build r(t) from one ``[reference]`` table (without its `kind`/`target` keys checked here);
    `locate`: the file a path of the table names (:meth:`cosim.scenario.Scenario.locate`)."""
    kind = spec.get("kind")
    if kind not in PROFILE_KEYS:
        raise ProfileError("kind", f"unknown profile kind {kind!r}; expected one of {sorted(PROFILE_KEYS)}")
    required, optional = PROFILE_KEYS[kind]
    given = set(spec) - {"kind", "target"}
    missing = required - given
    if missing:
        raise ProfileError(sorted(missing)[0], f"profile '{kind}' needs the keys {sorted(required)}; "
                           f"missing {sorted(missing)}")
    extra = given - required - optional
    if extra:
        key = sorted(extra)[0]
        raise ProfileError(key, f"profile '{kind}' has no key '{key}'{nearest(key, required | optional)}; "
                           f"its keys are {sorted(required | optional)}")

    def number(key, default=None, minimum=None):
        value = spec.get(key, default)
        problem = number_problem(value, what=f"a number for '{key}'", minimum=minimum)
        if problem:
            raise ProfileError(key, problem)
        return float(value)

    if kind == "constant":
        value = number("value")
        return lambda t: value
    if kind == "step":
        initial, final, when = number("initial"), number("final"), number("time")
        return lambda t: final if t >= when - 1e-12 else initial
    if kind == "sine":
        offset, amplitude, frequency = number("offset"), number("amplitude"), number("frequency", minimum=0.0)
        phase, start = number("phase", 0.0), number("start", 0.0)
        if not math.isfinite(abs(offset) + abs(amplitude)):  # its peaks
            raise ProfileError("amplitude", f"offset {offset:g} and amplitude {amplitude:g} reach beyond the "
                               "largest float: the profile's values must stay finite")
        omega = 2.0 * math.pi * frequency
        return lambda t: offset + amplitude * math.sin(omega * (t - start) + phase) if t >= start else offset
    if kind == "ramp":
        initial, slope, start = number("initial"), number("slope"), number("start", 0.0)
        final = spec.get("final")
        cap = None if final is None else number("final")

        def ramp(t):
            value = initial + slope * max(0.0, t - start)
            if cap is not None:
                value = min(value, cap) if slope >= 0 else max(value, cap)
            return value

        return ramp
    if kind == "piecewise":
        times, values = spec["times"], spec["values"]
        return _table(times, values, "times", "values")
    # csv
    for key in ("file", "time_column", "value_column"):
        if not isinstance(spec[key], str):
            raise ProfileError(key, f"expected a quoted string for '{key}', got {spec[key]!r}")
    path = locate(spec["file"])
    if not path.is_file():
        raise ProfileError("file", f"reference CSV file {path} does not exist")
    import pandas as pd

    try:
        table = pd.read_csv(path)
    except Exception as exc:
        raise ProfileError("file", f"cannot read {path} as CSV: {exc}") from exc
    for key in ("time_column", "value_column"):
        if spec[key] not in table.columns:
            raise ProfileError(key, f"{path} has no column {spec[key]!r}; its columns are {list(table.columns)}")
    columns = []
    for key in ("time_column", "value_column"):
        numbers = pd.to_numeric(table[spec[key]], errors="coerce")
        unread = table[spec[key]][numbers.isna() & table[spec[key]].notna()]
        if len(unread):  # a text cell: its data row (after the header line)
            raise ProfileError(key, f"column {spec[key]!r} of {path} is not numbers: row {unread.index[0] + 1} "
                               f"is {unread.iloc[0]!r}")
        columns.append(numbers.astype(float).tolist())
    return _table(*columns, "time_column", "value_column")


def _table(times, values, times_key, values_key):
    for key, column in ((times_key, times), (values_key, values)):
        if not isinstance(column, list):
            raise ProfileError(key, f"'{key}' must be a list of numbers, got {column!r}")
        for k, item in enumerate(column):  # numbers only: not "2" or true, which numpy would convert
            if isinstance(item, (bool, np.bool_)) or not isinstance(item, (int, float, np.number)):
                raise ProfileError(key, f"'{key}' must be numbers: item {k + 1} is {item!r}")
    try:
        t = np.asarray(times, dtype=float)
        y = np.asarray(values, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ProfileError(times_key, f"'{times_key}' and '{values_key}' must be numbers: {exc}") from exc
    if t.ndim != 1 or t.shape != y.shape or len(t) < 1:
        raise ProfileError(values_key, f"'{times_key}' and '{values_key}' must be lists of the same length")
    if np.any(np.diff(t) <= 0):
        raise ProfileError(times_key, f"'{times_key}' must be strictly increasing")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(y))):
        raise ProfileError(values_key, "profile values must be finite")
    t_list, y_list = t.tolist(), y.tolist()

    def lookup(time):
        return float(np.interp(time, t_list, y_list))

    return lookup
