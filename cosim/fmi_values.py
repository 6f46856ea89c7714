"""How values cross the FMI boundary: each FMI 2.0 and 3.0 type's get and set functions and ctypes
element, strings (and FMI 3.0 binaries) as codes of one table per execution — every buffer of the
master holds float64 —, and a :class:`Transfer`, one get or set call over the variables of one type
bound to a view of the master's buffers, prepared once so that the step loop builds nothing."""

from __future__ import annotations

import ctypes
import functools

import numpy as np


class StringTable:
    """Strings (and FMI 3.0 binaries) as codes: every buffer of the master holds float64, so a String
    output is published as the code of its text here, and an input set from a code gets its bytes.
    One table per execution, shared by its components; code 0 is the empty string."""

    def __init__(self, on_new=None):
        self.values: list = [""]
        self._codes: dict = {"": 0.0}
        self._raw: list[bytes] = [b""]
        self._on_new = on_new  # told each new text, in code order (a spool keeps them beside the rows)

    def code(self, value) -> float:
        """The code of a str (or bytes, a Binary value)."""
        code = self._codes.get(value)
        if code is None:
            code = float(len(self.values))
            self._codes[value] = code
            self.values.append(value)
            self._raw.append(value if isinstance(value, bytes) else value.encode("utf-8"))
            if self._on_new is not None:
                self._on_new(value)
        return code

    def code_of_bytes(self, raw: bytes | None) -> float:
        """The code of a C string an FMU returned (UTF-8; NULL is the empty string)."""
        return self.code(raw.decode("utf-8", "replace") if raw else "")

    def raw(self, code: float) -> bytes:
        return self._raw[int(code)]


# FMI type -> (getter, setter, ctypes element type); Enumerations travel as Integer (FMI 2.0) or Int64 (3.0)
FMI2_TYPES = {
    "Real": ("fmi2GetReal", "fmi2SetReal", ctypes.c_double),
    "Integer": ("fmi2GetInteger", "fmi2SetInteger", ctypes.c_int),
    "Enumeration": ("fmi2GetInteger", "fmi2SetInteger", ctypes.c_int),
    "Boolean": ("fmi2GetBoolean", "fmi2SetBoolean", ctypes.c_int),
    "String": ("fmi2GetString", "fmi2SetString", ctypes.c_char_p),
}
FMI3_TYPES = {
    "Float64": ("fmi3GetFloat64", "fmi3SetFloat64", ctypes.c_double),
    "Float32": ("fmi3GetFloat32", "fmi3SetFloat32", ctypes.c_float),
    **{name: (f"fmi3Get{name}", f"fmi3Set{name}", ctype) for name, ctype in (
        ("Int8", ctypes.c_int8), ("UInt8", ctypes.c_uint8), ("Int16", ctypes.c_int16), ("UInt16", ctypes.c_uint16),
        ("Int32", ctypes.c_int32), ("UInt32", ctypes.c_uint32), ("Int64", ctypes.c_int64),
        ("UInt64", ctypes.c_uint64))},
    "Enumeration": ("fmi3GetInt64", "fmi3SetInt64", ctypes.c_int64),
    "Boolean": ("fmi3GetBoolean", "fmi3SetBoolean", ctypes.c_bool),
    "String": ("fmi3GetString", "fmi3SetString", ctypes.c_char_p),
    "Binary": ("fmi3GetBinary", "fmi3SetBinary", ctypes.POINTER(ctypes.c_uint8)),  # fmi3Binary
}
TEXT_TYPES = ("String", "Binary")  # held as StringTable codes


class Transfer:
    """One FMI get or set call over the variables of one type, bound to a float64 view the master
    owns. The values of the FMU's value references are staged in a typed ctypes array (arrays:
    all their elements, in order); `positions` say where each of the view's variables sits in it.
    Float64 variables laid out in order are read and written in place, with no copy."""

    def __init__(self, slave, vtype: str, specs: list, view: np.ndarray, setting: bool):
        getter, setter, ctype = slave.TYPES[vtype]
        self.slave, self.type, self.view, self.fmi3 = slave, vtype, view, slave.fmi_version == "3.0"
        self.function = slave.function(setter if setting else getter)
        vrs, sizes, positions = [], {}, []
        for spec in specs:  # one value reference per scalar or array, its elements consecutive
            vr = spec.value_reference
            if vr not in sizes:
                vrs.append(vr)
                sizes[vr] = slave.array_size(spec)
        offsets, total = {}, 0
        for vr in vrs:
            offsets[vr] = total
            total += sizes[vr]
        positions = [offsets[spec.value_reference] + spec.element for spec in specs]
        self.offsets = offsets  # value reference -> where its values start
        self.n_vr, self.n_values = len(vrs), total
        self.vrs = (ctypes.c_uint * len(vrs))(*vrs)
        self.text = vtype in TEXT_TYPES
        self.in_place = ctype is ctypes.c_double and positions == list(range(total)) and view.flags.c_contiguous
        if vtype == "Binary":  # before the start values below, which _store sizes
            self.sizes = (ctypes.c_size_t * total)()
        if self.in_place:
            self.values = (ctypes.c_double * total).from_buffer(view)
        else:
            self.values = (ctype * total)()
            self.positions = positions
            if not self.text:
                self.numbers = np.ctypeslib.as_array(self.values)
                self.whole = positions == list(range(total))  # every value, in order: one copy, no gather
                self.index = np.array(positions, dtype=np.intp)
                self.picked = np.zeros(len(positions), dtype=self.numbers.dtype)
            self._keep: dict[int, bytes] = {}  # Binary values handed to the FMU stay alive here
            for spec in slave.variables.values():  # start values: the array elements the master does not set keep theirs
                if spec.value_reference in offsets and spec.start is not None and slave.same_family(spec, vtype):
                    self._store(offsets[spec.value_reference] + spec.element, slave._c_value(spec, spec.start))
        args = (slave.instance, self.vrs, self.n_vr)
        if vtype == "Binary":
            args += (self.sizes, self.values, total)
        elif self.fmi3:
            args += (self.values, total)
        else:
            args += (self.values,)
        self.call = functools.partial(self.function, *args)  # the C function with its arguments bound

    def get(self) -> int:
        status = self.call()
        if status <= 1 and not self.in_place:
            if self.text:
                table, view, values = self.slave.strings, self.view, self.values
                for j, k in enumerate(self.positions):
                    view[j] = (table.code(ctypes.string_at(values[k], self.sizes[k])) if self.type == "Binary"
                               else table.code_of_bytes(values[k]))
            elif self.whole:
                np.copyto(self.view, self.numbers)  # Int/Boolean to float64
            else:
                np.take(self.numbers, self.index, out=self.picked)
                np.copyto(self.view, self.picked)
        return status

    def _store(self, k: int, value) -> None:
        if self.type == "Binary":
            self._keep[k] = value
            self.sizes[k] = len(value)
            value = ctypes.cast(ctypes.c_char_p(value), ctypes.POINTER(ctypes.c_uint8))
        self.values[k] = value

    def set(self) -> int:
        if not self.in_place:
            if self.text:
                table = self.slave.strings
                for j, k in enumerate(self.positions):
                    self._store(k, table.raw(self.view[j]))
            else:
                self.numbers[self.index] = self.view
        return self.call()
