"""One FMI 2.0 Co-Simulation instance for the tests, driven through fmpy's FMU2Slave.

fmpy is an importer independent of cosim's own slaves (cosim/slaves.py): the FMU tests check the FMUs
with it, so nothing here imports cosim. Use it through the ``fmu_instance`` fixture of conftest.py,
which closes every instance it made, or as a context manager.

What it takes care of:

- extraction into a temporary folder named ``fmu-instance-<model>-*`` that :meth:`FMUInstance.close`
  removes (the session's leftover check in conftest.py names any folder a test forgot);
- its own logger callback, referenced by the instance for its whole life, that stores every message
  as ``(status, message)`` in :attr:`FMUInstance.messages`. Never fmpy's ``simulate_fmu(logger=...)``:
  it installs a process-wide native proxy that keeps pointing at the callback after it is freed
  (docs/design.md, "Known toolchain facts");
- the instance's state, followed from the return status of every FMI call (also the ones a test
  makes on :attr:`FMUInstance.slave` directly): :meth:`close` calls fmi2Terminate only in step mode
  and not after an error (FMI 2.0 forbids it in the error state), then fmi2FreeInstance exactly once
  (fmpy unloads the library with it; a second call segfaults).
"""

from __future__ import annotations

import operator
import shutil
import tempfile
from pathlib import Path

import numpy as np
from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE, fmi2Error,
)

EXTRACT_PREFIX = "fmu-instance-"


class FMU2TrackedSlave(FMU2Slave):
    """FMU2Slave that reports the outcome of every FMI call to its FMUInstance. fmpy 0.3 routes
    every FMI function through ``_call``, which raises FMICallException above fmi2Warning. (The
    name must start with "FMU2": fmpy picks the FMI version's functions by the class name.)"""

    def __init__(self, on_call, **kwargs):
        self._on_call = on_call
        super().__init__(**kwargs)

    def _call(self, fname, *args):
        try:
            result = super()._call(fname, *args)
        except FMICallException as exc:
            self._on_call(fname, exc.status)
            raise
        self._on_call(fname, None)
        return result


class FMUInstance:
    """An FMU extracted to its own temporary folder and instantiated with fmpy's FMU2Slave.

    ``slave`` is the FMU2Slave for raw FMI calls; ``description`` the model description;
    ``messages`` the ``(status, message)`` pairs the FMU logged; ``time`` the communication point of
    the next :meth:`step`."""

    def __init__(self, path: str | Path, instance_name: str | None = None, logging_on: bool = False):
        self.path = str(path)
        self.description = read_model_description(self.path)
        self.identifier = self.description.coSimulation.modelIdentifier
        self.variables = {v.name: v for v in self.description.modelVariables}
        self.messages: list[tuple[int, str]] = []
        self.time = 0.0
        self.initialized = False  # in step mode (fmi2ExitInitializationMode succeeded, no terminate/reset since)
        self.failed = False       # an FMI call returned fmi2Error or fmi2Fatal (cleared by reset / setFMUstate)
        self.closed = False
        self._real_outputs = [v.valueReference for v in self.description.modelVariables
                              if v.causality == "output" and v.type == "Real"]

        def logger(env, name, status, category, message):
            self.messages.append((status, message.decode("utf-8", "replace")))

        # ctypes keeps no reference to a callback: the instance does, for its whole life
        self._logger = fmi2CallbackLoggerTYPE(logger)
        self._allocate = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._free = fmi2CallbackFreeMemoryTYPE(free)
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = self._logger
        self._callbacks.allocateMemory = self._allocate
        self._callbacks.freeMemory = self._free

        self.unzipdir = tempfile.mkdtemp(prefix=f"{EXTRACT_PREFIX}{self.identifier}-")
        self.slave: FMU2Slave | None = None
        try:
            extract(self.path, self.unzipdir)
            self.slave = FMU2TrackedSlave(self._on_call, guid=self.description.guid,
                                          unzipDirectory=self.unzipdir, modelIdentifier=self.identifier,
                                          instanceName=instance_name or self.identifier)
            self.slave.instantiate(callbacks=self._callbacks, loggingOn=logging_on)
        except BaseException:
            if self.slave is not None:
                self.slave.freeLibrary()  # instantiate failed: there is no component to free
                self.slave = None
            shutil.rmtree(self.unzipdir, ignore_errors=True)
            self.closed = True
            raise

    # ---- state, followed from the FMI calls ----------------------------------------------------

    def _on_call(self, function: str, failure: int | None) -> None:
        """``failure``: None when the call succeeded, else the status it raised with."""
        if failure is not None:
            if failure >= fmi2Error:
                self.failed = True
            return
        if function == "fmi2ExitInitializationMode":
            self.initialized = True
        elif function in ("fmi2Terminate", "fmi2Reset"):
            self.initialized = False
        if function in ("fmi2Reset", "fmi2SetFMUstate"):  # the two ways out of the error state
            self.failed = False

    # ---- variables -------------------------------------------------------------------------------

    def _variable(self, name: str):
        try:
            return self.variables[name]
        except KeyError:
            raise KeyError(f"{self.identifier} has no variable {name!r}") from None

    def set(self, name: str, value) -> None:
        """Set one variable by name, with the setter of its type (Real, Integer or Boolean)."""
        var = self._variable(name)
        if var.type == "Real":
            self.slave.setReal([var.valueReference], [float(value)])
        elif var.type == "Integer":
            self.slave.setInteger([var.valueReference], [operator.index(value)])
        elif var.type == "Boolean":
            if value not in (True, False):  # also 0 and 1; not 0.5 or "no"
                raise TypeError(f"{self.identifier}.{name} is Boolean, got {value!r}")
            self.slave.setBoolean([var.valueReference], [bool(value)])
        else:
            raise TypeError(f"{self.identifier}.{name} is a {var.type}: not supported here")

    def set_values(self, values: dict | None = None, **more) -> None:
        """Set several variables by name, in the order given."""
        for name, value in {**(values or {}), **more}.items():
            self.set(name, value)

    def get(self, name: str):
        """One variable by name: float, int or bool by its type."""
        var = self._variable(name)
        getter = {"Real": self.slave.getReal, "Integer": self.slave.getInteger,
                  "Boolean": self.slave.getBoolean}.get(var.type)
        if getter is None:
            raise TypeError(f"{self.identifier}.{name} is a {var.type}: not supported here")
        return getter([var.valueReference])[0]

    def values(self, *names: str) -> list:
        """Several variables by name, as a list in the order given."""
        return [self.get(name) for name in names]

    def outputs(self) -> np.ndarray:
        """The Real outputs, in model-description order."""
        return np.array(self.slave.getReal(self._real_outputs))

    def output_names(self) -> list[str]:
        """The names of the Real outputs, in the order of :meth:`outputs`."""
        return [v.name for v in self.description.modelVariables if v.causality == "output" and v.type == "Real"]

    # ---- life cycle ------------------------------------------------------------------------------

    def initialize(self, start_values: dict | None = None, start_time: float = 0.0) -> None:
        """fmi2SetupExperiment, fmi2EnterInitializationMode, set ``start_values``,
        fmi2ExitInitializationMode; the next :meth:`step` starts at ``start_time``."""
        self.slave.setupExperiment(startTime=start_time)
        self.slave.enterInitializationMode()
        self.set_values(start_values)
        self.slave.exitInitializationMode()
        self.time = start_time

    def initialization_errors(self, start_values: dict | None = None) -> tuple[bool, list[str]]:
        """Initialize with ``start_values`` and report instead of raising: whether an FMI call failed,
        and every message the FMU logged so far."""
        try:
            self.initialize(start_values)
            failed = False
        except FMICallException:
            failed = True
        return failed, [message for _, message in self.messages]

    def step(self, h: float, n: int = 1) -> None:
        """``n`` steps of ``h`` from :attr:`time`, which advances as the FMU's own time does."""
        for _ in range(n):
            self.slave.doStep(currentCommunicationPoint=self.time, communicationStepSize=h)
            self.time = self.time + h

    def close(self) -> None:
        """Terminate (only in step mode and without an error), free the instance, remove the
        extracted folder. Idempotent."""
        if self.closed:
            return
        self.closed = True
        try:
            if self.initialized and not self.failed:
                self.slave.terminate()
        finally:
            try:
                self.slave.freeInstance()
            finally:
                self.slave = None
                shutil.rmtree(self.unzipdir, ignore_errors=True)

    def __enter__(self) -> FMUInstance:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        state = ("closed" if self.closed else "failed" if self.failed
                 else "initialized" if self.initialized else "instantiated")
        return f"<FMUInstance {self.identifier} {state} t={self.time:g}>"
