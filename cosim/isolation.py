"""A run in a child process: an FMU is native code, and one that crashes (a segmentation fault, an
abort) takes its process with it. `cosim run` and every run of a sweep simulate in a forked child
that streams its rows to a spool (:mod:`cosim.recording`); the parent finishes the run — frame,
analysis, files — from the spool however the child ended: normally, interrupted by a signal, or
killed by its FMU. For the last case every component call is marked in :data:`CALLS`, two integers
in memory shared with the parent (a new piece of memory for each child), so that the message can
name the component, the call and the step.

Signals: in the child SIGTERM (and SIGINT, unless the parent ignored it, as a pool's workers do)
raise :class:`Interrupted` at the next Python instruction (a call inside an FMU finishes first); the
run ends with its rows so far, status `interrupted`. In the parent a :class:`SignalGuard` forwards
SIGINT and SIGTERM to the child while it runs and holds them back while the parent writes the
run's files; one that did not end the child's run is raised again afterwards. The child is killed
with its parent (PR_SET_PDEATHSIG)."""

from __future__ import annotations

import ctypes
import mmap
import os
import signal
import sys
import threading

SIGNALS = (signal.SIGINT, signal.SIGTERM)
FAULTS = {signal.SIGSEGV, signal.SIGBUS, signal.SIGILL, signal.SIGFPE, signal.SIGABRT}  # what native code dies of

# ---- the call marker ------------------------------------------------------------------------------


class CallMarker:
    """`call` = (component index + 1) * 16 + phase of the component call under way (0: none), `step`
    = the macro step; in anonymous shared memory, so that a forked child's marks are its parent's to
    read. A child gets memory of its own (:meth:`attach`): runs in threads of one process do not
    mark each other's."""

    def __init__(self, memory: mmap.mmap | None = None):
        self.attach(memory if memory is not None else mmap.mmap(-1, 16))

    def attach(self, memory: mmap.mmap) -> None:
        self.memory = memory
        self.call = ctypes.c_int64.from_buffer(memory, 0)
        self.step = ctypes.c_int64.from_buffer(memory, 8)


CALLS = CallMarker()

# phases of a component's calls, as the marker holds them
INSTANTIATE, INITIALIZE, SET, STEP, GET, EVALUATE, STATE, TEARDOWN = range(1, 9)
PHASES = {INSTANTIATE: "instantiating it", INITIALIZE: "its initialization", SET: "setting a variable",
          STEP: "a step (setting its inputs, DoStep)", GET: "getting its outputs",
          EVALUATE: "a feed-through evaluation (set inputs, get outputs)", STATE: "saving or restoring its state",
          TEARDOWN: "terminating or freeing it"}


def call_code(index: int, phase: int) -> int:
    return (index + 1) * 16 + phase


def decode_call(code: int) -> tuple[int, int] | None:
    """(component index, phase) of a marker's call, None when no component call was under way."""
    return None if code <= 0 else (code // 16 - 1, code % 16)


# ---- signals ------------------------------------------------------------------------------------


class Interrupted(BaseException):
    """A run ended by SIGINT or SIGTERM: the rows so far are kept (a BaseException, like
    KeyboardInterrupt, so that no `except Exception` swallows it)."""

    def __init__(self, signum: int):
        self.signum = signum
        super().__init__(f"interrupted by {signal.Signals(signum).name}")

    def __reduce__(self):
        return (Interrupted, (self.signum,))


def exit_code(signum: int) -> int:
    """The shell's exit code of a process ended by a signal: 130 for SIGINT, 143 for SIGTERM."""
    return 128 + signum


RECEIVED: list[int] = []  # the signals a SignalGuard of this process received (a command's exit code)


class SignalGuard:
    """SIGINT and SIGTERM while a run is on (main thread only; elsewhere it does nothing): forwarded
    to the run's child while there is one, held back otherwise. On leaving, the signals held back
    are raised again (the handlers before take them), unless :meth:`consumed` says the run ended
    because of them. A signal the parent ignores is left ignored (a pool's workers leave Ctrl-C to
    their parent): neither forwarded nor held."""

    def __init__(self):
        self.child = 0  # the pid to forward to
        self.caught: list[int] = []
        self.previous: dict = {}
        self.active = threading.current_thread() is threading.main_thread()

    def __enter__(self):
        if self.active:
            for sig in SIGNALS:
                handler = signal.getsignal(sig)
                if handler is not signal.SIG_IGN:
                    self.previous[sig] = signal.signal(sig, self._on_signal)
        return self

    def _on_signal(self, signum, frame):
        RECEIVED.append(signum)
        self.caught.append(signum)
        if self.child:
            try:
                os.kill(self.child, signum)
            except ProcessLookupError:
                pass

    def consumed(self) -> None:
        """The run ended interrupted: the signals so far are accounted for."""
        self.caught.clear()

    def __exit__(self, *exc):
        for sig, handler in self.previous.items():
            signal.signal(sig, handler)
        caught, self.caught = self.caught, []
        for sig in dict.fromkeys(caught):  # once each, by the handler now in place
            signal.raise_signal(sig)
        return False

    def ignored(self, sig) -> bool:
        """Whether the process ignored `sig` before the guard (the child then ignores it too)."""
        return self.active and sig not in self.previous


_ARMED = [False]  # a child's run may be interrupted now (not while its components are closed)
_PENDING: list[int] = []  # a signal that came while it might not


def interruptible(armed: bool) -> None:
    """In a run's child process: from now on a signal interrupts the run (armed; one that came
    before does so at once), or waits (not armed: the components are being closed). Elsewhere: no
    effect."""
    _ARMED[0] = armed
    if armed and _PENDING:
        raise Interrupted(_PENDING.pop())


def _raise_interrupted(signum, frame):
    for sig in SIGNALS:  # once: the run's end is not interrupted again
        signal.signal(sig, signal.SIG_IGN)
    if not _ARMED[0]:
        _PENDING.append(signum)
        return
    raise Interrupted(signum)


def _die_with_parent(parent: int) -> None:
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        except OSError:
            pass
    if os.getppid() != parent:  # it died before prctl: nobody would finish this run
        os._exit(1)


# ---- the child ----------------------------------------------------------------------------------


class ChildEnded(RuntimeError):
    """The child ended without an answer: `signum` the signal that killed it (None: an exit code),
    `call` the component call under way (only for a fault signal), `step` the macro step."""

    def __init__(self, signum: int | None, exitcode: int | None, call: tuple[int, int] | None, step: int,
                 pid: int = 0):
        self.signum, self.exitcode, self.call, self.step, self.pid = signum, exitcode, call, step, pid
        how = signal.Signals(signum).name if signum else f"exit code {exitcode}"
        super().__init__(f"the simulation process ended with {how}")


def run_in_child(work, *args, guard: SignalGuard | None = None):
    """`work(*args)` in a forked child; returns what it returns (it must pickle). Raises ChildEnded
    when the child died without returning (killed by a signal, or its FMU ended the process), and
    re-raises what `work` raised when that pickles (else a RuntimeError naming it). `guard`: the
    parent's SignalGuard, which forwards SIGINT and SIGTERM to the child. A plain fork, not
    multiprocessing's: the worker processes of a pool or of Dask are daemons, which
    multiprocessing forbids to have children."""
    import pickle

    from .scratch import remove_dirs_of

    marker = mmap.mmap(-1, 16)  # this child's marks
    ignored = {sig for sig in SIGNALS if guard is not None and guard.ignored(sig)}
    sys.stdout.flush()
    sys.stderr.flush()
    readable, writable = os.pipe()
    parent = os.getpid()
    # SIGINT and SIGTERM wait while the child is made: the parent's until it knows the child to
    # forward them to, the child's until it has its own handlers
    masked = signal.pthread_sigmask(signal.SIG_BLOCK, set(SIGNALS))
    try:
        pid = os.fork()
        if pid == 0:  # the child: never returns
            os.close(readable)
            code = 0
            try:
                _child_main(writable, work, args, masked, marker, ignored, parent)
            except BaseException:  # noqa: BLE001 - nothing of the parent's may run here
                code = 70
            finally:
                os._exit(code)
        if guard is not None:
            guard.child = pid
        signal.pthread_sigmask(signal.SIG_SETMASK, masked)
        os.close(writable)
        with os.fdopen(readable, "rb") as pipe:
            data = pipe.read()  # until the child's end closes: its answer, or nothing
        _, status = os.waitpid(pid, 0)
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, masked)
        if guard is not None:
            guard.child = 0
    remove_dirs_of(pid)  # what it extracted and did not remove (it crashed, or was interrupted early)
    if data:
        kind, payload = pickle.loads(data)
        if kind == "returned":
            return payload
        raise payload
    signum = os.WTERMSIG(status) if os.WIFSIGNALED(status) else None
    mark = CallMarker(marker)
    # a component is blamed only for what native code dies of, not for a kill from outside
    call = decode_call(mark.call.value) if signum in FAULTS else None
    raise ChildEnded(signum, os.WEXITSTATUS(status) if os.WIFEXITED(status) else None, call, mark.step.value, pid)


def _child_main(writable: int, work, args, masked, marker, ignored: set, parent: int):
    import faulthandler
    import pickle

    faulthandler.disable()  # a crash is the parent's to report, with the component named
    _die_with_parent(parent)
    CALLS.attach(marker)
    _ARMED[0] = False
    _PENDING.clear()
    for sig in SIGNALS:  # what the parent ignored (a pool's workers: Ctrl-C) the child ignores
        signal.signal(sig, signal.SIG_IGN if sig in ignored else _raise_interrupted)
    signal.pthread_sigmask(signal.SIG_SETMASK, masked)  # a signal that came meanwhile is pending now
    try:
        outcome = ("returned", work(*args))
    except BaseException as exc:  # noqa: BLE001 - handed to the parent
        outcome = ("raised", exc)
    for sig in SIGNALS:  # the answer is not interrupted
        signal.signal(sig, signal.SIG_IGN)
    try:
        data = pickle.dumps(outcome)
    except Exception as exc:  # it does not pickle: its text
        data = pickle.dumps(("raised", RuntimeError(f"{type(outcome[1]).__name__}: {outcome[1]} (in the "
                                                    f"simulation process; not picklable: {exc})")))
    with os.fdopen(writable, "wb") as pipe:
        pipe.write(data)
    sys.stdout.flush()
    sys.stderr.flush()
