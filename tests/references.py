"""The monolithic references of tests/test_convergence.py, computed afresh every session in a process of
their own, which conftest.py starts as soon as the session has collected test_convergence.py: their
minutes (scipy's solutions of the whole plant as one ODE, cosim.wirestripper.reference: the open loop at
2 V and the position-fed cut) run on the second core
while the other tests run on the first. A test that needs one waits for it; without a background
process (one test run alone from an interpreter, say) it is computed where it is asked for.

    python tests/references.py FOLDER NAME...   # computes each NAME into FOLDER/NAME.npz
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
NAMES = ("open_loop", "closed_loop")  # in the order test_convergence.py asks for them
WAIT_S = 1800.0  # the longest a test waits for the background process


class ConstantVoltage:
    """The open loop's 'controller': u held at `volts` (the block interface simulate_closed_loop drives)."""

    def __init__(self, volts: float):
        self.volts = volts
        self.input_values, self.output_values = np.zeros(0), np.zeros(1)

    def bind(self, inputs, outputs, output_values, *_):
        self.output_values = output_values

    def initialize(self, *_):
        pass

    def evaluate(self, _time):
        self.output_values[0] = self.volts


def open_loop_plant():
    from cosim.fmu_build import ensure_built
    from cosim.wirestripper.reference import Plant

    motor, gear, cable = ensure_built(["ServoMotor", "GearTrain", "CablePlant"])
    return Plant.from_fmus(motor, gear, cable, cable={"solver_step": 2.5e-5})


def open_loop() -> dict[str, np.ndarray]:
    """The open-loop plant (2 V, 1 s) as one scipy ODE (cosim.wirestripper.reference), the cable's history
    committed every 25 us, its rows every 0.1 ms."""
    from cosim.wirestripper.reference import simulate_closed_loop

    rows = simulate_closed_loop(open_loop_plant(), ConstantVoltage(2.0), 1.0, 1e-4, controller_inputs=())
    return {"time": rows["time"], "plant.cable.f": rows["f"], "plant.cable.cut_depth": rows["cut_depth"]}


def closed_loop_plant():
    from cosim.fmu_build import ensure_built
    from cosim.wirestripper.reference import Plant

    motor, gear, cable = ensure_built(["ServoMotor", "GearTrain", "CablePlant"])
    return Plant.from_fmus(motor, gear, cable, cable={"insulation_thickness": 3.3e-3, "cutting": True})


def closed_loop() -> dict[str, np.ndarray]:
    """The position-fed cut (2 mm/s to 2.6 mm, then held, 1.5 s) as one scipy ODE, the controller
    sampled every 1 ms in it (cosim.wirestripper.reference)."""
    from cosim.wirestripper.controllers import PositionFeed
    from cosim.wirestripper.reference import simulate_closed_loop

    controller = PositionFeed("controller")
    controller.set_value("feed_speed", 2e-3, 0.0)
    controller.set_value("target_position", 2.6e-3, 0.0)
    controller._start_values[:] = controller.values
    return simulate_closed_loop(closed_loop_plant(), controller, 1.5, 1e-3)


class Background:
    """The process computing the references of this session into `folder`."""

    def __init__(self, folder: Path):
        self.folder = folder
        folder.mkdir(parents=True, exist_ok=True)
        env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")])}
        self.log = open(folder / "log.txt", "w")
        self.process = subprocess.Popen([sys.executable, str(HERE / "references.py"), str(folder), *NAMES],
                                        stdout=self.log, stderr=subprocess.STDOUT, env=env, cwd=HERE.parent)

    def load(self, name: str) -> dict[str, np.ndarray]:
        path = self.folder / f"{name}.npz"
        deadline = time.monotonic() + WAIT_S
        while not path.exists():
            if self.process.poll() is not None and not path.exists():
                raise RuntimeError(f"computing the reference '{name}' failed (exit {self.process.returncode}):\n"
                                   + (self.folder / "log.txt").read_text()[-4000:])
            if time.monotonic() > deadline:
                raise RuntimeError(f"the reference '{name}' took longer than {WAIT_S:g} s")
            time.sleep(0.2)
        with np.load(path) as data:
            return {key: data[key] for key in data.files}

    def stop(self) -> None:
        """Kill it if it still runs, and remove its folder (the session's temporary directory stays clean)."""
        if self.process.poll() is None:
            self.process.kill()
        self.process.wait()
        self.log.close()
        shutil.rmtree(self.folder, ignore_errors=True)


BACKGROUND: list[Background] = []  # the session's, when conftest started one


def load(name: str) -> dict[str, np.ndarray]:
    if BACKGROUND:
        return BACKGROUND[0].load(name)
    return globals()[name]()


if __name__ == "__main__":
    folder = Path(sys.argv[1])
    for reference in sys.argv[2:]:
        result = globals()[reference]()
        staged = folder / f".{reference}.npz"  # renamed when complete: a reader never sees half a file
        with open(staged, "wb") as handle:
            np.savez(handle, **result)
        os.replace(staged, folder / f"{reference}.npz")
