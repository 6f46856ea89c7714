"""The TypesFeedthrough test FMU (tests/models/types_feedthrough/), driven by fmpy directly: every FMI
2.0 type through get and set, the unitless Real, the local state with an exact start value, the end a
model asks for (fmi2Discard with fmi2Terminated), each injected fault with the status and the state
machine FMI 2.0 prescribes after it, a non-finite output, the String memory across FMU state save,
restore and serialization (also under AddressSanitizer); and the variable-table syntax of the types."""

from __future__ import annotations

import ctypes
import re
import math
import shutil
import sys
import zipfile

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2Discard, fmi2Error, fmi2Fatal, fmi2FMUstate,
    fmi2LastSuccessfulTime, fmi2Terminated,
)
from fmpy.validation import validate_fmu

from conftest import fmu, run_sanitized, write_table
from cosim.fmu_build import (
    SOURCE_FILES, TEST_MODELS, BuildError, generate_header, generate_table_source, load_table,
)

IDENTIFIER = "TypesFeedthrough"
FOLDER = TEST_MODELS / "types_feedthrough"
INPUTS = ["real_in", "int_in", "bool_in", "string_in", "enum_in"]
OUTPUTS = ["real_out", "int_out", "bool_out", "string_out", "enum_out"]


@pytest.fixture
def types(fmu_instance):
    """Factory of TypesFeedthrough instances (conftest's fmu_instance), not initialized."""
    return lambda **options: fmu_instance(IDENTIFIER, initialize=False, **options)


def ref(inst, name: str) -> int:
    return inst.variables[name].valueReference


def set_value(inst, name: str, value) -> None:
    """Set a variable of any of the five types by name (an Enumeration through fmi2SetInteger)."""
    var = inst.variables[name]
    if var.type == "String":
        inst.slave.setString([var.valueReference], [value])
    elif var.type == "Enumeration":
        inst.slave.setInteger([var.valueReference], [value])
    else:
        inst.set(name, value)


def get_value(inst, name: str):
    var = inst.variables[name]
    if var.type == "String":
        return inst.slave.getString([var.valueReference])[0].decode()
    if var.type == "Enumeration":
        return inst.slave.getInteger([var.valueReference])[0]
    return inst.get(name)


def get_values(inst, names) -> dict:
    return {name: get_value(inst, name) for name in names}


def logged(inst, status: int) -> list[str]:
    return [message for s, message in inst.messages if s == status]


# ---- the model description --------------------------------------------------------------------------


def test_description_declares_every_type_and_validates():
    path = fmu(IDENTIFIER)
    assert validate_fmu(path) == []
    md = read_model_description(path)
    var = {v.name: v for v in md.modelVariables}
    assert [var[n].type for n in INPUTS] == ["Real", "Integer", "Boolean", "String", "Enumeration"]
    assert [var[n].type for n in OUTPUTS] == ["Real", "Integer", "Boolean", "String", "Enumeration"]
    assert var["real_in"].unit is None and var["real_out"].unit is None  # no unit at all, not "1"
    assert var["real_gain"].unit == "1" and var["terminate_time"].unit == "s"
    xml = zipfile.ZipFile(path).read("modelDescription.xml").decode()
    real_in = xml[xml.index('name="real_in"'):]
    assert real_in[:real_in.index("</ScalarVariable>")].count("unit=") == 0
    # one enumeration type, shared by the four Enumeration variables
    (color,) = md.typeDefinitions
    assert color.name == "Color" and [(i.name, i.value) for i in color.items] == [
        ("red", "1"), ("green", "2"), ("blue", "3")]
    assert all(var[n].declaredType is color for n in ("enum_in", "enum_out", "enum_param", "enum_param_out"))
    assert (var["enum_in"].start, var["enum_param"].start, var["string_in"].start, var["string_prefix"].start) == (
        "1", "2", "", "")
    assert all(var[n].variability == "tunable" for n in
               ("real_gain", "int_offset", "bool_invert", "string_prefix", "enum_param"))
    assert all(var[n].variability == "fixed" for n in ("terminate_time", "fail_phase", "fail_time", "nonfinite_time"))
    x = var["x"]
    assert (x.causality, x.variability, x.initial, x.start) == ("local", "continuous", "exact", "1.0")
    dependencies = {o.variable.name: [d.name for d in o.dependencies] for o in md.outputs}
    assert dependencies == {**{o: [i] for o, i in zip(OUTPUTS, INPUTS)},
                            "enum_param_out": [], "x_out": [], "counter": []}


def test_generated_c_declares_strings_and_the_exact_local():
    table = load_table(FOLDER)
    header = generate_header(table, "{token}")
    assert "    const char *string_in; /* input: String input */" in header
    assert "    int enum_in; /* Color: input:" in header
    rows = {line.split('"')[1]: line for line in generate_table_source(table).splitlines() if line.startswith("    {")}
    assert "TYPE_STRING" in rows["string_prefix"] and '0.0, "", ' in rows["string_prefix"]
    assert "INITIAL_EXACT" in rows["x"] and "CAUSALITY_LOCAL" in rows["x"]
    assert rows["enum_in"].endswith("1.0, 3.0, 1, 1, 0, 1, NULL},")  # bounded by its items; a scalar
    assert rows["real_in"].startswith('    {"real_in", "", TYPE_REAL')  # no unit


def test_modelica_specification_has_the_table_s_parameters_and_state():
    """rumoca compiles TypesFeedthrough.mo (its String variables keep it from simulating it)."""
    import rumoca

    harness = ('model H TypesFeedthrough t(real_in = 2.0, int_in = 3, bool_in = true, string_in = "b", '
               "enum_in = TypesFeedthrough.Color.blue); end H;")
    compiled = rumoca.Session(roots=[str(FOLDER)]).loads(harness, model="H")
    table = load_table(FOLDER)
    parameters = {v.name for v in table.variables if v.causality == "parameter"} - {"solver_step", "solver_method"}
    names = {view: [str(getattr(v, "name", v)) for v in getattr(compiled, view)]
             for view in ("parameters", "states", "outputs")}
    assert {name.removeprefix("t.") for name in names["parameters"]} == parameters
    assert names["states"] == ["t.x"]
    assert set(names["outputs"]) == {"t.real_out", "t.x_out"}  # its Real outputs


# ---- get and set of every type ----------------------------------------------------------------------


def test_every_type_feeds_through_at_once(types):
    inst = types()
    inst.initialize()
    assert get_values(inst, [*OUTPUTS, "enum_param_out", "x_out", "counter"]) == {
        "real_out": 0.0, "int_out": 0, "bool_out": False, "string_out": "", "enum_out": 1,
        "enum_param_out": 2, "x_out": 1.0, "counter": 0}
    for name, value in zip(INPUTS, [1.5, 7, True, "wire", 3]):
        set_value(inst, name, value)
    # direct feed-through: the outputs follow in step mode without a step
    assert get_values(inst, OUTPUTS) == dict(zip(OUTPUTS, [1.5, 7, True, "wire", 3]))
    for name, value in {"real_gain": -2.0, "int_offset": -10, "bool_invert": True, "string_prefix": "cut ",
                        "enum_param": 1}.items():
        set_value(inst, name, value)  # tunable: also in step mode
    expected = {"real_out": -3.0, "int_out": -3, "bool_out": False, "string_out": "cut wire", "enum_out": 3,
                "enum_param_out": 1}
    assert get_values(inst, expected) == expected
    inst.step(1e-3, 3)
    assert get_values(inst, [*expected, "counter"]) == {**expected, "counter": 3}
    set_value(inst, "int_in", 2**31 - 1)
    set_value(inst, "int_offset", 1)
    assert get_value(inst, "int_out") == -2**31  # wraps
    assert inst.messages == []


def test_outputs_follow_the_values_set_during_initialization(types):
    inst = types()
    inst.slave.setupExperiment(startTime=0.0)
    inst.slave.enterInitializationMode()
    set_value(inst, "string_in", "a")
    set_value(inst, "string_prefix", "b")
    assert get_value(inst, "string_out") == "ba"
    set_value(inst, "string_in", "c")  # computed again, from the values set so far
    assert get_values(inst, ["string_out", "string_in", "string_prefix"]) == {
        "string_out": "bc", "string_in": "c", "string_prefix": "b"}
    inst.slave.exitInitializationMode()
    assert get_value(inst, "string_out") == "bc"


def test_wrong_types_and_values_are_refused(types):
    inst = types()
    inst.initialize()
    with pytest.raises(FMICallException) as info:
        inst.slave.getReal([ref(inst, "string_in")])
    assert info.value.status == fmi2Error and "'string_in'" in inst.messages[-1][1]
    assert "is not of type Real" in inst.messages[-1][1]
    with pytest.raises(FMICallException):
        set_value(inst, "enum_in", 4)  # no such item
    assert "'enum_in': must lie in [1, 3]" in inst.messages[-1][1], inst.messages
    with pytest.raises(FMICallException):
        inst.slave.setString([ref(inst, "string_in")], [None])
    assert "NULL" in inst.messages[-1][1]
    with pytest.raises(FMICallException):
        set_value(inst, "string_out", "x")  # an output
    assert get_value(inst, "enum_in") == 1 and get_value(inst, "string_in") == ""  # unchanged


def test_an_enumeration_out_of_its_items_fails_initialization(types):
    inst = types()
    inst.slave.setupExperiment(startTime=0.0)
    inst.slave.enterInitializationMode()
    set_value(inst, "enum_in", 0)  # checked with every other value at the end of initialization
    with pytest.raises(FMICallException) as info:
        inst.slave.exitInitializationMode()
    assert info.value.status == fmi2Error and "'enum_in'" in inst.messages[-1][1]


# ---- the local state ----------------------------------------------------------------------------------


@pytest.mark.parametrize("when", ["instantiated", "initialization mode"])
def test_the_exact_local_state_decays_from_the_value_set(types, when):
    """x (initial = "exact") can be set before the end of initialization; x(t) = x0 exp(-(t - t0))."""
    inst = types()
    x0, t0, h = 2.0, 1.0, 0.01
    if when == "instantiated":
        inst.set("x", x0)
    inst.slave.setupExperiment(startTime=t0)
    inst.slave.enterInitializationMode()
    if when == "initialization mode":
        inst.set("x", x0)
    inst.slave.exitInitializationMode()
    inst.time = t0
    x = [inst.get("x_out")]
    for _ in range(100):
        inst.step(h)
        x.append(inst.get("x_out"))
    time = t0 + h * np.arange(101)
    assert np.max(np.abs(np.array(x) / (x0 * np.exp(-(time - t0))) - 1.0)) <= 1e-9
    assert inst.get("x") == x[-1]
    with pytest.raises(FMICallException):
        inst.set("x", 1.0)  # not after initialization
    assert "'x' cannot be set after initialization" in inst.messages[-1][1]


def test_the_exact_local_state_starts_from_its_start_value(types):
    inst = types()
    inst.initialize()
    inst.step(0.5)
    assert inst.get("x_out") == pytest.approx(math.exp(-0.5), rel=1e-9)


# ---- the end the model asks for -------------------------------------------------------------------------


@pytest.mark.parametrize("terminate_time", [0.25, 0.2])  # inside a step; at a communication point
def test_the_model_ends_the_simulation_at_terminate_time(types, terminate_time):
    inst = types()
    inst.set("terminate_time", terminate_time)
    inst.initialize()
    inst.step(0.1, 2)
    assert inst.slave.getBooleanStatus(fmi2Terminated) is False
    with pytest.raises(FMICallException) as info:
        inst.slave.doStep(0.2, 0.1)
    assert (info.value.function, info.value.status) == ("fmi2DoStep", fmi2Discard)
    assert inst.slave.getBooleanStatus(fmi2Terminated) is True
    assert inst.slave.getRealStatus(fmi2LastSuccessfulTime) == terminate_time
    assert inst.get("x_out") == pytest.approx(math.exp(-terminate_time), rel=1e-9)  # the outputs at that time
    assert inst.get("counter") == 2  # the step cut short is not counted
    (message,) = logged(inst, fmi2Discard)
    assert "ends the simulation" in message and "terminate_time" in message and f"{terminate_time:g}" in message
    # FMI 2.0 stepFailed: neither a step nor a set, but fmi2Terminate
    with pytest.raises(FMICallException) as info:
        inst.slave.doStep(terminate_time, 0.1)
    assert info.value.status == fmi2Error and "step discarded" in inst.messages[-1][1]
    with pytest.raises(FMICallException):
        inst.set("real_in", 1.0)
    inst.slave.terminate()


# ---- the faults -------------------------------------------------------------------------------------------

FAIL_TIME, H = 0.25, 0.1
# phase -> (the call that fails, its status, the communication point it fails at)
PHASES = {
    1: ("fmi2EnterInitializationMode", fmi2Error, 0.0),
    2: ("fmi2ExitInitializationMode", fmi2Error, 0.0),
    3: ("fmi2DoStep", fmi2Error, 0.3),
    4: ("fmi2GetReal", fmi2Error, 0.3),
    5: ("fmi2SetReal", fmi2Error, 0.3),
    6: ("fmi2Terminate", fmi2Error, 0.5),
    7: ("fmi2DoStep", fmi2Fatal, 0.3),
    8: ("fmi2SetupExperiment", fmi2Error, 0.0),
}


def typical_run(inst, n: int = 5):
    """What a master does, up to the first failing call: setup, initialization, n steps of H each
    with a set of the Real input and a get of its output before, terminate. Returns the failure as
    (function, status, communication point) or None."""
    t = 0.0
    try:
        inst.slave.setupExperiment(startTime=0.0)
        inst.slave.enterInitializationMode()
        inst.slave.exitInitializationMode()
        for k in range(n):
            inst.set("real_in", float(k))
            inst.get("real_out")
            inst.slave.doStep(t, H)
            t = round((k + 1) * H, 12)
        inst.slave.terminate()
    except FMICallException as exc:
        return exc.function, exc.status, t
    return None


@pytest.mark.parametrize("phase", sorted(PHASES))
def test_each_fail_phase_fails_its_call_and_follows_the_state_machine(types, phase):
    inst = types()
    inst.set_values(fail_phase=phase, fail_time=FAIL_TIME)  # fixed parameters: set when instantiated
    assert typical_run(inst) == PHASES[phase]
    function, status, _ = PHASES[phase]
    (message,) = logged(inst, status)
    assert message.startswith(function) and f"fail_phase = {phase}" in message
    if phase in (4, 5):
        assert "'real_out'" in message if phase == 4 else "'real_in'" in message
    if status == fmi2Fatal:  # nothing but fmi2FreeInstance (close) any more
        for call in (lambda: inst.get("real_out"), inst.slave.reset, inst.slave.terminate,
                     lambda: inst.slave.doStep(0.3, H)):
            with pytest.raises(FMICallException) as info:
                call()
            assert info.value.status == fmi2Error
        assert "in state 'fatal'" in inst.messages[-1][1]
        return
    # the error state: get for diagnostics, reset (or fmi2SetFMUstate); nothing else
    assert isinstance(inst.get("real_out"), float)
    for call in (inst.slave.terminate, lambda: inst.slave.doStep(0.3, H), lambda: inst.set("real_in", 1.0),
                 lambda: inst.slave.setupExperiment(startTime=0.0)):
        with pytest.raises(FMICallException) as info:
            call()
        assert info.value.status == fmi2Error
    assert "in state 'error'" in inst.messages[-1][1]
    inst.slave.reset()  # back to the start values: fail_phase 0
    assert inst.get("fail_phase") == 0
    assert typical_run(inst) is None


def test_the_calls_before_fail_time_succeed(types):
    inst = types()
    inst.set_values(fail_phase=5, fail_time=FAIL_TIME)
    inst.initialize()
    inst.step(H, 3)
    inst.set("int_in", 4)  # only a Real input's set fails
    inst.set("real_gain", 2.0)  # a parameter's set does not
    assert get_value(inst, "int_out") == 4
    with pytest.raises(FMICallException):
        inst.set("real_in", 1.0)


def test_an_instance_named_fail_instantiate_is_refused(tmp_path):
    path = fmu(IDENTIFIER)
    md = read_model_description(path)
    messages = []
    logger = fmi2CallbackLoggerTYPE(lambda env, name, status, category, message: messages.append(
        (name.decode(), status, message.decode())))
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = logger
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(path, tmp_path / "unzipped"),
                      modelIdentifier=IDENTIFIER, instanceName="fail_instantiate_3")
    try:
        with pytest.raises(Exception, match="Failed to instantiate"):
            slave.instantiate(callbacks=callbacks)
    finally:
        slave.freeLibrary()
        shutil.rmtree(tmp_path / "unzipped")
    assert [(name, status) for name, status, _ in messages] == [("fail_instantiate_3", fmi2Error)]
    assert messages[0][2].startswith("fmi2Instantiate") and "fail_instantiate" in messages[0][2]


def test_real_out_is_nan_from_nonfinite_time_on(types):
    inst = types()
    inst.set("nonfinite_time", 0.3)
    inst.initialize({"real_in": 1.0})
    values = [inst.get("real_out")]
    for _ in range(5):
        inst.step(H)
        values.append(inst.get("real_out"))
    assert values[:3] == [1.0, 1.0, 1.0] and all(math.isnan(v) for v in values[3:])
    inst.set("real_in", 2.0)
    assert math.isnan(inst.get("real_out")) and math.isfinite(inst.get("x_out"))


# ---- String memory ------------------------------------------------------------------------------------------


def test_strings_survive_fmu_state_save_restore_and_serialization(types):
    inst = types()
    inst.initialize()
    set_value(inst, "string_prefix", "pre-")
    set_value(inst, "string_in", "abc")
    inst.step(H)
    state = inst.slave.getFMUstate()
    short_blob = inst.slave.serializeFMUstate(state)
    long_text, prefix = "x" * 10_000, "grün ✓ "
    set_value(inst, "string_in", long_text)
    set_value(inst, "string_prefix", prefix)
    inst.step(H)
    assert get_value(inst, "string_out") == prefix + long_text
    long_state = inst.slave.getFMUstate()
    long_blob = inst.slave.serializeFMUstate(long_state)
    # the serialized state carries each String's bytes
    grown = 2 * ((len(long_text) - len("abc")) + (len(prefix.encode()) - len("pre-")))  # in, prefix; out
    assert len(long_blob) - len(short_blob) == grown
    inst.slave.setFMUstate(state)  # the state keeps copies of its own
    assert get_values(inst, ["string_in", "string_prefix", "string_out", "counter"]) == {
        "string_in": "abc", "string_prefix": "pre-", "string_out": "pre-abc", "counter": 1}
    set_value(inst, "string_in", "changed")
    inst.slave.setFMUstate(state)
    assert get_value(inst, "string_out") == "pre-abc"
    inst.slave.freeFMUstate(state)
    inst.slave.freeFMUstate(long_state)
    for blob, expected in ((long_blob, prefix + long_text), (short_blob, "pre-abc")):
        restored = inst.slave.deSerializeFMUstate(blob)
        inst.slave.setFMUstate(restored)
        inst.slave.freeFMUstate(restored)
        assert get_value(inst, "string_out") == expected
    inst.time = H  # the short state's communication point, and on from there
    inst.step(H)
    assert get_values(inst, ["string_out", "counter"]) == {"string_out": "pre-abc", "counter": 2}
    # an FMU state object given again to fmi2GetFMUstate is overwritten, its old Strings freed
    reused = fmi2FMUstate()
    for text in ("first", "second"):
        set_value(inst, "string_in", text)
        inst.slave.fmi2GetFMUstate(inst.slave.component, ctypes.byref(reused))
    set_value(inst, "string_in", "third")
    inst.slave.setFMUstate(reused)
    inst.slave.freeFMUstate(reused)
    assert get_value(inst, "string_out") == "pre-second"
    # a truncated serialization is refused
    with pytest.raises(FMICallException):
        inst.slave.deSerializeFMUstate(long_blob[:-1])
    assert "do not fit" in inst.messages[-1][1]


ASAN_DRIVER = r"""
/* Every String path of the framework under AddressSanitizer: sets, gets, the outputs computed during
 * initialization, FMU state get/set/reuse/serialization, reset, free. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"
#include "model_variables.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env; (void)name; (void)category;
    printf("log %d: %s\n", (int)status, message);
}

#define CHECK(call) do { if ((call) > fmi2Discard) { printf("failed: %s\n", #call); return 1; } } while (0)

int main(void) {
    fmi2CallbackFunctions callbacks = {logger, NULL, NULL, NULL, NULL};
    const fmi2ValueReference in = VR_string_in, prefix = VR_string_prefix, out = VR_string_out, x = VR_x;
    fmi2String value, long_value;
    fmi2FMUstate state = NULL, copy = NULL;
    fmi2Real x0 = 3.0;
    char *big = malloc(100001), *blob;
    size_t size;
    int k;
    fmi2Component c = fmi2Instantiate("asan", fmi2CoSimulation, INSTANTIATION_TOKEN, "", &callbacks, 0, 0);
    if (!c || !big) return 1;
    memset(big, 'y', 100000);
    big[100000] = '\0';
    CHECK(fmi2SetReal(c, &x, 1, &x0));
    value = "p";
    CHECK(fmi2SetString(c, &prefix, 1, &value));
    CHECK(fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0));
    CHECK(fmi2EnterInitializationMode(c));
    for (k = 0; k < 3; k++) { /* outputs computed from the values so far, over and over */
        value = k % 2 ? "odd" : "even";
        CHECK(fmi2SetString(c, &in, 1, &value));
        CHECK(fmi2GetString(c, &out, 1, &value));
    }
    CHECK(fmi2ExitInitializationMode(c));
    CHECK(fmi2GetFMUstate(c, &state));
    long_value = big;
    CHECK(fmi2SetString(c, &in, 1, &long_value));
    CHECK(fmi2DoStep(c, 0.0, 0.01, 1));
    CHECK(fmi2GetString(c, &out, 1, &value));
    if (strlen(value) != 100001) return 2;
    CHECK(fmi2GetFMUstate(c, &state)); /* reused */
    CHECK(fmi2SerializedFMUstateSize(c, state, &size));
    blob = malloc(size);
    CHECK(fmi2SerializeFMUstate(c, state, blob, size));
    CHECK(fmi2DeSerializeFMUstate(c, blob, size, &copy));
    if (fmi2DeSerializeFMUstate(c, blob, size - 1, &state) != fmi2Error) return 3; /* truncated */
    value = "short";
    CHECK(fmi2SetString(c, &in, 1, &value));
    CHECK(fmi2SetFMUstate(c, copy));
    CHECK(fmi2GetString(c, &out, 1, &value));
    if (strlen(value) != 100001) return 4;
    CHECK(fmi2Reset(c));
    CHECK(fmi2GetString(c, &out, 1, &value));
    CHECK(fmi2SetFMUstate(c, state));
    CHECK(fmi2FreeFMUstate(c, &state));
    CHECK(fmi2FreeFMUstate(c, &copy));
    free(blob);
    free(big);
    fmi2FreeInstance(c);
    printf("done\n");
    return 0;
}
"""


def test_string_memory_is_clean_under_address_sanitizer(tmp_path):
    """The FMU's own sources, compiled with the driver above and -fsanitize=address,undefined: no
    leak, no use after free, no overflow (LeakSanitizer runs at exit)."""
    run_sanitized(fmu(IDENTIFIER), SOURCE_FILES, ASAN_DRIVER, tmp_path)


# ---- the variable-table syntax -------------------------------------------------------------------------------


def test_the_table_accepts_every_type(tmp_path):
    table = load_table(write_table(tmp_path / "t", [
        {"name": "s", "type": "String", "causality": "parameter", "start": 'say "hi"?\u00e9', "description": "d"},
        {"name": "e", "type": "Enumeration", "items": ["a", "b"], "causality": "input", "start": "b",
         "description": "d"},
        {"name": "u", "causality": "input", "unit": "", "start": 0.0, "description": "d"},
        {"name": "z", "causality": "local", "initial": "approx", "unit": "m", "start": 1.0, "state": True,
         "description": "d"},
    ]))
    s, e, u, z = table.variables[:4]
    assert (e.declared_type, e.start, table.enumerations) == ("e_type", 2, {"e_type": ["a", "b"]})
    assert (u.unit, z.initial_attr, z.has_start) == ("", "approx", True)
    assert '"say \\"hi\\"\\?\\303\\251"' in generate_table_source(table)  # escaped: quote, trigraph, UTF-8


@pytest.mark.parametrize("row, message", [
    ({"type": "Integer", "unit": "m"}, "only a Real has a unit"),
    ({"unit": None}, "a Real needs a unit"),
    ({"unit": "furlong"}, "not in cosim/units.py"),
    ({"type": "String", "causality": "local", "start": "a"}, "a String must be a parameter, input or output"),
    ({"type": "String", "start": 1}, "the start value of a String is a string"),
    ({"type": "Integer", "start": "a"}, "the start value must be a number (type Integer)"),
    ({"type": "Enumeration", "start": 1}, "no items for type"),
    ({"type": "Enumeration", "items": ["a", "a"], "start": 1}, "items must be distinct"),
    ({"type": "Enumeration", "items": ["a"], "start": "b"}, "start 'b' is none of"),
    ({"type": "Enumeration", "items": ["a"], "start": 2}, "no item value 1..1"),
    ({"type": "Boolean", "min": 0}, "min, max and positive are for Real and Integer"),
    ({"type": "Text"}, "type 'Text' is none of"),
    ({"causality": "output", "initial": "exact"}, "is for a local only"),
    ({"causality": "local", "initial": "exact", "start": None}, "needs a start value"),
    ({"items": ["a"]}, "only an Enumeration has items"),
])
def test_the_table_refuses_what_fmi_or_the_framework_cannot_carry(tmp_path, row, message):
    base = {"name": "v", "causality": "parameter", "unit": "m", "start": 0.0, "description": "d"}
    if row.get("type", "Real") != "Real" and "unit" not in row:
        del base["unit"]
    if row.get("type") in ("String", "Enumeration") or "start" in row:
        base.pop("start")
    merged = {key: value for key, value in {**base, **row}.items() if value is not None}
    with pytest.raises(BuildError, match=re.escape(message)):
        load_table(write_table(tmp_path / "t", [merged]))


def test_an_enumeration_type_given_twice_must_agree(tmp_path):
    rows = [{"name": n, "type": "Enumeration", "declared_type": "C", "items": items, "causality": "input",
             "start": 1, "description": "d"} for n, items in (("a", ["x", "y"]), ("b", ["x", "z"]))]
    with pytest.raises(BuildError, match="type 'C' has other items elsewhere"):
        load_table(write_table(tmp_path / "t", rows))


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-q"]))
