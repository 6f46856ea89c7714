"""SI decomposition of the unit strings the models use (Modelica/FMI notation).

One table serves the FMUs' ``<UnitDefinitions>`` and the master's unit checks on connections.
Exponents are of kg, m, s, A, K, mol, cd, rad (the FMI 2.0 BaseUnit attributes).
"""

from __future__ import annotations

BASE_UNIT_FIELDS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")

# unit -> (exponents in BASE_UNIT_FIELDS order, factor to SI)
UNITS: dict[str, tuple[tuple[int, ...], float]] = {
    "1": ((0, 0, 0, 0, 0, 0, 0, 0), 1.0),
    "s": ((0, 0, 1, 0, 0, 0, 0, 0), 1.0),
    "1/s": ((0, 0, -1, 0, 0, 0, 0, 0), 1.0),
    "Hz": ((0, 0, -1, 0, 0, 0, 0, 0), 1.0),
    "m": ((0, 1, 0, 0, 0, 0, 0, 0), 1.0),
    "m/s": ((0, 1, -1, 0, 0, 0, 0, 0), 1.0),
    "m/rev": ((0, 1, 0, 0, 0, 0, 0, 0), 1.0),
    "rad": ((0, 0, 0, 0, 0, 0, 0, 1), 1.0),
    "rad/s": ((0, 0, -1, 0, 0, 0, 0, 1), 1.0),
    "rev/s": ((0, 0, -1, 0, 0, 0, 0, 1), 6.283185307179586),
    "kg": ((1, 0, 0, 0, 0, 0, 0, 0), 1.0),
    "kg.m2": ((1, 2, 0, 0, 0, 0, 0, 0), 1.0),
    "N": ((1, 1, -2, 0, 0, 0, 0, 0), 1.0),
    "N/m": ((1, 0, -2, 0, 0, 0, 0, 0), 1.0),
    "N.s/m": ((1, 0, -1, 0, 0, 0, 0, 0), 1.0),
    "N.m": ((1, 2, -2, 0, 0, 0, 0, 0), 1.0),
    "N.m2": ((1, 3, -2, 0, 0, 0, 0, 0), 1.0),
    "N.m.s/rad": ((1, 2, -1, 0, 0, 0, 0, -1), 1.0),
    "N.m/A": ((1, 2, -2, -1, 0, 0, 0, 0), 1.0),
    "Pa": ((1, -1, -2, 0, 0, 0, 0, 0), 1.0),
    "J/m2": ((1, 0, -2, 0, 0, 0, 0, 0), 1.0),
    "V": ((1, 2, -3, -1, 0, 0, 0, 0), 1.0),
    "V.s/rad": ((1, 2, -2, -1, 0, 0, 0, -1), 1.0),
    "A": ((0, 0, 0, 1, 0, 0, 0, 0), 1.0),
    "Ohm": ((1, 2, -3, -2, 0, 0, 0, 0), 1.0),
    "H": ((1, 2, -2, -2, 0, 0, 0, 0), 1.0),
}


def same_dimension(unit_a: str, unit_b: str, definitions: dict | None = None) -> bool:
    """True when the two units measure the same quantity on the same scale (same SI exponents and
    factor: the master exchanges values unconverted). `definitions`: the FMUs' own <UnitDefinitions>,
    unit -> (exponents, factor), for units this table does not know."""
    if unit_a == unit_b:
        return True
    known = {**(definitions or {}), **UNITS}
    if unit_a not in known or unit_b not in known:
        return False
    return known[unit_a][0] == known[unit_b][0] and known[unit_a][1] == known[unit_b][1]
