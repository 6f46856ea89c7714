import pytest

from cosim.fmu_build import ensure_built


@pytest.fixture(scope="session")
def plant_fmus():
    """The three plant FMUs, built from models_src/ when their sources changed."""
    servo, gear, cable = ensure_built()
    return {"ServoMotor": str(servo), "GearTrain": str(gear), "CablePlant": str(cable)}


def fmu(identifier: str) -> str:
    """One plant FMU (built on demand), for test modules that need only their own."""
    return str(ensure_built([identifier])[0])


def initialization_errors(identifier: str, start_values: dict) -> tuple[bool, list[str]]:
    """Instantiate a plant FMU, set `start_values` in initialization mode and exit it: returns whether
    an FMI call failed and the messages the FMU logged. The logger is this function's own ctypes
    callback, kept alive for the instance's whole life (fmpy's simulate_fmu(logger=...) installs a
    process-wide native proxy that keeps pointing at its callback after it is freed)."""
    import shutil

    from fmpy import extract, read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

    path = fmu(identifier)
    md = read_model_description(path)
    vr = {v.name: (v.valueReference, v.type) for v in md.modelVariables}
    messages: list[str] = []
    logger = fmi2CallbackLoggerTYPE(lambda env, name, status, category, message: messages.append(message.decode()))
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = logger
    unzipdir = extract(path)
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=identifier)
    slave.instantiate(callbacks=callbacks)
    failed = False
    try:
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        for name, value in start_values.items():
            ref, kind = vr[name]
            {"Real": slave.setReal, "Integer": slave.setInteger, "Boolean": slave.setBoolean}[kind]([ref], [value])
        slave.exitInitializationMode()
    except FMICallException:
        failed = True
    finally:
        slave.freeInstance()
        shutil.rmtree(unzipdir, ignore_errors=True)
    return failed, messages
