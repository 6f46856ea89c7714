"""The FMI 3.0 FMUs of the framework driven by fmpy's FMU3Slave directly (Fmi3Types, TypesFeedthrough
built as FMI 3.0): every type's get and set, arrays whole with nValues checked, the independent variable
`time`, FMI 3.0's state machine after an error (Terminated), the terminate request (terminateSimulation,
lastSuccessfulTime, earlyReturn), each fault's status, what the FMU does not support, FMU state with
Strings, Binaries and arrays (also under AddressSanitizer)."""


from __future__ import annotations

import ctypes
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import (
    FMU3Slave, fmi3ClockUpdateCallback, fmi3Error, fmi3Fatal, fmi3LockPreemptionCallback, fmi3OK,
    fmi3UnlockPreemptionCallback,
)

from conftest import run_sanitized
from cosim.fmu_build import source_files

SCALARS = ["float64", "float32", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64",
           "boolean", "string", "binary", "enum"]


class Slave3:
    """One FMI 3.0 instance through fmpy's FMU3Slave, its messages kept as (status, text), its
    variables read and written by name with the function of their type (arrays whole)."""

    def __init__(self, path: str, unzipdir: Path, instance_name: str | None = None, **options):
        self.md = read_model_description(path)
        self.identifier = self.md.coSimulation.modelIdentifier
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.messages: list[tuple[int, str]] = []
        self.slave = FMU3Slave(guid=self.md.instantiationToken, unzipDirectory=extract(path, unzipdir),
                               modelIdentifier=self.identifier, instanceName=instance_name or self.identifier)
        self.freed = False
        try:
            self.slave.instantiate(logMessage=self._log, **options)
        except Exception:
            self.slave.freeLibrary()
            self.freed = True
            raise

    def _log(self, env, status, category, message):
        self.messages.append((status, message.decode("utf-8", "replace")))

    def vr(self, name: str) -> int:
        return self.variables[name].valueReference

    def _type(self, name: str) -> str:
        vtype = self.variables[name].type
        return "Int64" if vtype == "Enumeration" else vtype

    def get(self, name: str):
        var = self.variables[name]
        n = math.prod(var.shape or ())
        values = getattr(self.slave, f"get{self._type(name)}")([var.valueReference], n)
        return values if var.shape else values[0]

    def set(self, name: str, value) -> None:
        var = self.variables[name]
        getattr(self.slave, f"set{self._type(name)}")([var.valueReference], value if var.shape else [value])

    def initialize(self, start_time: float = 0.0, **start_values) -> None:
        self.slave.enterInitializationMode(startTime=start_time)
        for name, value in start_values.items():
            self.set(name, value)
        self.slave.exitInitializationMode()

    def step(self, t: float, h: float):
        return self.slave.doStep(t, h)

    def logged(self, status: int) -> list[str]:
        return [text for s, text in self.messages if s == status]

    def close(self) -> None:
        if not self.freed:
            self.freed = True
            self.slave.freeInstance()  # fmpy unloads the library with it


@pytest.fixture
def slave3(fmi3_fmus, tmp_path):
    """Factory of Slave3 instances by identifier (instantiated, not initialized), freed at teardown."""
    made: list[Slave3] = []

    def make(identifier: str, **options) -> Slave3:
        inst = Slave3(fmi3_fmus[identifier], tmp_path / f"unzipped-{len(made)}", **options)
        made.append(inst)
        return inst

    yield make
    for inst in made:
        inst.close()


def refused(call, *args) -> FMICallException:
    with pytest.raises(FMICallException) as info:
        call(*args)
    return info.value


# ---- every type through get and set --------------------------------------------------------------------

NEW_VALUES = {"float64": -1.25, "float32": 0.1, "int8": -128, "uint8": 255, "int16": -32768, "uint16": 65535,
              "int32": -2**31, "uint32": 2**32 - 1, "int64": -2**63, "uint64": 2**64 - 1, "boolean": True,
              "string": "wire ✓", "binary": b"\x00\x01\xff\x00", "enum": 3}
STARTS = {"float64": 0.25, "float32": 0.5, "int8": -8, "uint8": 8, "int16": -16, "uint16": 16, "int32": -32,
          "uint32": 32, "int64": -64, "uint64": 64, "boolean": False, "string": "s", "binary": b"\xc0\xff\xee",
          "enum": 1}


def outputs(inst: Slave3) -> dict:
    return {name: inst.get(f"{name}_out") for name in SCALARS}


def test_every_fmi3_type_feeds_through(slave3):
    inst = slave3("Fmi3Types")
    assert {name: inst.get(f"{name}_in") for name in SCALARS} == STARTS  # the start values, before initialization
    inst.initialize()
    assert outputs(inst) == STARTS
    for name, value in NEW_VALUES.items():
        inst.set(f"{name}_in", value)
    expected = {**NEW_VALUES, "float32": float(np.float32(0.1))}  # single precision
    assert outputs(inst) == expected  # direct feed-through: in step mode without a step
    inst.step(0.0, 0.1)
    assert outputs(inst) == expected and inst.get("time") == 0.1
    assert inst.messages == []


def test_arrays_are_read_and_written_whole(slave3):
    inst = slave3("Fmi3Types")
    inst.initialize()
    assert inst.get("vector_in") == [1.0, 2.0, 3.0] and inst.get("vector_out") == [2.0, 4.0, 6.0]
    assert inst.get("matrix_out") == [1.0, 2.0, 3.0, 4.0]  # row-major
    inst.set("vector_in", [4.0, -5.0, 6.5])
    inst.set("matrix_gain", 2.0)  # tunable: in step mode
    assert inst.get("vector_out") == [8.0, -10.0, 13.0] and inst.get("matrix_out") == [2.0, 4.0, 6.0, 8.0]
    inst.step(0.0, 0.5)
    # scalars, arrays and the independent variable in one call: each value reference's values in turn
    vrs = [inst.vr("vector_out"), inst.vr("time"), inst.vr("float64_out"), inst.vr("matrix_out")]
    assert inst.slave.getFloat64(vrs, 9) == [8.0, -10.0, 13.0, 0.5, 0.25, 2.0, 4.0, 6.0, 8.0]
    assert inst.messages == []
    # a count that is not the arrays' is an error, and FMI 3.0's Terminated state follows
    error = refused(inst.slave.getFloat64, [inst.vr("vector_out")], 2)
    assert (error.function, error.status) == ("fmi3GetFloat64", fmi3Error)
    assert inst.messages[-1][1] == "fmi3GetFloat64: nValues = 2, but the 1 value reference(s) given have 3 value(s)"
    refused(inst.step, 0.5, 0.1)
    assert "fmi3DoStep must not be called in state 'error'" in inst.messages[-1][1]
    assert inst.get("vector_out") == [8.0, -10.0, 13.0]  # get for diagnostics
    inst.slave.reset()
    inst.initialize()
    assert inst.get("vector_in") == [1.0, 2.0, 3.0]
    refused(inst.slave.setFloat64, [inst.vr("vector_in")], [1.0, 2.0, 3.0, 4.0])
    assert "nValues = 4" in inst.messages[-1][1]


def test_time_is_read_only_and_of_type_float64(slave3):
    inst = slave3("TypesFeedthrough")
    time = inst.vr("time")
    inst.initialize(start_time=1.0)
    inst.step(1.0, 0.25)
    assert inst.slave.getFloat64([time]) == [1.25]
    refused(inst.slave.setFloat64, [time], [0.0])
    assert "the independent variable 'time' (value reference 25) cannot be set" in inst.messages[-1][1]
    inst.slave.reset()
    refused(inst.slave.getInt32, [time])
    assert "variable 'time' (value reference 25) is not of type Int32" in inst.messages[-1][1]


@pytest.mark.parametrize("call, message", [
    (lambda s: s.slave.getInt32([s.vr("int8_in")]), "variable 'int8_in' (value reference 2) is not of type Int32"),
    (lambda s: s.slave.getInt32([s.vr("enum_in")]), "is not of type Int32"),  # an Enumeration is an Int64
    (lambda s: s.slave.setInt64([s.vr("enum_in")], [4]), "invalid value 4 for variable 'enum_in': must lie in [1, 3]"),
    (lambda s: s.slave.setInt64([s.vr("enum_in")], [2**40]), "not an item's value"),
    (lambda s: s.slave.setString([s.vr("string_in")], [None]), "NULL is no value for String variable 'string_in'"),
    (lambda s: s.slave.setFloat64([s.vr("float64_out")], [1.0]), "'float64_out' cannot be set"),
    (lambda s: s.slave.setFloat64([s.vr("terminate_time")], [1.0]), "'terminate_time' cannot be set after"),
    (lambda s: s.slave.setFloat32([s.vr("float32_in")], [math.inf]), "not a finite number"),
    (lambda s: s.slave.getFloat64([999]), "unknown value reference 999"),
])
def test_a_refused_call_is_an_error_and_leaves_the_instance_terminated(slave3, call, message):
    """FMI 3.0, 2.3.1: a function that returns fmi3Error puts the FMU into the Terminated state:
    get for diagnostics, fmi3Reset; no step, no set. (FMI 2.0's build leaves it as it was.)"""
    inst = slave3("Fmi3Types")
    inst.initialize()
    inst.set("enum_in", 2)
    assert refused(call, inst).status == fmi3Error
    assert message in inst.messages[-1][1], inst.messages
    assert inst.get("enum_in") == 2 and inst.get("string_in") == "s"  # unchanged, and readable
    for again in (lambda: inst.step(0.0, 0.1), lambda: inst.set("float64_in", 1.0), inst.slave.terminate):
        assert refused(again).status == fmi3Error
        assert "in state 'error'" in inst.messages[-1][1]
    inst.slave.reset()
    inst.initialize()
    inst.step(0.0, 0.1)
    assert inst.get("enum_in") == 1


def test_an_fmi2_refusal_leaves_the_instance_as_it_was(fmu_instance):
    """The contrast: the FMI 2.0 build of the same framework goes on after a refused call."""
    inst = fmu_instance("TypesFeedthrough")
    with pytest.raises(FMICallException):
        inst.slave.getInteger([inst.variables["real_in"].valueReference])
    inst.step(0.1)
    assert inst.get("x_out") == pytest.approx(math.exp(-0.1), rel=1e-9)


# ---- the end the model asks for ------------------------------------------------------------------------


@pytest.mark.parametrize("early_return_allowed", [False, True])
@pytest.mark.parametrize("terminate_time", [0.25, 0.2])  # inside a step; at a communication point
def test_the_terminate_request_is_terminate_simulation(slave3, terminate_time, early_return_allowed):
    inst = slave3("TypesFeedthrough", earlyReturnAllowed=early_return_allowed)
    inst.set("terminate_time", terminate_time)
    inst.initialize()
    assert inst.step(0.0, 0.1) == (False, False, False, 0.1)
    assert inst.step(0.1, 0.1) == (False, False, False, 0.2)
    # fmi3OK (no exception), terminateSimulation, the time reached; early return only where allowed
    assert inst.step(0.2, 0.1) == (False, True, early_return_allowed, terminate_time)
    assert inst.get("x_out") == pytest.approx(math.exp(-terminate_time), rel=1e-9)  # the outputs at that time
    assert inst.get("counter") == 2 and inst.get("time") == terminate_time
    assert inst.messages == []  # an end is no warning (a debug message with logging on)
    state = inst.slave.getFMUState()
    for call in (lambda: inst.step(terminate_time, 0.1), lambda: inst.set("real_in", 1.0)):
        assert refused(call).status == fmi3Error
        assert "must not be called in state 'ended by the model'" in inst.messages[-1][1]
        inst.slave.setFMUState(state)  # each refusal leaves it Terminated (error): back to the end
    inst.slave.freeFMUState(state)
    inst.slave.reset()
    inst.set("terminate_time", terminate_time)
    inst.initialize()
    inst.step(0.0, 0.2)
    inst.step(0.2, 0.2)
    state = inst.slave.getFMUState()  # after the end: FMU state, get, terminate
    inst.slave.freeFMUState(state)
    assert inst.slave.terminate() == fmi3OK


def test_the_end_is_logged_as_debug_with_logging_on(slave3):
    inst = slave3("TypesFeedthrough", loggingOn=True)
    inst.set("terminate_time", 0.05)
    inst.initialize()
    assert inst.step(0.0, 0.1)[1:] == (True, False, 0.05)
    (message,) = inst.logged(fmi3OK)
    assert "ends the simulation at t = 0.05 s (terminate_time reached)" in message


# ---- the faults ------------------------------------------------------------------------------------------

FAIL_TIME, H = 0.25, 0.1
# phase -> (the call that fails, its status, the communication point it fails at)
PHASES = {
    1: ("fmi3EnterInitializationMode", fmi3Error, 0.0),
    2: ("fmi3ExitInitializationMode", fmi3Error, 0.0),
    3: ("fmi3DoStep", fmi3Error, 0.3),
    4: ("fmi3GetFloat64", fmi3Error, 0.3),
    5: ("fmi3SetFloat64", fmi3Error, 0.3),
    6: ("fmi3Terminate", fmi3Error, 0.5),
    7: ("fmi3DoStep", fmi3Fatal, 0.3),
    8: ("fmi3EnterInitializationMode", fmi3Error, 0.0),  # its experiment part: FMI 2.0's fmi2SetupExperiment
}
FAULT_VARIABLES = {"Fmi3Types": ("float64_in", "float64_out"), "TypesFeedthrough": ("real_in", "real_out")}


def typical_run(inst: Slave3, n: int = 5):
    """Initialization, n steps of H each with a set of the Float64 input and a get of its output
    before, terminate. Returns the failure as (function, status, communication point) or None."""
    given, read = FAULT_VARIABLES[inst.identifier]
    t = 0.0
    try:
        inst.slave.enterInitializationMode(startTime=0.0)
        inst.slave.exitInitializationMode()
        for k in range(n):
            inst.set(given, float(k))
            inst.get(read)
            inst.step(t, H)
            t = round((k + 1) * H, 12)
        inst.slave.terminate()
    except FMICallException as exc:
        return exc.function, exc.status, t
    return None


@pytest.mark.parametrize("identifier", ["Fmi3Types", "TypesFeedthrough"])
@pytest.mark.parametrize("phase", sorted(PHASES))
def test_each_fail_phase_fails_its_fmi3_call_and_follows_the_state_machine(slave3, identifier, phase):
    inst = slave3(identifier)
    inst.set("fail_phase", phase)
    inst.set("fail_time", FAIL_TIME)
    assert typical_run(inst) == PHASES[phase]
    function, status, _ = PHASES[phase]
    (message,) = inst.logged(status)
    assert message.startswith(function) and f"fail_phase = {phase}" in message
    if phase == 8 and identifier == "Fmi3Types":
        assert "(its experiment)" in message
    given, read = FAULT_VARIABLES[identifier]
    if phase in (4, 5):
        assert f"'{read}'" in message if phase == 4 else f"'{given}'" in message
    if status == fmi3Fatal:  # nothing but fmi3FreeInstance any more
        for call in (lambda: inst.get(read), inst.slave.reset, inst.slave.terminate, lambda: inst.step(0.3, H)):
            assert refused(call).status == fmi3Error
        assert "in state 'fatal'" in inst.messages[-1][1]
        return
    # Terminated after the error: get for diagnostics, fmi3Reset (or fmi3SetFMUState); nothing else
    assert isinstance(inst.get(read), float)
    for call in (inst.slave.terminate, lambda: inst.step(0.3, H), lambda: inst.set(given, 1.0),
                 lambda: inst.slave.enterInitializationMode(startTime=0.0)):
        assert refused(call).status == fmi3Error
    assert "in state 'error'" in inst.messages[-1][1]
    inst.slave.reset()  # back to the start values: fail_phase 0
    assert inst.get("fail_phase") == 0
    assert typical_run(inst) is None


@pytest.mark.parametrize("identifier", ["Fmi3Types", "TypesFeedthrough"])
def test_an_instance_named_fail_instantiate_is_refused(slave3, identifier):
    with pytest.raises(Exception, match="Failed to instantiate"):
        slave3(identifier, instance_name="fail_instantiate_3")


def test_instantiation_refuses_event_mode_a_wrong_token_and_other_interfaces(fmi3_fmus, tmp_path):
    messages = []
    with pytest.raises(Exception, match="Failed to instantiate"):
        Slave3(fmi3_fmus["Fmi3Types"], tmp_path / "a", eventModeUsed=True)
    md = read_model_description(fmi3_fmus["Fmi3Types"])
    slave = FMU3Slave(guid="{wrong}", unzipDirectory=extract(fmi3_fmus["Fmi3Types"], tmp_path / "b"),
                      modelIdentifier="Fmi3Types", instanceName="i")
    try:
        with pytest.raises(Exception, match="Failed to instantiate"):
            slave.instantiate(logMessage=lambda env, status, category, text: messages.append((status, text.decode())))
        log = slave.logMessage  # the callback fmpy keeps alive
        assert not slave.fmi3InstantiateModelExchange(b"i", md.instantiationToken.encode(), None, False, False,
                                                      None, log)
        assert not slave.fmi3InstantiateScheduledExecution(b"i", md.instantiationToken.encode(), None, False, False,
                                                           None, log, fmi3ClockUpdateCallback(),
                                                           fmi3LockPreemptionCallback(),
                                                           fmi3UnlockPreemptionCallback())
    finally:
        slave.freeLibrary()
    assert [status for status, _ in messages] == [fmi3Error] * 3
    assert "wrong instantiation token '{wrong}'" in messages[0][1]
    assert all("supports Co-Simulation only" in text for _, text in messages[1:])


@pytest.mark.parametrize("call, function", [
    (lambda s: s.slave.enterEventMode(), "fmi3EnterEventMode"),
    (lambda s: s.slave.enterStepMode(), "fmi3EnterStepMode"),
    (lambda s: s.slave.updateDiscreteStates(), "fmi3UpdateDiscreteStates"),
    (lambda s: s.slave.getClock([0]), "fmi3GetClock"),
    (lambda s: s.slave.getOutputDerivatives([s.vr("float64_out")], [1]), "fmi3GetOutputDerivatives"),
    (lambda s: s.slave.getDirectionalDerivative([s.vr("float64_out")], [s.vr("float64_in")], [1.0]),
     "fmi3GetDirectionalDerivative"),
    (lambda s: s.slave.enterConfigurationMode(), "fmi3EnterConfigurationMode"),
    (lambda s: s.slave.fmi3GetNumberOfVariableDependencies(s.slave.component, s.vr("float64_out"),
                                                           ctypes.byref(ctypes.c_size_t())),
     "fmi3GetNumberOfVariableDependencies"),  # (fmpy's getNumberOfVariableDependencies fails in ctypes)
    (lambda s: s.slave.fmi3SetTime(s.slave.component, 0.0), "fmi3SetTime"),
])
def test_what_the_fmu_does_not_support_is_an_error_with_a_reason(slave3, call, function):
    inst = slave3("Fmi3Types")
    inst.initialize()
    assert refused(call, inst).status == fmi3Error
    assert inst.messages[-1][1].startswith(f"{function} is not supported: ")
    assert refused(lambda: inst.step(0.0, 0.1)).status == fmi3Error  # Terminated, as after any error


def test_float64_out_is_nan_from_nonfinite_time_on(slave3):
    inst = slave3("Fmi3Types")
    inst.set("nonfinite_time", 0.3)
    inst.initialize()
    values = [inst.get("float64_out")]
    for k in range(5):
        inst.step(round(k * H, 12), H)
        values.append(inst.get("float64_out"))
    assert values[:3] == [0.25] * 3 and all(math.isnan(v) for v in values[3:])


def test_log_messages_escape_the_hash_sign(fmi3_fmus, tmp_path):
    """FMI 3.0: '#' starts a #<valueReference># reference in a message; a literal one is doubled."""
    messages = []
    md = read_model_description(fmi3_fmus["Fmi3Types"])
    slave = FMU3Slave(guid=md.instantiationToken, unzipDirectory=extract(fmi3_fmus["Fmi3Types"], tmp_path / "u"),
                      modelIdentifier="Fmi3Types", instanceName="fail_instantiate #1")
    try:
        with pytest.raises(Exception, match="Failed to instantiate"):
            slave.instantiate(logMessage=lambda env, status, category, text: messages.append(text.decode()))
    finally:
        slave.freeLibrary()
    (message,) = messages
    assert "by the instance name 'fail_instantiate ##1'" in message


# ---- FMU state ----------------------------------------------------------------------------------------------


def test_fmu_state_keeps_strings_binaries_and_arrays(slave3):
    inst = slave3("Fmi3Types")
    inst.initialize()
    inst.set("binary_in", b"\x01\x02")
    inst.set("string_in", "abc")
    inst.set("vector_in", [7.0, 8.0, 9.0])
    inst.step(0.0, H)
    state = inst.slave.getFMUState()
    short = inst.slave.serializeFMUState(state)
    inst.set("binary_in", bytes(range(256)) * 40)
    inst.set("string_in", "x" * 5000)
    inst.set("vector_in", [0.0, 0.0, 0.0])
    inst.step(H, H)
    long = inst.slave.serializeFMUState(inst.slave.getFMUState())
    assert len(long) - len(short) == 2 * (256 * 40 - 2) + 2 * (5000 - 3)  # in and out, each
    inst.slave.setFMUState(state)
    assert (inst.get("binary_out"), inst.get("string_out"), inst.get("vector_out"), inst.get("time")) == (
        b"\x01\x02", "abc", [14.0, 16.0, 18.0], H)
    inst.slave.freeFMUState(state)
    for blob, expected in ((long, bytes(range(256)) * 40), (short, b"\x01\x02")):
        restored = inst.slave.deserializeFMUState(blob)
        inst.slave.setFMUState(restored)
        inst.slave.freeFMUState(restored)
        assert inst.get("binary_out") == expected
    inst.step(H, H)  # on from the short state's communication point
    assert inst.get("time") == pytest.approx(2 * H)
    refused(inst.slave.deserializeFMUState, long[:-1])
    assert "do not fit" in inst.messages[-1][1]


ASAN_DRIVER = r"""
/* The FMI 3.0 layer's String, Binary and array paths under AddressSanitizer: sets, gets, the outputs
 * computed during initialization, FMU state get/set/reuse/serialization, reset, free. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmi3Functions.h"
#include "fmu_framework.h"

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    (void)env; (void)category;
    printf("log %d: %s\n", (int)status, message);
}

#define CHECK(call) do { if ((call) > fmi3Discard) { printf("failed: %s\n", #call); return 1; } } while (0)

int main(void) {
    const fmi3ValueReference s_in = VR_string_in, s_out = VR_string_out, b_in = VR_binary_in, b_out = VR_binary_out;
    const fmi3ValueReference v_in = VR_vector_in, m_gain = VR_matrix_gain;
    fmi3String text;
    fmi3Binary bytes;
    size_t size, n;
    fmi3FMUState state = NULL, copy = NULL;
    fmi3Float64 vector[3] = {1.0, 2.0, 3.0}, gain = 3.0;
    unsigned char *big = malloc(100000), *blob;
    int k;
    fmi3Instance c = fmi3InstantiateCoSimulation("asan", INSTANTIATION_TOKEN, NULL, 0, 0, 0, 0, NULL, 0, NULL,
                                                 logger, NULL);
    if (!c || !big) return 1;
    memset(big, 0xab, 100000);
    CHECK(fmi3SetFloat64(c, &m_gain, 1, &gain, 1));
    CHECK(fmi3EnterInitializationMode(c, 0, 0.0, 0.0, 0, 0.0));
    for (k = 0; k < 3; k++) { /* outputs computed from the values so far, over and over */
        const fmi3Byte two[2] = {(fmi3Byte)k, 0};
        const fmi3Byte *p = two;
        size = 2;
        text = k % 2 ? "odd" : "even";
        CHECK(fmi3SetString(c, &s_in, 1, &text, 1));
        CHECK(fmi3SetBinary(c, &b_in, 1, &size, &p, 1));
        CHECK(fmi3GetString(c, &s_out, 1, &text, 1));
        CHECK(fmi3GetBinary(c, &b_out, 1, &size, &bytes, 1));
    }
    CHECK(fmi3ExitInitializationMode(c));
    CHECK(fmi3GetFMUState(c, &state));
    size = 100000;
    bytes = big;
    CHECK(fmi3SetBinary(c, &b_in, 1, &size, &bytes, 1));
    CHECK(fmi3SetFloat64(c, &v_in, 1, vector, 3));
    CHECK(fmi3DoStep(c, 0.0, 0.01, 1, NULL, NULL, NULL, NULL));
    CHECK(fmi3GetBinary(c, &b_out, 1, &size, &bytes, 1));
    if (size != 100000 || bytes[99999] != 0xab) return 2;
    CHECK(fmi3GetFMUState(c, &state)); /* reused */
    CHECK(fmi3SerializedFMUStateSize(c, state, &n));
    blob = malloc(n);
    CHECK(fmi3SerializeFMUState(c, state, blob, n));
    CHECK(fmi3DeserializeFMUState(c, blob, n, &copy));
    if (fmi3DeserializeFMUState(c, blob, n - 1, &state) != fmi3Error) return 3; /* truncated */
    CHECK(fmi3Reset(c));
    size = 0;
    bytes = NULL;
    CHECK(fmi3SetBinary(c, &b_in, 1, &size, &bytes, 1)); /* an empty Binary */
    CHECK(fmi3SetFMUState(c, copy));
    CHECK(fmi3GetBinary(c, &b_out, 1, &size, &bytes, 1));
    if (size != 100000) return 4;
    CHECK(fmi3Reset(c));
    CHECK(fmi3GetBinary(c, &b_out, 1, &size, &bytes, 1));
    CHECK(fmi3SetFMUState(c, state));
    CHECK(fmi3FreeFMUState(c, &state));
    CHECK(fmi3FreeFMUState(c, &copy));
    free(blob);
    free(big);
    fmi3FreeInstance(c);
    printf("done\n");
    return 0;
}
"""


def test_fmi3_memory_is_clean_under_address_sanitizer(fmi3_fmus, tmp_path):
    """Fmi3Types' own FMI 3.0 sources with the driver above and -fsanitize=address,undefined: no leak,
    no use after free, no overflow (LeakSanitizer runs at exit)."""
    run_sanitized(fmi3_fmus["Fmi3Types"], source_files(3), ASAN_DRIVER, tmp_path)


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-q"]))
