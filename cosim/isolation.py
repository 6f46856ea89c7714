"""A run in a child process: an FMU is native code, and one that crashes (a segmentation fault, an
abort) takes its process with it. `cosim run` and every run of a sweep simulate in a forked child
that streams its rows to a spool (:mod:`cosim.recording`); the parent finishes the run — frame,
analysis, files — from the spool however the child ended: normally, interrupted by a signal, or
killed by its FMU. For the last case every FMU call is marked in :data:`CALLS`, two integers in
memory the parent shares, so that the message can name the component, the call and the step.

Signals: in the child SIGTERM (and SIGINT, unless it was ignored, as in a pool's workers) raise
:class:`Interrupted` at the next Python instruction (a call inside an FMU finishes first); the run
ends with its rows so far, status `interrupted`. The parent forwards SIGINT and SIGTERM to the child
and waits for it; the child dies with its parent (PR_SET_PDEATHSIG)."""

from __future__ import annotations

import ctypes
import mmap
import os
import signal
import sys
import threading

# ---- the call marker ------------------------------------------------------------------------------


class CallMarker:
    """`call` = (component index + 1) * 16 + phase of the FMU call under way (0: none), `step` = the
    macro step; anonymous shared memory, so a forked child's marks are the parent's to read."""

    def __init__(self):
        self._memory = mmap.mmap(-1, 16)  # MAP_SHARED: inherited by fork, written by the child
        self.call = ctypes.c_int64.from_buffer(self._memory, 0)
        self.step = ctypes.c_int64.from_buffer(self._memory, 8)

    def clear(self) -> None:
        self.call.value = self.step.value = 0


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
    for sig in (signal.SIGINT, signal.SIGTERM):  # once: the run's end is not interrupted again
        signal.signal(sig, signal.SIG_IGN)
    if not _ARMED[0]:
        _PENDING.append(signum)
        return
    raise Interrupted(signum)


def exit_code(signum: int) -> int:
    """The shell's exit code of a process ended by a signal: 130 for SIGINT, 143 for SIGTERM."""
    return 128 + signum


def _die_with_parent() -> None:
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
        except OSError:
            pass


# ---- the child ----------------------------------------------------------------------------------


class ChildEnded(RuntimeError):
    """The child ended without an answer: `signum` the signal that killed it (None: an exit code)."""

    def __init__(self, signum: int | None, exitcode: int | None, call: tuple[int, int] | None, step: int,
                 pid: int = 0):
        self.signum, self.exitcode, self.call, self.step, self.pid = signum, exitcode, call, step, pid
        how = signal.Signals(signum).name if signum else f"exit code {exitcode}"
        super().__init__(f"the simulation process ended with {how}")


def run_in_child(work, *args):
    """`work(*args)` in a forked child; returns what it returns (it must pickle). Raises ChildEnded
    when the child died without returning (killed by a signal, or its FMU ended the process), and
    re-raises what `work` raised when that pickles (else a RuntimeError naming it). A plain fork,
    not multiprocessing's: the worker processes of a pool or of Dask are daemons, which
    multiprocessing forbids to have children."""
    import pickle

    CALLS.clear()
    sys.stdout.flush()
    sys.stderr.flush()
    readable, writable = os.pipe()
    child = {"pid": 0}
    forwarded = _forward_signals(lambda: child["pid"])
    # SIGINT and SIGTERM wait while the child is made: the parent's until it knows the child to
    # forward them to, the child's until it has its own handlers
    masked = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    try:
        pid = os.fork()
        if pid == 0:  # the child: never returns
            os.close(readable)
            code = 0
            try:
                _child_main(writable, work, args, masked)
            except BaseException:  # noqa: BLE001 - nothing of the parent's may run here
                code = 70
            finally:
                os._exit(code)
        child["pid"] = pid
        signal.pthread_sigmask(signal.SIG_SETMASK, masked)
        os.close(writable)
        with os.fdopen(readable, "rb") as pipe:
            data = pipe.read()  # until the child's end closes: its answer, or nothing
        _, status = os.waitpid(pid, 0)
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, masked)
        _restore_signals(forwarded)
    if data:
        kind, payload = pickle.loads(data)
        if kind == "returned":
            return payload
        raise payload
    from .scratch import remove_dirs_of

    remove_dirs_of(pid)  # the FMUs it had extracted
    signum = os.WTERMSIG(status) if os.WIFSIGNALED(status) else None
    raise ChildEnded(signum, os.WEXITSTATUS(status) if os.WIFEXITED(status) else None,
                     decode_call(CALLS.call.value), CALLS.step.value, pid)


def _child_main(writable: int, work, args, masked):
    import faulthandler
    import pickle

    faulthandler.disable()  # a crash is the parent's to report, with the component named
    _die_with_parent()
    _ARMED[0] = False
    _PENDING.clear()
    for sig in (signal.SIGINT, signal.SIGTERM):
        if signal.getsignal(sig) is not signal.SIG_IGN:  # a pool's workers leave Ctrl-C to their parent
            signal.signal(sig, _raise_interrupted)
    signal.pthread_sigmask(signal.SIG_SETMASK, masked)  # a signal that came meanwhile is pending now
    try:
        outcome = ("returned", work(*args))
    except BaseException as exc:  # noqa: BLE001 - handed to the parent
        outcome = ("raised", exc)
    for sig in (signal.SIGINT, signal.SIGTERM):  # the answer is not interrupted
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


FORWARDED: list[int] = []  # the signals this process passed on to a child (its command's exit code)


def _forward_signals(pid):
    """While a child runs, SIGINT and SIGTERM to the parent go to the child (which ends its run and
    answers); the parent itself goes on waiting. Only the main thread can set handlers."""
    if threading.current_thread() is not threading.main_thread():
        return {}

    def forward(signum, frame):
        FORWARDED.append(signum)
        target = pid()
        if target:
            try:
                os.kill(target, signum)
            except ProcessLookupError:
                pass

    return {sig: signal.signal(sig, forward) for sig in (signal.SIGINT, signal.SIGTERM)}


def _restore_signals(previous: dict) -> None:
    for sig, handler in previous.items():
        signal.signal(sig, handler)
