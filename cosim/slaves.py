"""Components the master steps: FMU slaves (any FMI 2.0 or FMI 3.0 Co-Simulation FMU) and Python blocks.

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
from collections import deque
from pathlib import Path

import numpy as np

from .descriptions import ModelDescription, VariableSpec
from .fmi_values import FMI2_TYPES, FMI3_TYPES, TEXT_TYPES, StringTable, Transfer
from .isolation import (CALLS, EVALUATE, GET, INITIALIZE, INSTANTIATE, SET, STATE, STEP, TEARDOWN, Interrupted,
                        call_code)
from .scratch import new_dir as new_scratch_dir

CALLBACK_EXCEPTIONS: list[BaseException] = []  # raised inside an FMU's logger callback, to raise after its call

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
    position = 0  # its place in the system structure
    _mark_step = _mark_get = _mark_evaluate = 0  # its calls' codes in cosim.isolation.CALLS (0: unmarked)
    _calls = ctypes.c_int64()  # where they go until mark() is called: nowhere anyone reads

    def mark(self, position: int) -> None:
        """Its calls are marked as those of the position-th component (the message of a crash names it)."""
        self.position = position
        self._calls = CALLS.call  # this process's marker (a run's child has its own, attached before)
        self._marks = {phase: call_code(position, phase) for phase in
                       (INSTANTIATE, INITIALIZE, SET, STEP, GET, EVALUATE, STATE, TEARDOWN)}
        self._mark_step, self._mark_get, self._mark_evaluate = self._marks[STEP], self._marks[GET], self._marks[EVALUATE]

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

    def save_state(self) -> None:
        """Keep the state to come back to (only FMUs that can: the structure checks)."""
        raise NotImplementedError

    def restore_state(self, time: float) -> None:
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError


# ---- FMU slaves -----------------------------------------------------------------------------------


class EndRequested(Exception):
    """An FMU asked to end the simulation (fmi2Discard with fmi2Terminated, or fmi3DoStep's
    terminateSimulation): a clean end at `time` [s], its last successful time."""

    def __init__(self, component: str, time: float, detail: str = ""):
        self.component, self.time = component, time
        super().__init__(f"{component} ended the simulation at t = {time:.9g} s{': ' + detail if detail else ''}")


FMI2_TERMINATED, FMI2_LAST_SUCCESSFUL_TIME = 3, 2  # fmi2StatusKind


class FMUSlave(Component):
    """One instance of an FMI 2.0 Co-Simulation FMU (FMI3Slave: FMI 3.0). It follows the FMI state
    machine: after fmi2Error only fmi2Reset and fmi2FreeInstance are called, after fmi2Fatal nothing."""

    LOG_LINES = 20
    fmi_version = "2.0"
    TYPES = FMI2_TYPES
    STATUS = FMI_STATUS

    log_file = None  # an open text file every log line is also written to (a run in a child process)

    def __init__(self, name: str, model: ModelDescription, index: int = 0):
        from fmpy import extract

        self.name = name
        self.mark(index)
        self._calls.value = self._marks[INSTANTIATE]
        self.model = model
        self.path = Path(model.path)
        self.variables: dict[str, VariableSpec] = model.variables
        self.feedthrough = dict(model.feedthrough)
        self.log_lines: deque[str] = deque(maxlen=self.LOG_LINES)
        self.strings = StringTable()  # the master gives every component of an execution the same one
        self.problems: list[str] = []  # what went wrong in the teardown (the results are not touched)
        self.state = "new"  # instantiated, initialized, error, fatal, freed
        # an FMU given as its extracted folder (a sweep worker's copy by content) is used in place, never removed
        self._extracted = self.path.is_dir()
        self._unzipdir = str(self.path) if self._extracted else str(new_scratch_dir(name))  # named by pid: removed
        self._fmu = None                                                   # by a later process if this one is killed
        try:
            if not self._extracted:
                extract(str(self.path), self._unzipdir)
            self._instantiate(model.fmi)
        except BaseException as exc:  # an interruption too: nothing extracted stays behind
            if self._fmu is not None:
                self._fmu.freeLibrary()
            self._remove_extracted()
            if not isinstance(exc, Exception):
                raise
            raise ComponentError(name, 0.0, f"{self._prefix}Instantiate failed", f"{self.path}: {exc}",
                                 list(self.log_lines)) from exc
        self.state = "instantiated"
        self._now = 0.0  # [s] the FMU's time, for messages
        self._array_values: dict[int, object] = {}  # FMI 3.0: value reference -> the array's values as set
        self._saved = None  # the FMU state a rollback returns to (save_state)

    _prefix = "fmi2"

    def _log(self, status, message) -> None:
        try:
            text = message.decode("utf-8", "replace") if message else ""
            self.log_lines.append(f"[{self.STATUS.get(status, status)}] {text}")
            if self.log_file is not None:  # kept should the FMU take the process down
                self.log_file.write(f"{self.position} [{self.STATUS.get(status, status)}] {text}\n")
                self.log_file.flush()
        except (KeyboardInterrupt, Interrupted) as exc:  # a signal's, which ctypes would swallow in a callback
            CALLBACK_EXCEPTIONS.append(exc)  # raised again when the call returns (do_step, the step kernel)

    def _instantiate(self, md) -> None:
        from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

        self._logger = fmi2CallbackLoggerTYPE(lambda env, name, status, category, message: self._log(status, message))
        self._callbacks = fmi2CallbackFunctions()  # both must outlive the instance
        self._callbacks.logger = self._logger
        self._fmu = FMU2Slave(guid=md.guid, unzipDirectory=self._unzipdir,
                              modelIdentifier=md.coSimulation.modelIdentifier, instanceName=self.name)
        self._fmu.instantiate(callbacks=self._callbacks)
        self.instance = self._fmu.component
        self._do_step_function = self.function("fmi2DoStep")

    def function(self, name: str):
        """The raw FMI function (fmpy has set its argument types): returns the status, never raises."""
        return self._fmu._functions[name]

    def array_size(self, spec: VariableSpec) -> int:
        return 1

    def same_family(self, spec: VariableSpec, vtype: str) -> bool:
        """Whether `spec` lives in the value-reference space of type `vtype`: FMI 2.0 numbers Reals,
        Integers (with Enumerations), Booleans and Strings separately (OpenModelica from 0 each)."""
        return self.TYPES[spec.type][0] == self.TYPES[vtype][0]

    # -- set-up (not in the hot loop) --

    def bind(self, inputs, outputs, output_buffer, recorded, record_buffer):
        self.inputs, self.outputs = list(inputs), list(outputs)
        # until the master sets them (during initialization, before any source has a value) the
        # connected inputs hold their start values: an enumeration's 0 may be no value of it
        self.input_values = np.array([self._start_code(self.variables[n]) for n in inputs], dtype=float)
        # inputs in the master's order (fresh ones first): one set call per type, each from its positions
        self._input_sets = self._transfers(self.inputs, self.input_values, setting=True)
        # the usual case, Real inputs only: one C call straight from input_values
        only = self._input_sets[0] if len(self._input_sets) == 1 else None
        self._set_inputs = only[0].call if only is not None and only[1] is None and only[0].in_place else None
        self.output_transfers = self._transfers(self.outputs, output_buffer, setting=False)
        self.record_transfers = self._transfers(recorded, record_buffer, setting=False)
        self._output_gets = [t.call if t.in_place else t.get for t in self.output_transfers]
        self._record_gets = [t.call if t.in_place else t.get for t in self.record_transfers]
        self.output_values = output_buffer

    def _transfers(self, names, buffer, setting: bool) -> list:
        """The get (or set) calls that fill `buffer` from (or write it to) the FMU: one Transfer per type
        over the names of that type, which `arrange` made consecutive for the outputs and records (a
        set: with where its values sit among the inputs, None when consecutive, and its view)."""
        by_type: dict[str, list[int]] = {}
        for k, name in enumerate(names):
            by_type.setdefault(self.variables[name].type, []).append(k)
        transfers = []
        for vtype, ks in by_type.items():
            if setting and ks != list(range(ks[0], ks[0] + len(ks))):
                view = np.zeros(len(ks))  # inputs of mixed types in the master's order: gathered first
                transfers.append((Transfer(self, vtype, [self.variables[names[k]] for k in ks], view, True),
                                  np.array(ks, dtype=np.intp), view))
                continue
            view = buffer[ks[0]:ks[-1] + 1]
            transfer = Transfer(self, vtype, [self.variables[names[k]] for k in ks], view, setting)
            transfers.append((transfer, None, view) if setting else transfer)
        return transfers

    def arrange(self, names):
        # grouped by type, Reals (Float64) first: one get call per type fills a consecutive slice
        order = list(self.TYPES)
        return sorted(names, key=lambda n: order.index(self.variables[n].type))

    def _failed(self, status: int, what: str, time: float):
        """Raise the ComponentError of a call that returned fmi2Discard, fmi2Error or fmi2Fatal."""
        if status == 4:
            self.state = "fatal"
        elif status == 3:
            self.state = "error"
        raise ComponentError(self.name, time, self.STATUS.get(status, str(status)), what, list(self.log_lines))

    def _check(self, status: int, what: str, time: float) -> None:
        if status > 1:
            self._failed(status, what, time)

    def _set_any(self, name: str, value, time: float) -> None:
        """Set one variable (start values, events; not in the hot loop). An FMI 3.0 array is set
        whole: its other elements keep the values last set, their start values at first."""
        spec = self.variables.get(name)
        if spec is None:
            raise KeyError(name)
        getter, setter, ctype = self.TYPES[spec.type]
        size = self.array_size(spec)
        stored = self._array_values.get(spec.value_reference)
        if stored is None:
            stored = ((ctype * size)(), (ctypes.c_size_t * size)(), {})  # values, Binary sizes, Binary bytes
            for other in self.variables.values():
                if (size > 1 and other.value_reference == spec.value_reference and other.start is not None
                        and self.same_family(other, spec.type)):
                    self._store_value(stored, other, other.start)
            if size > 1:
                self._array_values[spec.value_reference] = stored
        self._store_value(stored, spec, value)
        values, sizes, _ = stored
        for transfer, _, _ in getattr(self, "_input_sets", ()):  # an array's elements the master does not set
            if (size > 1 and spec.value_reference in transfer.offsets and not transfer.in_place
                    and self.same_family(spec, transfer.type)):
                transfer._store(transfer.offsets[spec.value_reference] + spec.element, self._c_value(spec, value))
        args = [self.instance, (ctypes.c_uint * 1)(spec.value_reference), 1]
        if spec.type == "Binary":
            args += [sizes, values, size]
        else:
            args += [values, size] if self.fmi_version == "3.0" else [values]
        self._check(self.function(setter)(*args), f"setting {name} = {value!r}", time)

    def _store_value(self, stored, spec: VariableSpec, value) -> None:
        values, sizes, alive = stored
        value_c = self._c_value(spec, value)
        if spec.type == "Binary":  # its size beside it, its bytes alive as long as the array
            alive[spec.element], sizes[spec.element] = value_c, len(value_c)
            value_c = ctypes.cast(ctypes.c_char_p(value_c), ctypes.POINTER(ctypes.c_uint8))
        values[spec.element] = value_c

    def _start_code(self, spec: VariableSpec) -> float:
        if spec.start is None:
            return 0.0
        if spec.type in TEXT_TYPES:
            return self.strings.code(bytes.fromhex(spec.start) if spec.type == "Binary" else spec.start)
        return float(spec.start)

    def _c_value(self, spec: VariableSpec, value):
        if spec.type == "String":
            return ("" if value is None else str(value)).encode("utf-8")
        if spec.type == "Binary":
            return value if isinstance(value, bytes) else bytes.fromhex(str(value or ""))  # start: hex digits
        if spec.kind == "boolean":
            return bool(value)
        return float(value) if spec.kind == "real" else int(value)

    def initialize(self, start_time, stop_time, start_values):
        """Start values of parameters and of states (initial exact or approx) in the instantiated
        state, those of inputs in initialization mode (FMI 2.0, 4.2.4; FMI 3.0, 4.2.1)."""
        self._now = start_time
        early = {n: v for n, v in start_values.items() if self.variables[n].causality != "input"}
        for name, value in early.items():  # before fmi2SetupExperiment, as the standard's example does
            self._set_any(name, value, start_time)
        self.state = "initializing"  # from here a Reset is needed before the next initialization
        self._setup_experiment(start_time, stop_time)
        self._enter_initialization(start_time, stop_time)
        for name, value in start_values.items():
            if name not in early:
                self._set_any(name, value, start_time)
        self._push_inputs("setting the inputs", start_time)
        self._check(self.function(f"{self._prefix}ExitInitializationMode")(self.instance),
                    f"{self._prefix}ExitInitializationMode", start_time)
        self.state = "initialized"
        self.read_outputs()

    def _tolerance(self):
        tolerance = self.model.default_experiment.tolerance
        return (1, tolerance) if tolerance is not None else (0, 0.0)

    def _setup_experiment(self, start_time, stop_time):
        defined, tolerance = self._tolerance()
        self._check(self.function("fmi2SetupExperiment")(self.instance, defined, tolerance, start_time, 1, stop_time),
                    "fmi2SetupExperiment", start_time)

    def _enter_initialization(self, start_time, stop_time):
        self._check(self.function("fmi2EnterInitializationMode")(self.instance), "fmi2EnterInitializationMode",
                    start_time)

    def set_value(self, name, value, time):
        self._calls.value = self._marks[SET]
        self._set_any(name, value, time)

    # -- the hot loop --

    def _push_inputs(self, what, time):
        for transfer, positions, view in self._input_sets:
            if positions is not None:
                self.input_values.take(positions, out=view)
            status = transfer.set()
            if status > 1:
                self._failed(status, what, time)

    def _push_inputs_fast(self, time):
        if self._set_inputs is not None:
            status = self._set_inputs()
            if status > 1:
                self._failed(status, f"{self._prefix}Set* of the inputs", time)
        elif self._input_sets:
            self._push_inputs(f"{self._prefix}Set* of the inputs", time)

    def evaluate(self, time):
        self._calls.value = self._mark_evaluate
        self._push_inputs_fast(time)
        self._now = time
        self.read_outputs()

    def do_step(self, time, step):
        self._calls.value = self._mark_step
        self._push_inputs_fast(time)
        status = self._do_step_function(self.instance, time, step, 1)
        if CALLBACK_EXCEPTIONS:
            raise CALLBACK_EXCEPTIONS.pop()
        if status > 1:
            self._step_refused(status, time, step)
        self._now = time + step

    def _step_refused(self, status, time, step):
        """fmi2Discard with fmi2Terminated: the FMU ends the simulation (a clean end, EndRequested);
        any other Discard, Error or Fatal fails the run."""
        if status == 2:
            terminated = ctypes.c_int(0)
            if (self.function("fmi2GetBooleanStatus")(self.instance, FMI2_TERMINATED, ctypes.byref(terminated)) <= 1
                    and terminated.value):
                reached = ctypes.c_double(time)
                self.function("fmi2GetRealStatus")(self.instance, FMI2_LAST_SUCCESSFUL_TIME, ctypes.byref(reached))
                self._now = reached.value
                raise EndRequested(self.name, reached.value, "fmi2DoStep returned fmi2Discard with fmi2Terminated")
        self._failed(status, f"{self._prefix}DoStep({time:.9g}, {step:g})", time)

    def read_outputs(self):
        self._calls.value = self._mark_get
        for get in self._output_gets:
            status = get()
            if status > 1:
                self._failed(status, f"{self._prefix}Get* of the outputs", self._now)

    def record(self):
        self._calls.value = self._mark_get
        for get in self._record_gets:
            status = get()
            if status > 1:
                self._failed(status, f"{self._prefix}Get* of the recorded variables", self._now)

    # -- life cycle --

    # -- rollback (condition events located inside a macro step) --

    def save_state(self) -> None:
        """fmi2GetFMUstate into the one state this slave keeps (overwritten in place after the first)."""
        if self._saved is None:
            self._saved = ctypes.c_void_p()
        self._calls.value = self._marks[STATE]
        self._check(self.function(f"{self._prefix}Get{self._state_word}")(self.instance, ctypes.byref(self._saved)),
                    f"{self._prefix}Get{self._state_word}", self._now)

    def restore_state(self, time: float) -> None:
        self._calls.value = self._marks[STATE]
        self._check(self.function(f"{self._prefix}Set{self._state_word}")(self.instance, self._saved),
                    f"{self._prefix}Set{self._state_word}", time)
        self._now = time

    _state_word = "FMUstate"  # fmi2GetFMUstate; FMI 3.0: fmi3GetFMUState

    def _free_saved_state(self) -> None:
        if self._saved is not None and self.state not in ("fatal", "error", "freed"):  # FreeInstance frees it then
            self.function(f"{self._prefix}Free{self._state_word}")(self.instance, ctypes.byref(self._saved))
        self._saved = None

    def reset(self):
        """Back to the instantiated state, ready for a new initialization (never a second
        setupExperiment on an initialized FMU): fmi2Terminate, then fmi2Reset."""
        if self.state == "fatal":
            raise ComponentError(self.name, self._now, "fatal", "an FMU instance that returned fatal cannot be reused")
        self._free_saved_state()
        if self.state == "initialized":  # not in initialization mode: there only Reset and FreeInstance
            self._teardown_call("Terminate")
        if self.state in ("initialized", "initializing", "error", "terminated"):
            self._teardown_call("Reset")
            self.state = "instantiated"
        self.log_lines.clear()

    def _teardown_call(self, what: str) -> None:
        self._calls.value = self._marks[TEARDOWN]
        status = self.function(f"{self._prefix}{what}")(self.instance)
        if status > 1:  # kept as a problem of the run, which keeps its results
            self.problems.append(f"{self.name}: {self._prefix}{what} returned {self.STATUS.get(status, status)}"
                                 + (f" ({self.log_lines[-1]})" if self.log_lines else ""))
            self.state = "fatal" if status >= 4 else "error"
        else:
            self.state = "terminated" if what == "Terminate" else self.state

    keep_open = False  # True for slaves a sweep worker reuses across runs (see SlaveCache)

    def close(self):
        if self.keep_open and self.state not in ("error", "fatal"):  # reused next run: terminate, reset, not freed
            self.reset()
            return
        self.free()

    def free(self):
        if self.state in ("freed", "new"):
            return
        try:
            self._free_saved_state()
            if self.state == "initialized":
                self._teardown_call("Terminate")
            if self.state != "fatal":  # after fatal no function may be called, not even FreeInstance
                # fmpy's freeInstance also unloads the library: this object must not be used again
                self._calls.value = self._marks[TEARDOWN]
                self._fmu.freeInstance()
        finally:
            self.state = "freed"
            self._remove_extracted()

    def _remove_extracted(self) -> None:
        if not self._extracted:
            shutil.rmtree(self._unzipdir, ignore_errors=True)


class FMI3Slave(FMUSlave):
    """One instance of an FMI 3.0 Co-Simulation FMU: every scalar type and arrays (their elements
    `name[i]` are variables of their own; a set writes the whole array), without event mode."""

    fmi_version = "3.0"
    TYPES = FMI3_TYPES
    STATUS = {k: v.replace("fmi2", "fmi3") for k, v in FMI_STATUS.items()}
    _prefix = "fmi3"
    _state_word = "FMUState"

    def _instantiate(self, md) -> None:
        from fmpy.fmi3 import FMU3Slave

        self._fmu = FMU3Slave(guid=md.instantiationToken, unzipDirectory=self._unzipdir,
                              modelIdentifier=md.coSimulation.modelIdentifier, instanceName=self.name)
        self._fmu.instantiate(logMessage=lambda env, status, category, message: self._log(status, message))
        self.instance = self._fmu.component
        self._do_step_function = self.function("fmi3DoStep")
        self._event_needed, self._terminate = ctypes.c_bool(False), ctypes.c_bool(False)
        self._early_return, self._last_time = ctypes.c_bool(False), ctypes.c_double(0.0)
        self._step_flags = (ctypes.byref(self._event_needed), ctypes.byref(self._terminate),
                            ctypes.byref(self._early_return), ctypes.byref(self._last_time))

    def array_size(self, spec: VariableSpec) -> int:
        if spec.array is None:
            return 1
        return sum(1 for v in self.variables.values() if v.value_reference == spec.value_reference)

    def same_family(self, spec: VariableSpec, vtype: str) -> bool:
        return True  # FMI 3.0: a value reference names one variable whatever its type

    def _setup_experiment(self, start_time, stop_time):
        pass  # FMI 3.0 passes the experiment to fmi3EnterInitializationMode

    def _enter_initialization(self, start_time, stop_time):
        defined, tolerance = self._tolerance()
        self._check(self.function("fmi3EnterInitializationMode")(self.instance, defined, tolerance, start_time, 1,
                                                                 stop_time), "fmi3EnterInitializationMode", start_time)

    def do_step(self, time, step):
        self._calls.value = self._mark_step
        self._push_inputs_fast(time)
        status = self._do_step_function(self.instance, time, step, True, *self._step_flags)
        if CALLBACK_EXCEPTIONS:
            raise CALLBACK_EXCEPTIONS.pop()
        if status > 1:
            self._failed(status, f"fmi3DoStep({time:.9g}, {step:g})", time)
        if self._terminate.value:  # the FMU ends the simulation: a clean end at its last successful time
            self._now = self._last_time.value
            self.state = "terminated"  # FMI 3.0.2: no fmi3Terminate is required after terminateSimulation
            raise EndRequested(self.name, self._last_time.value, "fmi3DoStep returned terminateSimulation")
        self._now = time + step


def make_slave(name: str, model: ModelDescription, index: int = 0) -> FMUSlave:
    """The slave of an FMU's model description: FMI 2.0 or FMI 3.0; `index`: its place in the
    system structure (marked in its calls)."""
    return (FMI3Slave if model.fmi_version == "3.0" else FMUSlave)(name, model, index)


class SlaveCache:
    """FMU instances kept across runs (a sweep worker): each (FMU file, component name) is extracted
    and instantiated once, then fmi2Reset between runs; an instance that failed (error, fatal) is
    freed and a new one made, never reused. Free them with :meth:`close`."""

    def __init__(self):
        self._slaves: dict[tuple[str, str], FMUSlave] = {}

    def get(self, name: str, model: ModelDescription, index: int = 0) -> FMUSlave:
        key = (str(Path(model.path).resolve()), name)
        slave = self._slaves.get(key)
        if slave is not None and slave.state in ("error", "fatal", "freed"):  # a failed instance is never reused
            slave.free()
            slave = None
        if slave is None:
            slave = make_slave(name, model, index)
            slave.keep_open = True
            self._slaves[key] = slave
        else:
            slave.mark(index)
            slave.reset()
        return slave

    def __len__(self):
        return len(self._slaves)

    def close(self):
        for slave in self._slaves.values():
            slave.free()
        self._slaves.clear()
