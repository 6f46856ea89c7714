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
