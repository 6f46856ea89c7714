"""`cosim.run`: the run pipeline — system structure, instances, execution (its rows streamed to a
sink: memory, or a spool on disk), frame, the scenario's analysis (metrics and figures), files —
handing back a :class:`~cosim.results.Result` that is written to disk however the run ends: failed
part-way, interrupted by a signal, or (run in a child process, `isolate=True`) crashed by an FMU;
the rows recorded before are kept."""

from __future__ import annotations

import os
import signal
import tempfile
import time as _time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .analysis import analysis_of
from .isolation import FAULTS, PHASES, ChildEnded, Interrupted, SignalGuard, interruptible, run_in_child
from .master import Execution, SimulationFailed
from . import recording
from .recording import MemoryRecord, Spool
from .results import Result, make_frame, write
from .slaves import Component, ComponentError, FMUSlave, SlaveCache, make_slave
from .scenario import Scenario, ScenarioWarning
from .structure import SystemStructure, load


class RunFailed(RuntimeError):
    """The simulation failed; `.result` holds what was computed before (already written)."""

    def __init__(self, result: Result):
        self.result = result
        super().__init__(result.error)


class RunInterrupted(KeyboardInterrupt):
    """The run was interrupted (Ctrl-C, SIGTERM); `.result` holds the rows so far (already written),
    `.signum` the signal."""

    def __init__(self, result: Result, signum: int):
        self.result, self.signum = result, signum
        super().__init__(result.error)


@dataclass
class Simulated:
    """What a simulation leaves besides its rows (those are in its sink); plain data, so that a run
    in a child process hands it to its parent."""

    status: str = "ok"  # ok, failed, interrupted
    error: str | None = None
    wall_time: float = 0.0  # [s]
    fired: list = field(default_factory=list)  # the condition events that fired (Execution.fired_log)
    end: dict | None = None  # an FMU ended the simulation: component, time_s, message
    teardown: list = field(default_factory=list)  # what went wrong closing the components
    signum: int | None = None  # the signal that interrupted it
    kernel: str = ""  # which loop took the macro steps: "compiled", or "python" (with why, when not asked for)


def _normalise_overrides(overrides: dict | None, kwargs: dict) -> dict:
    merged = dict(overrides or {})
    for key, value in kwargs.items():  # component__parameter=... for component.parameter
        merged[key.replace("__", ".")] = value
    return merged


def structure_of(scenario, overrides: dict | None = None) -> SystemStructure:
    """The system structure of a path, TOML text, dict, Scenario or structure, with overrides; the
    structure's warnings are kept in `.warnings`, not printed."""
    if isinstance(scenario, SystemStructure) and not overrides:
        return scenario
    source = scenario.scenario if isinstance(scenario, SystemStructure) else scenario
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ScenarioWarning)
        structure = load(source, overrides)
    for w in caught:
        if not issubclass(w.category, ScenarioWarning):
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return structure


def instantiate(structure: SystemStructure, cache: SlaveCache | None = None) -> dict[str, Component]:
    """One instance per component of the structure (FMUs extracted and instantiated, or taken from
    `cache` and reset). Raises ComponentError when an FMU cannot be instantiated; the instances made
    before are closed."""
    components: dict[str, Component] = {}
    try:
        for index, (name, spec) in enumerate(structure.components.items()):
            if spec.kind == "fmu":
                components[name] = (cache.get(name, spec.model, index) if cache is not None
                                    else make_slave(name, spec.model, index))
            elif spec.profile is not None:
                components[name] = spec.model.block_class(name, spec.profile)
            else:
                components[name] = spec.model.block_class(name)
            if spec.kind != "fmu":  # a slave is marked when made (its instantiation is a marked call)
                components[name].mark(index)
    except BaseException:
        for comp in components.values():
            comp.close()
        raise
    return components


def _check_folder(structure: SystemStructure, folder: Path) -> None:
    from .checks import ScenarioError

    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / ".cosim-write-check"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise ScenarioError(structure.scenario.path, "output.folder",
                            f"the results cannot be written into {folder}: {exc.strerror or exc}") from None


def simulate(structure: SystemStructure, sink, progress=None, cache: SlaveCache | None = None) -> Simulated:
    """Instantiate, run and close the components of `structure`, the recorded rows into `sink`
    (:mod:`cosim.recording`). A failure, an FMU's end request and an interruption are on the
    record it returns; nothing is raised for them."""
    outcome = Simulated()
    interruptible(True)  # (in a child process) a signal ends the run from here, its rows kept
    try:
        components = instantiate(structure, cache)
    except ComponentError as exc:  # nothing ran: no rows, the failure on the record
        interruptible(False)
        outcome.status, outcome.error = "failed", str(exc)
        return outcome
    except (KeyboardInterrupt, Interrupted) as exc:
        interruptible(False)
        return _interrupted(exc, "before the simulation started")
    try:
        execution = Execution(structure, components, sink)
    except BaseException:  # a bug binding them, or an interruption: the instances are freed all the same
        interruptible(False)
        for comp in components.values():
            comp.close()
        raise
    started = _time.perf_counter()
    outcome.kernel = execution.kernel
    try:
        try:
            execution.run(progress=progress)
        except SimulationFailed as exc:
            outcome.status, outcome.error = "failed", str(exc)
        except (Exception, SystemExit) as exc:  # a Python block's own error, or its exit: the rows so far stand
            outcome.status, outcome.error = "failed", _python_error(structure, exc)
        except (KeyboardInterrupt, Interrupted) as exc:
            s = structure.settings
            reached = s.start + max(execution.rows_written - 1, 0) * s.decimation * s.step
            interrupted = _interrupted(exc, f"at t = {reached:.6g} s (the last recorded row) of {s.stop:.6g} s")
            outcome.status, outcome.signum, outcome.error = interrupted.status, interrupted.signum, interrupted.error
        outcome.wall_time = _time.perf_counter() - started
        outcome.fired = execution.fired_log()
        if execution.ended is not None:  # an FMU ended the simulation: a clean end, said on the record
            outcome.end = {"component": execution.ended.component, "time_s": execution.ended.time,
                           "message": str(execution.ended)}
    finally:
        interruptible(False)  # the components are closed whatever comes
        outcome.teardown = execution.close()
    return outcome


def _interrupted(exc: BaseException, when: str) -> Simulated:
    signum = getattr(exc, "signum", signal.SIGINT)  # a KeyboardInterrupt: Ctrl-C
    return Simulated(status="interrupted", signum=signum, error=f"interrupted by {signal.Signals(signum).name} {when}")


def _python_error(structure: SystemStructure, exc: Exception) -> str:
    """The message of a Python exception raised inside the step loop: the component whose code
    raised it (the innermost frame of a component's method), about when, and where in the code."""
    import traceback

    from .isolation import CALLS

    name, tb = "the master", exc.__traceback__
    while tb is not None:
        owner = tb.tb_frame.f_locals.get("self")
        if isinstance(owner, Component):
            name = owner.name
        tb = tb.tb_next
    s = structure.settings
    where = "".join(traceback.format_exception(exc, limit=-2)).rstrip()
    return str(ComponentError(name, s.start + CALLS.step.value * s.step, f"a Python exception ({type(exc).__name__})",
                              f"{exc}\n{where}"))


def _simulate_in_child(structure: SystemStructure, spool_folder: Path, progress) -> Simulated:
    spool = Spool(spool_folder)
    with open(spool_folder / "log.txt", "w", encoding="utf-8") as log:
        FMUSlave.log_file = log  # the FMUs' log lines survive a crash of this process
        try:
            return simulate(structure, spool, progress)
        except Interrupted as exc:  # while binding the components: no row yet
            return _interrupted(exc, "before the simulation started")
        finally:
            spool.close()


def _crash(structure: SystemStructure, ended: ChildEnded, spool_folder: Path) -> Simulated:
    """The record of a run whose process died: the component whose call was under way, the call,
    the time and its last log lines."""
    s = structure.settings
    time = s.start + ended.step * s.step
    how = f"{signal.Signals(ended.signum).name} (signal {ended.signum})" if ended.signum else f"exit code {ended.exitcode}"
    names = list(structure.components)
    if ended.call is not None and ended.call[0] < len(names):
        index, phase = ended.call
        name = names[index]
        model = structure.components[name].model
        log = []
        try:
            lines = (spool_folder / "log.txt").read_text(encoding="utf-8", errors="replace").splitlines()
            log = [line.split(" ", 1)[1] for line in lines if line.split(" ", 1)[0] == str(index)][-FMUSlave.LOG_LINES:]
        except OSError:
            pass
        error = ComponentError(name, time, f"a crash of the process ({how})",
                               f"{getattr(model, 'path', name)} took the simulation process down during "
                               f"{PHASES.get(phase, 'a call')}; the rows recorded before are kept", log)
        return Simulated(status="failed", error=str(error))
    if ended.signum in FAULTS:
        cause = "outside any component's call (in the master itself)"
    elif ended.signum:
        cause = "sent from outside (kill, the out-of-memory killer)"
    else:
        cause = "a component's code called exit()"
    return Simulated(status="failed", error=f"the simulation process ended with {how} at about t = {time:.6g} s, "
                     f"{cause}; the rows recorded before are kept")


def _spool_folder(folder: Path | None) -> Path:
    """Where a run's rows are spooled: in its output folder (a long run's rows are on the disk they
    are written to, not in a RAM-backed /tmp), else a scratch folder; the spools of dead processes
    there are removed first."""
    from .scratch import new_dir, remove_stale

    if folder is None:
        return new_dir("run")
    remove_stale(folder)
    return Path(tempfile.mkdtemp(prefix=f"cosim-spool-{os.getpid()}-", dir=folder))


def finish(structure: SystemStructure, sink, outcome: Simulated, folder: Path, fmt: str, write_files: bool,
           plot: bool) -> Result:
    """The Result of a simulation from its sink's rows: the frame (unless larger than recording.FRAME_BYTES:
    then only streamed into the result file), the analysis, the files."""
    columns = sink.columns or list(structure.recorded)
    rows = sink.rows()
    if rows.shape[1] != len(columns) + 1:  # no component was bound: no rows
        rows = np.zeros((0, len(columns) + 1))
    units = structure.units
    kinds = {ref: "unsigned" if structure.variable(ref).type.startswith("UInt") else structure.variable(ref).kind
             for ref in structure.recorded}
    texts = sink.texts
    warnings_ = list(structure.warnings) + outcome.teardown

    def frame_of(block):
        return make_frame(block[:, 0], np.array(block[:, 1:]), columns, units, kinds, texts)

    loaded = rows.nbytes <= recording.FRAME_BYTES
    frame = frame_of(rows) if loaded else frame_of(rows[:0])
    if not loaded:
        warnings_.append(f"the record ({rows.nbytes / 2**30:.1f} GiB, {len(rows)} rows) is larger than "
                         f"{recording.FRAME_BYTES / 2**30:g} GiB: written to the result file, not loaded nor analysed; "
                         "record fewer variables or set [record] sample_period")
    metrics = analysis_of(structure).metrics(frame, outcome.fired) if loaded else {}
    result = Result(frame=frame, metrics=metrics, structure=structure, status=outcome.status, error=outcome.error,
                    wall_time=outcome.wall_time, warnings=warnings_, folder=folder, fired_events=outcome.fired,
                    end=outcome.end, kernel=outcome.kernel)
    if write_files:
        chunk = max(1, recording.ROW_GROUP_BYTES // (8 * rows.shape[1]))
        chunks = None if loaded else (frame_of(rows[i:i + chunk]) for i in range(0, len(rows), chunk))
        result.files = write(result, folder, fmt, chunks=chunks, rows=len(rows))
        if plot and len(frame):
            from .plots import save

            result.files += save(result.figures(), folder)
    return result


def run(scenario: str | Path | dict | Scenario | SystemStructure, overrides: dict | None = None, *,
        output: str | Path | None = None, write_files: bool = True, plot: bool = False, fmt: str | None = None,
        progress=None, cache: SlaveCache | None = None, isolate: bool = False, **kwargs) -> Result:
    """Run a scenario (path, TOML text, dict, Scenario or SystemStructure) and return its Result.

    overrides: {'component.parameter': value, 'simulation.stop': 2.0}; keyword arguments with '__'
    for '.' do the same (``component__parameter=value``).
    output: result folder (default: the scenario's [output].folder, else results/<scenario name>).
    plot: also write the analysis's figures (PNG) into the folder.
    cache: a SlaveCache to reuse FMU instances across runs (sweeps; not with `isolate`).
    isolate: simulate in a child process, so that an FMU that crashes costs this run only (`cosim run`
    and sweeps do); SIGINT and SIGTERM then end the child's run with its rows kept.
    Raises ScenarioError for a mistake in the scenario, RunFailed when the simulation fails (also
    when an FMU crashed the child process) and RunInterrupted (a KeyboardInterrupt) when it was
    interrupted; both carry the Result, already written."""
    structure = structure_of(scenario, _normalise_overrides(overrides, kwargs))
    fmt = fmt or structure.output.format
    folder = Path(output) if output is not None else (structure.output.folder or Path("results") / structure.name)
    if write_files:  # before simulating: a folder that cannot be written would lose the run
        _check_folder(structure, folder)
    if isolate or write_files:  # rows on disk: memory does not grow with the run, a crash keeps them
        spool_folder = _spool_folder(folder if write_files else None)
        sink = Spool(spool_folder)
    else:
        spool_folder, sink = None, MemoryRecord()
    try:
        if isolate:  # the parent's signals go to the child, and wait while the files are written
            with SignalGuard() as guard:
                try:
                    outcome = run_in_child(_simulate_in_child, structure, spool_folder, progress, guard=guard)
                except ChildEnded as ended:
                    outcome = _crash(structure, ended, spool_folder)
                result = finish(structure, sink, outcome, folder, fmt, write_files, plot)
                if outcome.status == "interrupted":
                    guard.consumed()  # they ended the run (a second one too): said by RunInterrupted below
        else:
            outcome = simulate(structure, sink, progress, cache)  # Ctrl-C: a KeyboardInterrupt, caught there
            with SignalGuard():  # the files are written whole before a signal is taken
                result = finish(structure, sink, outcome, folder, fmt, write_files, plot)
    finally:
        sink.remove()
    if result.status == "interrupted":
        raise RunInterrupted(result, outcome.signum or signal.SIGINT)
    if result.status != "ok":
        raise RunFailed(result)
    return result
