"""Components the master steps: FMU slaves (any FMI 2.0 Co-Simulation FMU) and Python blocks.

Both look the same to the master (:class:`Component`): named variables with units, a list of
inputs and outputs bound to numpy buffers the master owns, ``evaluate`` at a communication point
(direct feed-through), ``do_step`` over a macro step and ``record``. A slave is made from a model
description (:mod:`cosim.descriptions`) that the system structure has already read and checked:
making it extracts the FMU and instantiates it, which only an execution does.

An :class:`FMUSlave` calls the FMI functions directly through ctypes with value-reference and
value buffers allocated once in :meth:`FMUSlave.bind`; the step loop builds no list, dict or ctypes
array (fmpy's convenience ``getReal``/``setReal`` would cost a few microseconds each).
"""

from __future__ import annotations

import ctypes
import shutil
import tempfile
from collections import deque
from pathlib import Path

import numpy as np

from .descriptions import ModelDescription, VariableSpec

FMI_STATUS = {0: "fmi2OK", 1: "fmi2Warning", 2: "fmi2Discard", 3: "fmi2Error", 4: "fmi2Fatal", 5: "fmi2Pending"}


class ComponentError(RuntimeError):
    """A component failed: names it, the simulation time, the status and its last log lines."""

    def __init__(self, component: str, time: float, status: str, detail: str = "", log: list[str] | None = None):
        self.component, self.time, self.status, self.log = component, time, status, list(log or [])
        text = f"component '{component}' failed at t = {time:.6g} s with {status}"
        if detail:
            text += f": {detail}"
        if self.log:
            text += "\n  last log lines of the component:\n" + "\n".join(f"    {line}" for line in self.log)
        super().__init__(text)


class Component:
    """Interface of everything the master steps."""

    name: str
    variables: dict[str, VariableSpec]
    feedthrough: dict[str, tuple[str, ...]]  # output -> inputs it depends on directly

    def arrange(self, names: list[str]) -> list[str]:
        """The order in which this component wants `names` in its output and record buffers."""
        return list(names)

    def bind(self, inputs: list[str], outputs: list[str], output_buffer: np.ndarray,
             recorded: list[str], record_buffer: np.ndarray) -> None:
        """Fix which inputs the master sets, which outputs it reads (into output_buffer, a view the
        master owns) and which variables it records (into record_buffer); after this call the
        component's `input_values` array is what the master writes inputs into."""
        raise NotImplementedError

    def initialize(self, start_time: float, stop_time: float, start_values: dict[str, float]) -> None:
        raise NotImplementedError

    def set_value(self, name: str, value: float, time: float) -> None:
        """Set a tunable parameter or an unconnected input (events; not in the hot loop)."""
        raise NotImplementedError

    def evaluate(self, time: float) -> None:
        """Push the inputs and refresh the outputs at a communication point (feed-through)."""
        raise NotImplementedError

    def do_step(self, time: float, step: float) -> None:
        raise NotImplementedError

    def read_outputs(self) -> None:
        raise NotImplementedError

    def record(self) -> None:
        raise NotImplementedError

    def reset(self) -> None:
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError


# ---- FMU slaves -----------------------------------------------------------------------------------

class FMUSlave(Component):
    """One instance of an FMI 2.0 Co-Simulation FMU."""

    LOG_LINES = 20

    def __init__(self, name: str, model: ModelDescription):
        from fmpy import extract
        from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

        self.name = name
        self.model = model
        self.path = Path(model.path)
        self.variables: dict[str, VariableSpec] = model.variables
        self.feedthrough = dict(model.feedthrough)
        md = model.fmi
        self._scalar = {v.name: v for v in md.modelVariables}
        self.log_lines: deque[str] = deque(maxlen=self.LOG_LINES)
        self._initialized = False
        self._closed = True  # until instantiated
        self._unzipdir = tempfile.mkdtemp(prefix=f"cosim-{name}-")
        try:
            extract(str(self.path), self._unzipdir)

            def logger(env, instance_name, status, category, message):
                text = message.decode("utf-8", "replace") if message else ""
                self.log_lines.append(f"[{FMI_STATUS.get(status, status)}] {text}")

            self._logger = fmi2CallbackLoggerTYPE(logger)  # must outlive the instance
            self._callbacks = fmi2CallbackFunctions()
            self._callbacks.logger = self._logger
            self._fmu = FMU2Slave(guid=md.guid, unzipDirectory=self._unzipdir,
                                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
            self._fmu.instantiate(callbacks=self._callbacks)
        except Exception as exc:
            shutil.rmtree(self._unzipdir, ignore_errors=True)
            raise ComponentError(name, 0.0, "fmi2Instantiate failed", f"{self.path}: {exc}",
                                 list(self.log_lines)) from exc
        self._closed = False
        self._component = self._fmu.component
        dll = self._fmu.dll
        # raw FMI functions (fmpy has set their argtypes): called without any per-call conversion
        self._set_real = dll.fmi2SetReal
        self._get_real = dll.fmi2GetReal
        self._get_integer = dll.fmi2GetInteger
        self._do_step = dll.fmi2DoStep

    # -- set-up (not in the hot loop) --

    def bind(self, inputs, outputs, output_buffer, recorded, record_buffer):
        for name in inputs:
            if self._scalar[name].type != "Real":
                raise ValueError(f"{self.name}.{name}: only Real inputs can be connected")
        self.inputs, self.outputs = list(inputs), list(outputs)
        n_in = len(inputs)
        self.input_values = np.zeros(n_in)
        self._in_vr = (ctypes.c_uint * max(1, n_in))(*[self._scalar[n].valueReference for n in inputs])
        self._in_buf = (ctypes.c_double * max(1, n_in)).from_buffer(self.input_values) if n_in else None
        self._n_in = n_in
        self._out_real, self._out_int = self._split(outputs, output_buffer)
        self._rec_real, self._rec_int = self._split(recorded, record_buffer)
        self.output_values = output_buffer

    def _split(self, names, buffer):
        """Buffers for one getReal and one getInteger call that fill `buffer` (Reals in place)."""
        real_pos = [k for k, n in enumerate(names) if self._scalar[n].type == "Real"]
        int_pos = [k for k, n in enumerate(names) if self._scalar[n].type != "Real"]
        real = None
        if real_pos:
            if real_pos != list(range(real_pos[0], real_pos[0] + len(real_pos))):
                raise ValueError("Real variables must come first")  # the master orders them so
            view = buffer[real_pos[0]:real_pos[-1] + 1]
            vr = (ctypes.c_uint * len(real_pos))(*[self._scalar[names[k]].valueReference for k in real_pos])
            real = (vr, len(real_pos), (ctypes.c_double * len(real_pos)).from_buffer(view))
        integer = None
        if int_pos:
            vr = (ctypes.c_uint * len(int_pos))(*[self._scalar[names[k]].valueReference for k in int_pos])
            values = np.zeros(len(int_pos), dtype=np.int32)
            integer = (vr, len(int_pos), (ctypes.c_int * len(int_pos)).from_buffer(values), values,
                       buffer[int_pos[0]:int_pos[-1] + 1])
        return real, integer

    def arrange(self, names):
        # Reals first: one fmi2GetReal and one fmi2GetInteger call fill the buffer
        return sorted(names, key=lambda n: self._scalar[n].type != "Real")

    def _check(self, status: int, what: str, time: float) -> None:
        if status > 1:  # fmi2Discard, fmi2Error, fmi2Fatal
            raise ComponentError(self.name, time, FMI_STATUS.get(status, str(status)), what, list(self.log_lines))

    def _set_any(self, name: str, value, time: float) -> None:
        var = self._scalar.get(name)
        if var is None:
            raise KeyError(name)
        vr = (ctypes.c_uint * 1)(var.valueReference)
        if var.type == "Real":
            status = self._fmu.fmi2SetReal(self._component, vr, 1, (ctypes.c_double * 1)(float(value)))
        elif var.type == "Integer":
            status = self._fmu.fmi2SetInteger(self._component, vr, 1, (ctypes.c_int * 1)(int(value)))
        elif var.type == "Boolean":
            status = self._fmu.fmi2SetBoolean(self._component, vr, 1, (ctypes.c_int * 1)(1 if value else 0))
        else:
            raise ValueError(f"{self.name}.{name}: type {var.type} cannot be set")
        self._check(status, f"setting {name} = {value!r}", time)

    def initialize(self, start_time, stop_time, start_values):
        fmu = self._fmu
        self._check(fmu.fmi2SetupExperiment(self._component, 0, 0.0, start_time, 1, stop_time),
                    "fmi2SetupExperiment", start_time)
        self._check(fmu.fmi2EnterInitializationMode(self._component), "fmi2EnterInitializationMode", start_time)
        for name, value in start_values.items():
            self._set_any(name, value, start_time)
        if self._n_in:
            self._check(self._set_real(self._component, self._in_vr, self._n_in, self._in_buf),
                        "setting the inputs", start_time)
        self._check(fmu.fmi2ExitInitializationMode(self._component), "fmi2ExitInitializationMode", start_time)
        self._initialized = True
        self._now = start_time  # [s] the FMU's time, for messages
        self.read_outputs()

    def set_value(self, name, value, time):
        self._set_any(name, value, time)

    # -- the hot loop --

    def evaluate(self, time):
        if self._n_in:
            status = self._set_real(self._component, self._in_vr, self._n_in, self._in_buf)
            if status > 1:
                self._check(status, "fmi2SetReal of the inputs", time)
        self._now = time
        self.read_outputs()

    def do_step(self, time, step):
        if self._n_in:
            status = self._set_real(self._component, self._in_vr, self._n_in, self._in_buf)
            if status > 1:
                self._check(status, "fmi2SetReal of the inputs", time)
        status = self._do_step(self._component, time, step, 1)
        if status > 1:
            self._check(status, f"fmi2DoStep({time:.9g}, {step:g})", time)
        self._now = time + step

    def read_outputs(self):
        real, integer = self._out_real, self._out_int
        if real is not None:
            status = self._get_real(self._component, real[0], real[1], real[2])
            if status > 1:
                self._check(status, "fmi2GetReal of the outputs", self._now)
        if integer is not None:
            status = self._get_integer(self._component, integer[0], integer[1], integer[2])
            if status > 1:
                self._check(status, "fmi2GetInteger of the outputs", self._now)
            np.copyto(integer[4], integer[3])

    def record(self):
        real, integer = self._rec_real, self._rec_int
        if real is not None:
            self._get_real(self._component, real[0], real[1], real[2])
        if integer is not None:
            self._get_integer(self._component, integer[0], integer[1], integer[2])
            np.copyto(integer[4], integer[3])

    # -- life cycle --

    def reset(self):
        """fmi2Reset: back to the instantiated state, ready for a new initialization (never a second
        setupExperiment on an initialized FMU)."""
        if self._initialized:
            self._fmu.fmi2Terminate(self._component)
            self._fmu.fmi2Reset(self._component)
            self._initialized = False
        self.log_lines.clear()

    keep_open = False  # True for slaves a sweep worker reuses across runs (see SlaveCache)

    def close(self):
        if self.keep_open:  # reused for the next run: terminate and reset, do not free
            self.reset()
            return
        self.free()

    def free(self):
        if self._closed:
            return
        self._closed = True
        try:
            if self._initialized:
                self._fmu.fmi2Terminate(self._component)
        finally:
            # fmpy's freeInstance also unloads the library: this object must not be used again
            self._fmu.freeInstance()
            shutil.rmtree(self._unzipdir, ignore_errors=True)


class SlaveCache:
    """FMU instances kept across runs (a sweep worker): each (FMU file, component name) is extracted
    and instantiated once, then fmi2Reset between runs. Free them with :meth:`close`."""

    def __init__(self):
        self._slaves: dict[tuple[str, str], FMUSlave] = {}

    def get(self, name: str, model: ModelDescription) -> FMUSlave:
        key = (str(Path(model.path).resolve()), name)
        slave = self._slaves.get(key)
        if slave is None:
            slave = FMUSlave(name, model)
            slave.keep_open = True
            self._slaves[key] = slave
        else:
            slave.reset()
        return slave

    def __len__(self):
        return len(self._slaves)

    def close(self):
        for slave in self._slaves.values():
            slave.free()
        self._slaves.clear()
