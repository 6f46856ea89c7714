"""The shared FMI 2.0 framework, exercised through each of the three plant FMUs: FMU state save and
restore, serialization, invalid parameters and wrong-state calls (fmi2Error, never a crash), the error
state's ways out, and agreement with a second independent importer (libcosimpy, OSP libcosim). Every
FMI type, the faults and the model-requested end: tests/test_types_fmu.py."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2Error

from conftest import fmu
from fmu_instance import FMUInstance

# Inputs that move each model away from rest, and an invalid parameter value it must refuse.
CASES = {
    "ServoMotor": {"inputs": {"u": 6.0, "w": 50.0}, "invalid": ("L", -0.238e-3)},
    "GearTrain": {"inputs": {"tau": 0.02, "f": 5.0}, "invalid": ("lead", -2e-3)},
    "CablePlant": {"inputs": {"x": 4.35e-3, "rotation_speed": 2.0}, "invalid": ("insulation_yield_stress", -1e7)},
}
MODELS = list(CASES)


def run_steps(inst: FMUInstance, n: int, h: float, t0: float) -> np.ndarray:
    """n steps of h from the communication point t0: the Real outputs after each."""
    inst.time = t0
    rows = []
    for _ in range(n):
        inst.step(h)
        rows.append(inst.outputs())
    return np.array(rows)


@pytest.mark.parametrize("identifier", MODELS)
def test_state_restore_is_bit_identical(fmu_instance, identifier):
    h = 1e-4  # short steps: the motor's electrical transient (0.11 ms) is still under way
    inst = fmu_instance(identifier, **CASES[identifier]["inputs"])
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
def test_invalid_parameter_gives_fmi2error_naming_it(fmu_instance, identifier):
    name, value = CASES[identifier]["invalid"]
    inst = fmu_instance(identifier, initialize=False)
    inst.slave.setupExperiment(startTime=0.0)
    inst.slave.enterInitializationMode()
    inst.set(name, value)
    with pytest.raises(FMICallException) as info:
        inst.slave.exitInitializationMode()
    assert info.value.status == fmi2Error
    errors = [msg for status, msg in inst.messages if status == fmi2Error]
    assert errors and f"'{name}'" in errors[-1] and f"{value:g}" in errors[-1], inst.messages
    # the instance refuses to step, but the process lives on and reset recovers it
    with pytest.raises(FMICallException) as info:
        inst.slave.doStep(0.0, 1e-3)
    assert (info.value.function, info.value.status) == ("fmi2DoStep", fmi2Error)
    inst.slave.reset()
    inst.initialize(CASES[identifier]["inputs"])
    run_steps(inst, 3, 1e-3, 0.0)


def _refused(call, *args) -> FMICallException:
    """The FMICallException of a call that must fail with fmi2Error."""
    with pytest.raises(FMICallException) as info:
        call(*args)
    assert info.value.status == fmi2Error, info.value
    return info.value


@pytest.mark.parametrize("identifier", MODELS)
def test_wrong_state_and_wrong_variables_are_errors(fmu_instance, identifier):
    inst = fmu_instance(identifier, initialize=False)
    _refused(inst.slave.doStep, 0.0, 1e-3)  # doStep before initialization
    assert any("fmi2DoStep" in msg for _, msg in inst.messages)
    inst.initialize(CASES[identifier]["inputs"])
    _refused(inst.slave.getReal, [10_000])  # an unknown value reference
    assert "unknown value reference 10000" in inst.messages[-1][1], inst.messages
    # outputs cannot be set (a Real one: the refusal must not be a type mismatch)
    output = next(v for v in inst.description.modelVariables if v.causality == "output" and v.type == "Real")
    _refused(inst.slave.setReal, [output.valueReference], [1.0])
    assert f"'{output.name}'" in inst.messages[-1][1], inst.messages
    fixed = next(v for v in inst.description.modelVariables
                 if v.causality == "parameter" and v.variability == "fixed" and v.type == "Real")
    _refused(inst.slave.setReal, [fixed.valueReference], [1.0])  # fixed parameters cannot change after initialization
    assert any(f"'{fixed.name}'" in msg for _, msg in inst.messages)
    _refused(inst.slave.doStep, 5.0, 1e-3)  # doStep at the wrong communication point
    inst.slave.doStep(0.0, 1e-3)  # still usable
    inst.slave.terminate()



@pytest.mark.parametrize("identifier", MODELS)
def test_the_error_state_admits_diagnostics_restore_and_reset_only(fmu_instance, identifier):
    """FMI 2.0 after an fmi2Error of the model: get (for diagnostics), fmi2SetFMUstate to a state taken
    before, fmi2Reset and fmi2FreeInstance; not fmi2Terminate, a set or a step."""
    name, value = CASES[identifier]["invalid"]
    inst = fmu_instance(identifier, initialize=False)
    inst.slave.setupExperiment(startTime=0.0)
    inst.slave.enterInitializationMode()
    before = inst.slave.getFMUstate()
    inst.set(name, value)
    _refused(inst.slave.exitInitializationMode)
    assert inst.get(name) == value
    for call, args in ((inst.slave.terminate, ()), (inst.set, (name, 1.0)), (inst.slave.doStep, (0.0, 1e-3))):
        _refused(call, *args)
        assert "in state 'error'" in inst.messages[-1][1], inst.messages
    inst.slave.setFMUstate(before)  # initialization mode again, before the invalid value
    inst.slave.freeFMUstate(before)
    assert inst.get(name) != value
    inst.set_values(CASES[identifier]["inputs"])
    inst.slave.exitInitializationMode()
    run_steps(inst, 3, 1e-3, 0.0)

def test_invalid_call_does_not_crash_a_fresh_process():
    """The same misuse in a separate interpreter: it must end normally (no segfault), and close()
    removes the extracted folder there too."""
    code = textwrap.dedent(f"""
        import os, sys
        sys.path.insert(0, {str(__file__.rsplit('/', 1)[0])!r})
        from fmu_instance import FMUInstance
        from fmpy.fmi1 import FMICallException
        inst = FMUInstance({fmu('ServoMotor')!r})
        inst.slave.setupExperiment(startTime=0.0)
        inst.slave.enterInitializationMode()
        inst.set('R', float('nan'))
        try:
            inst.slave.exitInitializationMode()
        except FMICallException:
            print('refused')
        inst.close()
        inst.close()  # idempotent
        print('removed' if not os.path.exists(inst.unzipdir) else 'left ' + inst.unzipdir)
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["refused", "removed"], proc.stdout


@pytest.mark.parametrize("identifier", MODELS)
def test_libcosim_agrees_with_fmpy(fmu_instance, identifier):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    h, n = 1e-3, 50
    inputs = CASES[identifier]["inputs"]
    inst = fmu_instance(identifier, **inputs)
    names = inst.output_names()
    fmpy_rows = run_steps(inst, n, h, 0.0)
    inst.close()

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
