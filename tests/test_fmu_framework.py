"""The shared FMI 2.0 framework, exercised through each of the three plant FMUs: FMU state save and
restore, serialization, invalid parameters and wrong-state calls (fmi2Error, never a crash), and
agreement with a second independent importer (libcosimpy, OSP libcosim)."""

from __future__ import annotations

import shutil
import subprocess
import sys
import textwrap
from contextlib import contextmanager

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2Error

from conftest import fmu

# Inputs that move each model away from rest, and an invalid parameter value it must refuse.
CASES = {
    "ServoMotor": {"inputs": {"u": 6.0, "w": 50.0}, "invalid": ("L", -0.238e-3)},
    "GearTrain": {"inputs": {"tau": 0.02, "f": 5.0}, "invalid": ("lead", -2e-3)},
    "CablePlant": {"inputs": {"x": 2.5e-3, "v": 1e-3}, "invalid": ("k_insulation", -5e4)},
}
MODELS = list(CASES)


class Instance:
    """An FMU2Slave with a logger that keeps the messages, extracted to a temporary folder."""

    def __init__(self, identifier: str):
        self.path = fmu(identifier)
        self.description = read_model_description(self.path)
        self.unzipdir = extract(self.path)
        self.vr = {v.name: v.valueReference for v in self.description.modelVariables}
        self.types = {v.name: v.type for v in self.description.modelVariables}
        self.messages: list[tuple[int, str]] = []

        def logger(env, instance_name, status, category, message):
            self.messages.append((status, message.decode("utf-8", "replace")))

        self._logger = fmi2CallbackLoggerTYPE(logger)  # keep a reference: ctypes does not
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = self._logger
        self.slave = FMU2Slave(guid=self.description.guid, unzipDirectory=self.unzipdir,
                               modelIdentifier=self.description.coSimulation.modelIdentifier,
                               instanceName=identifier)
        self.slave.instantiate(callbacks=self.callbacks)

    def set(self, name: str, value) -> None:
        kind = self.types[name]
        setter = {"Real": self.slave.setReal, "Integer": self.slave.setInteger, "Boolean": self.slave.setBoolean}
        setter[kind]([self.vr[name]], [value])

    def outputs(self) -> np.ndarray:
        names = [v.name for v in self.description.modelVariables
                 if v.causality == "output" and v.type == "Real"]
        return np.array(self.slave.getReal([self.vr[n] for n in names]))

    def initialize(self, inputs: dict[str, float]) -> None:
        self.slave.setupExperiment(startTime=0.0)
        self.slave.enterInitializationMode()
        for name, value in inputs.items():
            self.set(name, value)
        self.slave.exitInitializationMode()

    def close(self) -> None:
        self.slave.freeInstance()
        shutil.rmtree(self.unzipdir, ignore_errors=True)


@contextmanager
def instance(identifier: str):
    inst = Instance(identifier)
    try:
        yield inst
    finally:
        inst.close()


def run_steps(inst: Instance, n: int, h: float, t0: float) -> np.ndarray:
    rows = []
    for k in range(n):
        inst.slave.doStep(t0 + k * h, h)
        rows.append(inst.outputs())
    return np.array(rows)


@pytest.mark.parametrize("identifier", MODELS)
def test_state_restore_is_bit_identical(identifier):
    h = 1e-4  # short steps: the motor's electrical transient (0.11 ms) is still under way
    with instance(identifier) as inst:
        inst.initialize(CASES[identifier]["inputs"])
        run_steps(inst, 2, h, 0.0)
        state = inst.slave.getFMUstate()
        first = run_steps(inst, 30, h, 2 * h)
        inst.slave.setFMUstate(state)
        second = run_steps(inst, 30, h, 2 * h)
        assert np.array_equal(first, second)
        # the same through serialization, restored into a fresh copy of the state
        blob = inst.slave.serializeFMUstate(state)
        inst.slave.freeFMUstate(state)
        run_steps(inst, 5, h, 32 * h)  # move away first
        restored = inst.slave.deSerializeFMUstate(blob)
        inst.slave.setFMUstate(restored)
        third = run_steps(inst, 30, h, 2 * h)
        inst.slave.freeFMUstate(restored)
        assert np.array_equal(first, third)
        assert not np.allclose(first[0], first[-1]), "the case must move the model"


@pytest.mark.parametrize("identifier", MODELS)
def test_invalid_parameter_gives_fmi2error_naming_it(identifier):
    name, value = CASES[identifier]["invalid"]
    with instance(identifier) as inst:
        inst.slave.setupExperiment(startTime=0.0)
        inst.slave.enterInitializationMode()
        inst.set(name, value)
        with pytest.raises(FMICallException) as info:
            inst.slave.exitInitializationMode()
        assert info.value.status == fmi2Error
        errors = [msg for status, msg in inst.messages if status == fmi2Error]
        assert errors and f"'{name}'" in errors[-1] and f"{value:g}" in errors[-1], inst.messages
        # the instance refuses to step, but the process lives on and reset recovers it
        with pytest.raises(FMICallException):
            inst.slave.doStep(0.0, 1e-3)
        inst.slave.reset()
        inst.initialize(CASES[identifier]["inputs"])
        run_steps(inst, 3, 1e-3, 0.0)


@pytest.mark.parametrize("identifier", MODELS)
def test_wrong_state_and_wrong_variables_are_errors(identifier):
    with instance(identifier) as inst:
        with pytest.raises(FMICallException):  # doStep before initialization
            inst.slave.doStep(0.0, 1e-3)
        assert any("fmi2DoStep" in msg for _, msg in inst.messages)
        inst.initialize(CASES[identifier]["inputs"])
        with pytest.raises(FMICallException):  # an unknown value reference
            inst.slave.getReal([10_000])
        output = next(v for v in inst.description.modelVariables if v.causality == "output")
        with pytest.raises(FMICallException):  # outputs cannot be set
            inst.slave.setReal([output.valueReference], [1.0])
        fixed = next(v for v in inst.description.modelVariables
                     if v.causality == "parameter" and v.variability == "fixed" and v.type == "Real")
        with pytest.raises(FMICallException):  # fixed parameters cannot change after initialization
            inst.slave.setReal([fixed.valueReference], [1.0])
        assert any(f"'{fixed.name}'" in msg for _, msg in inst.messages)
        with pytest.raises(FMICallException):  # doStep at the wrong communication point
            inst.slave.doStep(5.0, 1e-3)
        inst.slave.doStep(0.0, 1e-3)  # still usable
        inst.slave.terminate()


def test_invalid_call_does_not_crash_a_fresh_process():
    """The same misuse in a separate interpreter: it must end normally (no segfault)."""
    code = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(__file__.rsplit('/', 1)[0])!r})
        from test_fmu_framework import Instance
        from fmpy.fmi1 import FMICallException
        inst = Instance('ServoMotor')
        inst.slave.setupExperiment(startTime=0.0)
        inst.slave.enterInitializationMode()
        inst.set('R', float('nan'))
        try:
            inst.slave.exitInitializationMode()
        except FMICallException:
            print('refused')
        inst.close()
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert "refused" in proc.stdout


@pytest.mark.parametrize("identifier", MODELS)
def test_libcosim_agrees_with_fmpy(identifier):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    h, n = 1e-3, 50
    inputs = CASES[identifier]["inputs"]
    with instance(identifier) as inst:
        inst.initialize(inputs)
        names = [v.name for v in inst.description.modelVariables if v.causality == "output" and v.type == "Real"]
        fmpy_rows = run_steps(inst, n, h, 0.0)

    execution = CosimExecution.from_step_size(step_size=int(round(h * 1e9)))
    slave = execution.add_local_slave(CosimLocalSlave(fmu_path=fmu(identifier), instance_name=identifier.lower()))
    variables = {v.name.decode() if isinstance(v.name, bytes) else v.name: v.reference
                 for v in execution.slave_variables(slave)}
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    for name, value in inputs.items():
        execution.real_initial_value(slave, variables[name], value)
    refs = [variables[name] for name in names]
    rows = []
    for _ in range(n):
        assert execution.step()
        rows.append(observer.last_real_values(slave, refs))
    libcosim_rows = np.array(rows)
    assert np.max(np.abs(libcosim_rows - fmpy_rows)) <= 1e-12 * max(1.0, np.max(np.abs(fmpy_rows)))
