"""The compiled step kernel: the FMU part of the master's macro steps in one C call.

:mod:`cosim.master` is the algorithm and its readable reference; this module compiles an execution's
macro step into a program of operations (``native/step_kernel.c``: gathers, FMI set/doStep/get calls
through the FMUs' own function pointers, puts, the extrapolation, the recorded row) that the C
library runs for a stretch of macro steps in one call. Python keeps what it owns: events and
conditions (the master runs those steps itself), Python blocks (the kernel returns for each call of
one and resumes), failures (the kernel returns the op that failed; the slave's own code words the
error), flushing a full record chunk. A program reproduces :meth:`Execution._macro_step` operation
for operation, so frames are bit-identical (tests/test_step_kernel.py compares them).

The library is built on first use with CMake, like the FMUs, into ``build/native/<hash>/``; where it
cannot be built (no compiler) the master steps in Python. The calls of FMUs with String or Binary
variables in their transfers are Python's too (the string table is), and so is the solution of an
algebraic loop (:mod:`cosim.loops`).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np

from .blocks import PythonBlock
from .isolation import EVALUATE, GET, STEP, call_code
from .slaves import CALLBACK_EXCEPTIONS
from .loops import (BRENT_MAX_ITERATIONS, LOOP_ATOL, LOOP_MAX_ITERATIONS, LOOP_PERTURBATION, LOOP_RTOL,
                    LoopPlan)

SOURCE = Path(__file__).resolve().with_name("native")
BUILD_ROOT = Path(__file__).resolve().parent.parent / "build" / "native"

# op codes, conditions, gather sources, element types and return codes of step_kernel.c
(GUARD, HISTORY, EXTRAPOLATE, GATHER, PUT, MARK, SET, GET_OP, STEP2, STEP3, ROW, FINITE, PYTHON, LOOP,
 FINITE_BUFFER) = range(1, 16)
WHEN_EVERY, WHEN_MID_READ, WHEN_END_OF_STEP, WHEN_RECORD = range(1, 5)
SOURCE_POINTER, SOURCE_OUTPUTS, SOURCE_STALE = range(3)
FMI3_CALL = 0x100
ELEMENT = {ctypes.c_double: 1, ctypes.c_float: 2, ctypes.c_int8: 3, ctypes.c_uint8: 4, ctypes.c_int16: 5,
           ctypes.c_uint16: 6, ctypes.c_int32: 7, ctypes.c_uint32: 8, ctypes.c_int64: 9, ctypes.c_uint64: 10,
           ctypes.c_bool: 11}
DONE, RETURN_PYTHON, CHUNK_FULL, FAILED, NON_FINITE, TERMINATED = range(6)

_p = ctypes.c_void_p


class Op(ctypes.Structure):
    _fields_ = [("code", ctypes.c_int32), ("flavor", ctypes.c_int32), ("m", ctypes.c_int32), ("skip", ctypes.c_int32),
                ("n", ctypes.c_int64), ("mark", ctypes.c_int64), ("function", _p), ("instance", _p), ("vrs", _p),
                ("n_vr", ctypes.c_int64), ("n_values", ctypes.c_int64), ("values", _p), ("a", _p), ("b", _p),
                ("index", _p), ("flags", _p), ("last_time", _p), ("weights", (ctypes.c_double * 3) * 3)]


class State(ctypes.Structure):
    _fields_ = [(name, ctypes.c_int64) for name in ("k", "k_end", "op", "order", "last_m", "extrapolation",
                                                   "decimation", "gauss_seidel")] + [
        ("t0", ctypes.c_double), ("H", ctypes.c_double), ("outputs", _p), ("extrapolated", _p), ("history", _p),
        ("n_signals", ctypes.c_int64), ("n_continuous", ctypes.c_int64), ("stage_row", _p),
        ("row_length", ctypes.c_int64), ("block", _p), ("capacity", ctypes.c_int64), ("fill", ctypes.c_int64),
        ("written", ctypes.c_int64), ("call_marker", _p), ("step_marker", _p), ("n_ops", ctypes.c_int64),
        ("ops", ctypes.POINTER(Op)), ("failed_op", ctypes.c_int64), ("status", ctypes.c_int64),
        ("loop_rtol", ctypes.c_double), ("loop_atol", ctypes.c_double), ("loop_perturbation", ctypes.c_double),
        ("loop_max_iterations", ctypes.c_int64), ("brent_max_iterations", ctypes.c_int64), ("brentq", _p)]


# -- the library --

_library: list = []  # [CDLL or None, why not]: built and loaded once per process


def library():
    """The loaded kernel library, built first when its sources changed; None (and why, in
    :func:`unavailable_reason`) when it cannot be built here."""
    if not _library:
        try:
            _library[:] = [_load(), ""]
        except (OSError, subprocess.CalledProcessError, FileNotFoundError) as exc:
            _library[:] = [None, str(exc)]
    return _library[0]


def unavailable_reason() -> str:
    library()
    return _library[1]


def _load():
    import fcntl

    sources = sorted(SOURCE.iterdir())
    digest = hashlib.sha256(b"".join(p.name.encode() + p.read_bytes() for p in sources if p.is_file()))
    folder = BUILD_ROOT / digest.hexdigest()[:16]
    target = folder / "libcosim_step_kernel.so"
    if not target.exists():
        folder.mkdir(parents=True, exist_ok=True)
        with open(folder / ".build.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)  # sweep workers and test processes build it once
            if not target.exists():
                _build(folder, target)
    lib = ctypes.CDLL(str(target))
    lib.cosim_run_steps.argtypes = [ctypes.POINTER(State)]
    lib.cosim_run_steps.restype = ctypes.c_int
    return lib


def _build(folder: Path, target: Path) -> None:
    work = folder / "cmake"
    shutil.rmtree(work, ignore_errors=True)
    log = folder / "build.log"
    with open(log, "w") as out:
        for command in (["cmake", "-S", str(SOURCE), "-B", str(work), "-DCMAKE_BUILD_TYPE=Release"],
                        ["cmake", "--build", str(work)]):
            try:
                subprocess.run(command, stdout=out, stderr=subprocess.STDOUT, check=True)
            except subprocess.CalledProcessError as exc:
                raise OSError(f"building the step kernel failed ({' '.join(command)}); see {log}") from exc
    built = next(work.rglob("libcosim_step_kernel.so"), None)
    if built is None:
        raise OSError(f"building the step kernel made no libcosim_step_kernel.so; see {log}")
    tmp = target.with_suffix(".tmp")
    shutil.copy2(built, tmp)
    os.replace(tmp, target)  # atomic: another process never loads a half-written library
    shutil.rmtree(work, ignore_errors=True)


def scipy_brentq() -> int | None:
    """The address of the compiled brentq that scipy.optimize.brentq runs (scipy's Cython API to it,
    scipy.optimize.cython_optimize), so that a loop solved here gives the bits LoopSolver gives; None
    where this scipy has no such API (loops are then solved in Python)."""
    try:
        from scipy.optimize.cython_optimize import _zeros

        capsule = _zeros.__pyx_capi__["brentq"]
        api = ctypes.pythonapi
        api.PyCapsule_GetName.restype, api.PyCapsule_GetName.argtypes = ctypes.c_char_p, [ctypes.py_object]
        api.PyCapsule_GetPointer.restype, api.PyCapsule_GetPointer.argtypes = _p, [ctypes.py_object, ctypes.c_char_p]
        name = api.PyCapsule_GetName(capsule)
        if not name.startswith(b"double (") or name.count(b",") != 7:  # (f, xa, xb, args, xtol, rtol, iter, out)
            return None
        return api.PyCapsule_GetPointer(capsule, name)
    except (ImportError, AttributeError, KeyError, ValueError):
        return None


def _brentq() -> int | None:
    if not _brentq_address:
        _brentq_address.append(scipy_brentq())
    return _brentq_address[0]


_brentq_address: list = []


def _address(array: np.ndarray) -> int:
    return array.ctypes.data


# -- compiling an execution's macro step --


class KernelUnavailable(RuntimeError):
    """[simulation] kernel = "compiled", and the kernel cannot be built or cannot step this system."""


def compiled_kernel(execution) -> tuple[StepKernel | None, str]:
    """The kernel program of an execution, and which loop steps it: ("compiled" or "python", with why)."""
    mode = execution.settings.kernel
    if mode == "python":
        return None, "python"
    lib = library()
    if lib is None:
        reason = f"the step kernel cannot be built here: {unavailable_reason()}"
        if mode == "compiled":
            raise KernelUnavailable(f"[simulation] kernel = \"compiled\": {reason}")
        return None, f"python ({reason})"
    return StepKernel(execution, lib), "compiled"


class StepKernel:
    """An execution's macro step as a kernel program, and the loop that runs it with Python."""

    def __init__(self, execution, lib):
        self.execution, self.lib = execution, lib
        self._ops: list[Op] = []
        self._python: dict[int, object] = {}  # op index -> the Python call the kernel returns for
        self._python_calls: dict[int, list] = {}  # PYTHON op index -> the calls it makes, in order
        self._joinable: int | None = None  # the PYTHON op the next Python call may join
        self._errors: dict[int, tuple] = {}  # op index -> (slave, what) for a failed call
        self._keep: list = []  # index arrays the ops point into
        self._step_op: dict[str, int] = {}  # a slave's doStep op
        ex = execution
        self._slaves = [c for c in ex.components if _kernel_slave(c)]
        self.state = st = State()  # before the program: its Python calls read the step from it
        st.loop_rtol, st.loop_atol, st.loop_perturbation = LOOP_RTOL, LOOP_ATOL, LOOP_PERTURBATION
        st.loop_max_iterations, st.brent_max_iterations, st.brentq = LOOP_MAX_ITERATIONS, BRENT_MAX_ITERATIONS, _brentq()
        self._compile()
        for index, calls in self._python_calls.items():
            self._python[index] = calls[0] if len(calls) == 1 else _in_order(tuple(calls))
        self.ops = (Op * len(self._ops))(*self._ops)
        s = ex.settings
        chunk = ex.chunk
        st.extrapolation, st.decimation, st.gauss_seidel = s.extrapolation, s.decimation, int(ex._gauss_seidel)
        st.t0, st.H = s.start, s.step
        st.outputs, st.extrapolated = _address(ex.outputs), _address(ex.extrapolated)
        st.history = _address(ex._history_rows[0])  # the three rows of one (3, n) array
        st.n_signals, st.n_continuous = len(ex.outputs), len(ex.outputs) - len(ex._extrapolated_discrete)
        st.stage_row, st.row_length = _address(ex._stage_row), len(ex._stage_row)
        st.block, st.capacity = _address(chunk._block), len(chunk._rows)
        st.n_ops, st.ops = len(self._ops), self.ops
        self._run_steps = lib.cosim_run_steps
        self._state_ref = ctypes.byref(st)

    # the program, in the order of Execution._macro_step
    def _compile(self) -> None:
        ex = self.execution
        s = ex.settings
        # 2. the record row, every decimation-th step
        guard = self._guard(WHEN_RECORD, 1)
        for record in ex._recorders:
            self._record(record.__self__)
        for record, multiple in ex._multirate_recorders:
            inner = self._guard(WHEN_EVERY, multiple)
            self._record(record.__self__)
            self._close(inner)
        self._op(ROW)
        self._python[len(self._ops) - 1] = self._add_row  # a row the chunk has already (rare): Python's add
        self._close(guard)
        # 3. history
        if s.extrapolation:
            self._op(HISTORY)
        # 4. the components' steps
        gauss_seidel = ex._gauss_seidel
        for (comp, m, n_fresh, fresh_sources, stale_sources, fresh_inputs, stale_inputs, sources, inputs,
             _, _, output_signals, output_buffer) in ex._step_rows:
            if m > 1 and gauss_seidel:
                inner = self._guard(WHEN_MID_READ, m)
                self._read(comp, output_signals, output_buffer)
                self._close(inner)
            inner = self._guard(WHEN_EVERY, m) if m > 1 else None
            if s.extrapolation:
                op = self._op(EXTRAPOLATE, m=m)
                for order in (1, 2):
                    op.weights[order][:] = ex._weights.get((order, m), (0.0, 0.0, 0.0))
            if n_fresh:
                self._gather(SOURCE_OUTPUTS, fresh_sources, fresh_inputs)
                self._gather(SOURCE_STALE, stale_sources, stale_inputs)
            elif len(sources):
                self._gather(SOURCE_STALE, sources, inputs)
            self._step(comp, m)
            if gauss_seidel and m == 1:
                self._read(comp, output_signals, output_buffer)
            if inner is not None:
                self._close(inner)
        if not gauss_seidel:
            for m, read_outputs, output_signals, output_buffer in ex._jacobi_readers:
                inner = self._guard(WHEN_END_OF_STEP, m) if m > 1 else None
                self._read(read_outputs.__self__, output_signals, output_buffer)
                if inner is not None:
                    self._close(inner)
        # 5. direct feed-through at t_k+1, then every signal finite; with algebraic loops, as
        # Execution._evaluate_feedthrough_with_loops: finite before, a loop solved by Python's LoopSolver,
        # each other member's outputs finite before the next one is handed them
        if ex._loops:
            self._op(FINITE)
        for plan in ex._schedule if ex._loops else ex._feedthrough_plan:
            if isinstance(plan, LoopPlan):
                self._loop(plan)
                continue
            comp, sources, inputs, _, output_signals, output_buffer = plan
            if len(sources):
                self._gather(SOURCE_OUTPUTS, sources, inputs)
            if _kernel_slave(comp):
                self._mark(comp, EVALUATE)
                self._set_inputs(comp, "t_next")
                self._mark(comp, GET)
                self._gets(comp, comp.output_transfers, "Get* of the outputs", "t_next")
            else:
                self._call(comp.evaluate, at_next=True)
            self._put(output_signals, output_buffer)
            if ex._loops:
                self._op(FINITE)
        self._op(FINITE)

    def _loop(self, plan: LoopPlan) -> None:
        """A loop of one torn signal whose members are all the kernel's: solved in C (scipy's brentq
        for the bracket), and by Python's LoopSolver from the same start whenever the C solution
        stops short (a failed call, a non-finite value, no convergence), which then says why; any
        other loop: by Python."""
        self._joinable = None
        if len(plan.tear) != 1 or self.state.brentq is None or not all(_kernel_slave(m[0]) for m in plan.members):
            self._op(PYTHON)
            self._python[len(self._ops) - 1] = lambda: self._solve_loop(plan)
            return
        # LOOP, one pass through the members, Python's solution where C stops short (resumed after it)
        loop = len(self._ops)
        self._op(LOOP, n=1, index=self._index(plan.tear))
        for comp, sources, inputs, _, output_signals, output_buffer in plan.members:
            if len(sources):
                self._gather(SOURCE_OUTPUTS, sources, inputs)
            self._mark(comp, EVALUATE)
            self._set_inputs(comp, "t_next")
            self._mark(comp, GET)
            self._gets(comp, comp.output_transfers, "Get* of the outputs", "t_next")
            self._put(output_signals, output_buffer)
            self._op(FINITE_BUFFER, n=len(output_buffer), a=_address(output_buffer))
        self._op(PYTHON)
        self._python[len(self._ops) - 1] = lambda: self._solve_loop(plan)
        self._close(loop)

    def _op(self, code: int, **fields) -> Op:
        op = Op(code=code, **fields)
        self._ops.append(op)
        return op

    def _guard(self, when: int, m: int) -> int:
        self._joinable = None
        self._op(GUARD, flavor=when, m=m)
        return len(self._ops) - 1

    def _close(self, guard: int) -> None:
        self._joinable = None
        self._ops[guard].skip = len(self._ops) - guard - 1

    def _index(self, array) -> int:
        array = np.ascontiguousarray(array, dtype=np.intp)
        self._keep.append(array)
        return _address(array)

    def _gather(self, source: int, indices, into: np.ndarray) -> None:
        self._keep.append(into)
        self._op(GATHER, flavor=source, n=len(indices), index=self._index(indices), b=_address(into))

    def _put(self, signals, buffer: np.ndarray) -> None:
        if len(signals):
            self._op(PUT, n=len(signals), index=self._index(signals), a=_address(buffer))

    def _mark(self, comp, phase: int) -> None:
        self._op(MARK, mark=call_code(comp.position, phase))

    def _python_call(self, call) -> None:
        """A Python call the kernel returns for; one right after another (nothing in between, no guard
        opened or closed) joins it: one return to Python runs both."""
        if self._joinable is not None and self._joinable == len(self._ops) - 1:
            self._python_calls[self._joinable].append(call)
            return
        self._op(PYTHON)
        self._joinable = len(self._ops) - 1
        self._python_calls[self._joinable] = [call]

    def _call(self, method, at_next: bool = False) -> None:
        """method(), or method(t_k+1) (a feed-through evaluation), in Python; a Python block's no-op
        (PythonBlock's do_step and read_outputs: a sampled block changes at its evaluations) is left out."""
        if getattr(method, "__func__", None) in NO_OPS:
            return
        state = self.state
        self._python_call((lambda: method(state.t0 + (state.k + 1) * state.H)) if at_next else method)

    def _record(self, comp) -> None:
        if _kernel_slave(comp):
            self._mark(comp, GET)
            self._gets(comp, comp.record_transfers, "Get* of the recorded variables", "t")
        else:
            self._call(comp.record)

    def _read(self, comp, output_signals, output_buffer) -> None:
        if _kernel_slave(comp):
            self._mark(comp, GET)
            self._gets(comp, comp.output_transfers, "Get* of the outputs", "t_next")
        else:
            self._call(comp.read_outputs)
        self._put(output_signals, output_buffer)

    def _step(self, comp, m: int) -> None:
        if not _kernel_slave(comp):  # a Python block: do_step(t_k, m H), as the master calls it
            if getattr(comp.do_step, "__func__", None) not in NO_OPS:
                state, H = self.state, self.execution.settings.step
                self._python_call(lambda: comp.do_step(state.t0 + state.k * state.H, m * H))
            return
        self._mark(comp, STEP)
        self._set_inputs(comp, "t")
        function = ctypes.cast(comp._do_step_function, _p).value
        if comp.fmi_version == "3.0":
            flags = (ctypes.c_bool * 3)()  # eventHandlingNeeded, terminateSimulation, earlyReturn: consecutive
            self._keep.append(flags)
            self._op(STEP3, m=m, function=function, instance=comp.instance, flags=ctypes.addressof(flags),
                     last_time=ctypes.addressof(comp._last_time))
        else:
            self._op(STEP2, m=m, function=function, instance=comp.instance)
        self._errors[len(self._ops) - 1] = (comp, "step", m)
        self._step_op[comp.name] = len(self._ops) - 1

    def _set_inputs(self, comp, when: str) -> None:
        for transfer, positions, view in comp._input_sets:
            if positions is not None:  # inputs of mixed types: this type's gathered from input_values first
                self._gather(SOURCE_POINTER, positions, view)
                self._ops[-1].a = _address(comp.input_values)
            self._transfer(SET, comp, transfer, f"{comp._prefix}Set* of the inputs", when)

    def _gets(self, comp, transfers, what: str, when: str) -> None:
        for transfer in transfers:
            self._transfer(GET_OP, comp, transfer, f"{comp._prefix}{what}", when)

    def _transfer(self, code: int, comp, transfer, what: str, when: str) -> None:
        element = 0 if transfer.in_place else ELEMENT[transfer.values._type_]
        index = 0
        if not transfer.in_place and not (code == GET_OP and transfer.whole):
            index = self._index(transfer.positions)
        self._keep.append(transfer)
        self._op(code, flavor=element | (FMI3_CALL if transfer.fmi3 else 0), n=len(transfer.view),
                 function=ctypes.cast(transfer.function, _p).value, instance=comp.instance,
                 vrs=ctypes.addressof(transfer.vrs), n_vr=transfer.n_vr, n_values=transfer.n_values,
                 values=ctypes.addressof(transfer.values), a=_address(transfer.view), index=index)
        self._errors[len(self._ops) - 1] = (comp, what, when)  # when: the time its message names

    def _with_chunk(self, function, *args) -> None:
        """function(*args), which may add rows to the record chunk or flush it, raising or not: the
        kernel's counts of the chunk's rows go to the chunk before and come back after."""
        self._sync_out()
        try:
            function(*args)
        finally:
            self._sync_in()

    def _solve_loop(self, plan) -> None:
        st = self.state  # a non-finite value inside the loop records its row before it raises
        self._with_chunk(self.execution._loop_solver.solve, plan, st.t0 + (st.k + 1) * st.H)

    def _add_row(self) -> None:
        self._with_chunk(self.execution.chunk.add, self.state.k // self.execution.settings.decimation)

    # -- running --

    def _sync_in(self) -> None:
        st, chunk = self.state, self.execution.chunk
        st.fill, st.written = chunk.fill, chunk.written

    def _sync_out(self) -> None:
        st, chunk = self.state, self.execution.chunk
        chunk.fill, chunk.written = st.fill, st.written

    def run(self, k_begin: int, k_end: int, markers) -> None:
        """Macro steps k_begin .. k_end - 1, as Execution._macro_step would take them."""
        st, run_steps, ref, python = self.state, self._run_steps, self._state_ref, self._python
        st.call_marker, st.step_marker = markers
        st.k, st.k_end, st.op = k_begin, k_end, 0
        self._sync_in()
        stopped = False
        try:
            while True:
                code = run_steps(ref)
                if CALLBACK_EXCEPTIONS:  # a signal's exception, raised inside an FMU's logger callback
                    raise CALLBACK_EXCEPTIONS.pop()
                if code == DONE:
                    return
                if code == RETURN_PYTHON:
                    python[st.op]()
                    st.op += 1
                elif code == CHUNK_FULL:  # a signal waits while it is handed over, then raises
                    self._with_chunk(self.execution.chunk.flush)
                else:
                    stopped = True
                    self._set_times()  # before the slave's own code words the error (and sets its time)
                    self._stopped(code)
        finally:
            self._sync_out()
            if not stopped:
                self._set_times()

    def _set_times(self) -> None:
        """The slaves' times, for messages, as the Python path leaves them: between steps each has
        finished its last step; stopped inside step k (a failure, an end), those whose step op the
        kernel passed are at its end, the others at its start."""
        st = self.state
        multiples = self.execution.settings.step_multiples
        done = st.k if st.op == 0 else st.k + 1  # the steps finished by those that took step st.k
        for comp in self._slaves:
            m = multiples.get(comp.name, 1)
            finished = done if st.op == 0 or self._step_op.get(comp.name, -1) < st.op else st.k
            comp._now = st.t0 + (((finished - 1) // m) * m + m) * st.H if finished else st.t0

    def _stopped(self, code: int) -> None:
        st, ex = self.state, self.execution
        t = st.t0 + st.k * st.H
        if code == NON_FINITE:  # records the row that shows the value, then raises
            self._with_chunk(ex._raise_non_finite, st.k + 1, st.t0 + (st.k + 1) * st.H)
        error = self._errors[st.op]
        comp = error[0]
        if code == TERMINATED:  # an FMI 3.0 end request, as FMI3Slave.do_step raises it
            from .slaves import EndRequested

            comp._now = comp._last_time.value
            comp.state = "terminated"
            raise EndRequested(comp.name, comp._last_time.value, "fmi3DoStep returned terminateSimulation")
        status = int(st.status)
        if error[1] == "step":
            m = error[2]
            if comp.fmi_version == "3.0":
                comp._failed(status, f"fmi3DoStep({t:.9g}, {m * st.H:g})", t)
            comp._step_refused(status, t, m * st.H)
        _, what, when = error
        comp._now = t if when == "t" else st.t0 + (st.k + 1) * st.H
        comp._failed(status, what, comp._now)


def _in_order(calls: tuple):
    def run_all():
        for call in calls:
            call()
    return run_all


NO_OPS = {PythonBlock.do_step, PythonBlock.read_outputs}  # what a sampled block does between evaluations


def _kernel_slave(comp) -> bool:
    """An FMU slave whose every transfer the kernel makes (no String or Binary: the string table is Python's)."""
    transfers = getattr(comp, "output_transfers", None)
    if transfers is None:
        return False
    every = [t for t, _, _ in comp._input_sets] + list(transfers) + list(comp.record_transfers)
    return not any(t.text for t in every)
