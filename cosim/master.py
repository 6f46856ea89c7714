"""The master algorithm: steps components (FMU slaves and Python blocks) over fixed macro steps.

Four small ideas, after libcosim: an :class:`Execution` steps *components* with an *algorithm*
(Jacobi or Gauss-Seidel); *events* (manipulators) change variables at scheduled macro-step
boundaries; a *recorder* (observer) keeps chosen variables in a chunk of fixed size that goes to a
sink (:mod:`cosim.recording`: memory, or a spool on disk) when full — memory does not grow with the
run — and where plausibility bounds are checked, once per chunk.

One macro step k -> k+1, from t_k = t0 + k H (time is always the step count times H, never a float
accumulated step by step), reads top to bottom in :meth:`Execution._macro_step`:

1. conditions still waiting are checked on the values at t_k (a condition that holds schedules its
   event here or `delay` later; one to be located is found inside the last step by rolling every FMU
   back to t_k-1 and bisecting, its event applied there); events due at t_k are applied and direct
   feed-through is re-evaluated;
2. the values at t_k are recorded (every `decimation`-th step), stamped t_k;
3. the outputs at t_k enter the history from which inputs are extrapolated: order 0 holds y_k,
   orders 1 and 2 feed the mean of the linear/quadratic extrapolation over the step (the
   Adams-Bashforth weights) — FMUs hold their inputs constant over a step, so the mean is the best
   constant. Outputs of Python blocks are sampled signals and are never extrapolated;
4. every component due to step gets its inputs and does its step: Jacobi from the values at t_k;
   Gauss-Seidel in order, a component taking the new outputs of those before it (a component
   downstream of another reads its outputs at t_k+1). Multi-rate: a component with
   `step_multiple` m steps from t_k to t_k+m (k a multiple of m) and its outputs become known at
   t_k+m, the end of its step; in between, the master holds them (and records their held values);
5. at t_k+1 the outputs are read and direct feed-through is evaluated in dependency order (an output
   that depends directly on an input is read *after* the new input reached it; sampled blocks
   sample their inputs at t_k+1); FMUs whose feed-through closes a cycle (an algebraic loop: a
   compliance feeding a position to a contact feeding its force back) are iterated together by
   Newton's method on the torn connections until the exchange is consistent; a non-finite output
   stops the run.

The orders, loops, step grid and events come checked from the system structure. The step loop
allocates nothing: every buffer, index array and bound method is prepared in :meth:`Execution.__init__`
(:class:`StepPlan`, :class:`FeedthroughPlan`); only an algebraic loop pays for Newton (:class:`LoopPlan`).
An FMU that asks to end the simulation ends the run cleanly, its last row stamped at its last successful time.
Each macro step's number is marked in :data:`cosim.isolation.CALLS` (the FMU slaves mark their calls),
so that a run in a child process that an FMU crashes is reported with the component and the step.

This loop is the reference. Where the compiled step kernel is built (:mod:`cosim.step_kernel`,
``[simulation] kernel``) it takes steps 2-5 — the same operations in C, one call for a stretch of steps
up to the next event or condition, returning to Python for Python blocks, loops and failures — and
this loop keeps step 1 (and every step while a condition is to be located by rollback); its frames are
bit-identical to this loop's (tests/test_step_kernel.py).
"""

from __future__ import annotations

import ctypes
import math
from typing import TYPE_CHECKING, Callable, NamedTuple

import numpy as np

from .loops import LoopPlan, LoopSolver
from .fmi_values import StringTable
from .recording import MemoryRecord, Plausibility, RecordChunk
from .slaves import CALLS, Component, ComponentError, EndRequested
from .step_kernel import compiled_kernel

if TYPE_CHECKING:
    from .system import Event  # the structure's elements (Connection, Event, Settings) live there


LOCATE_TOLERANCE = 1e-9  # a located condition's instant, relative to the macro step
KERNEL_STRETCH = 1000  # macro steps the compiled kernel takes at most in one call: a signal or progress waits no longer


class SimulationFailed(RuntimeError):
    """A component failed or produced a non-finite output; the rows recorded so far are kept."""

    def __init__(self, cause: ComponentError, rows: int):
        self.cause, self.rows = cause, rows
        super().__init__(str(cause))


# Mean over one step of the extrapolation polynomial through y_k, y_k-1, y_k-2 (in steps of H),
# for a component stepping m macro steps at once: (w_k, w_k-1, w_k-2).
def extrapolation_weights(order: int, m: int = 1) -> tuple[float, float, float]:
    if order == 0:
        return (1.0, 0.0, 0.0)
    if order == 1:
        return (1.0 + m / 2.0, -m / 2.0, 0.0)
    a, b = m / 4.0, m * m / 6.0  # mean of s and of s^2/2 over [0, m]
    return (1.0 + 3 * a + b, -4 * a - 2 * b, a + b)


class StepPlan(NamedTuple):
    """What the step loop touches for one component, bound once before the run."""

    component: Component
    multiple: int  # the component steps every `multiple`-th macro step (multi-rate)
    n_fresh: int  # Gauss-Seidel: how many of its inputs come from components already stepped
    fresh_sources: np.ndarray  # signal indices of those inputs
    stale_sources: np.ndarray  # ... and of the others (taken from the values at t_k or extrapolated)
    fresh_inputs: np.ndarray  # views into component.input_values
    stale_inputs: np.ndarray
    sources: np.ndarray  # every input's signal index (n_fresh == 0)
    inputs: np.ndarray  # component.input_values
    do_step: Callable[[float, float], None]
    read_outputs: Callable[[], None]
    output_signals: np.ndarray  # where its outputs go in the signal array
    output_buffer: np.ndarray  # the buffer read_outputs fills


class FeedthroughPlan(NamedTuple):
    """A component evaluated at communication points (direct feed-through, sampled blocks)."""

    component: Component
    sources: np.ndarray
    inputs: np.ndarray
    evaluate: Callable[[float], None]
    output_signals: np.ndarray
    output_buffer: np.ndarray


class Execution:
    """A co-simulation ready to run: the components of a validated system structure
    (:class:`cosim.structure.SystemStructure`), bound to the master's buffers. Nothing is checked
    here: the structure has checked the scenario, the components are its instances."""

    def __init__(self, structure, components: dict[str, Component], sink=None):
        self.structure = structure
        self.settings = settings = structure.settings
        self.components = [components[name] for name in structure.components]
        self.by_name = components
        self.connections = connections = structure.connections
        self.start_values = {name: spec.start_values for name, spec in structure.components.items()}
        self.n_steps = structure.n_steps
        self.ft_order = structure.feedthrough_order
        self.order = structure.order
        position = {name: k for k, name in enumerate(self.order)}
        gauss_seidel = settings.algorithm == "gauss-seidel"

        # -- signals: every connected output, continuous ones first (only those are extrapolated)
        sources: list[tuple[str, str]] = []
        for conn in connections:
            if (conn.source, conn.source_var) not in sources:
                sources.append((conn.source, conn.source_var))

        def is_continuous(key):
            spec = structure.components[key[0]].variables[key[1]]
            return spec.variability == "continuous" and spec.kind == "real"

        sources.sort(key=lambda key: not is_continuous(key))  # stable: declaration order otherwise
        n_signals = len(sources)
        nc = sum(1 for key in sources if is_continuous(key))  # the continuous signals come first
        self.signal_index = {key: k for k, key in enumerate(sources)}
        self.outputs = np.zeros(n_signals)  # y at the current communication point
        self.extrapolated = np.zeros(n_signals)  # what the inputs of a step are taken from
        self._scratch = np.zeros(n_signals)
        self._zero_probe = np.zeros(n_signals)  # dot(y, 0) is finite exactly when every y is
        history = np.zeros((3, n_signals))
        self._history_rows = [history[0], history[1], history[2]]
        self._history_discrete = [row[nc:] for row in self._history_rows]
        self._extrapolated_discrete = self.extrapolated[nc:]

        # -- recording: a staging row [row number, values...] the components fill, copied into a chunk
        # of fixed size that goes to the sink when full (memory does not grow with the run's length)
        self.recorded = structure.recorded
        rec_by_comp: dict[str, list[str]] = {c.name: [] for c in self.components}
        for item in self.recorded:
            comp_name, var = item.split(".", 1)
            rec_by_comp[comp_name].append(var)
        self.n_rows = self.n_steps // settings.decimation + 1
        self.sink = sink if sink is not None else MemoryRecord()
        self._stage_row = np.zeros(len(self.recorded) + 1)
        self._stage = self._stage_row[1:]
        self.columns: list[str] = []

        # -- bind every component: its input layout (Gauss-Seidel: fresh sources first), outputs, records
        self._plans: dict[str, StepPlan] = {}
        self.strings = StringTable(on_new=self.sink.add_text)  # the texts of String signals, one table for all
        for comp in self.components:
            comp.strings = self.strings
            conns = [c for c in connections if c.target == comp.name]
            if gauss_seidel:
                conns.sort(key=lambda c: position[c.source] >= position[comp.name])  # stable
            n_fresh = sum(1 for c in conns if gauss_seidel and position[c.source] < position[comp.name])
            outs = comp.arrange([var for (name, var) in sources if name == comp.name])
            rec = comp.arrange(rec_by_comp[comp.name])
            a = len(self.columns)
            self.columns += [f"{comp.name}.{var}" for var in rec]
            buffer = np.zeros(len(outs))
            comp.bind([c.target_var for c in conns], outs, buffer, rec, self._stage[a:a + len(rec)])
            src = np.array([self.signal_index[(c.source, c.source_var)] for c in conns], dtype=np.intp)
            inputs = comp.input_values
            self._plans[comp.name] = StepPlan(
                component=comp, multiple=settings.step_multiples.get(comp.name, 1), n_fresh=n_fresh,
                fresh_sources=src[:n_fresh], stale_sources=src[n_fresh:], fresh_inputs=inputs[:n_fresh],
                stale_inputs=inputs[n_fresh:], sources=src, inputs=inputs, do_step=comp.do_step,
                read_outputs=comp.read_outputs,
                output_signals=np.array([self.signal_index[(comp.name, v)] for v in outs], dtype=np.intp),
                output_buffer=buffer)
        self._stepping = [self._plans[name] for name in self.order]
        # the step loop unpacks plain tuples: CPython unpacks an exact tuple in place, a NamedTuple
        # (a subclass) through the iterator protocol, which cost 1 % of a plant step when measured
        self._step_rows = [tuple(plan) for plan in self._stepping]
        # Jacobi reads the outputs of the components that do not feed through after all have stepped:
        # (multiple, read_outputs, output_signals, output_buffer), unpacked in the loop
        self._jacobi_readers = [(plan.multiple, plan.read_outputs, plan.output_signals, plan.output_buffer)
                                for plan in self._stepping if plan.component.name not in self.ft_order]
        self._feedthrough_plan = [tuple(FeedthroughPlan(plan.component, plan.sources, plan.inputs,
                                                        plan.component.evaluate, plan.output_signals,
                                                        plan.output_buffer))
                                  for plan in (self._plans[name] for name in self.ft_order)]
        # algebraic loops: their members leave the plain plan and are iterated together, in its place
        self._loops = []
        self._loop_solver = LoopSolver(self)
        loops = getattr(structure, "algebraic_loops", [])
        if loops:
            plans = dict(zip(self.ft_order, self._feedthrough_plan))
            schedule: list = []
            for name in self.ft_order:
                loop = next((lp for lp in loops if name in lp.members), None)
                if loop is None:
                    schedule.append(plans[name])
                elif name == loop.members[0]:
                    n = len(loop.tear)
                    tear = np.array([self.signal_index[(c.source, c.source_var)] for c in loop.tear], dtype=np.intp)
                    plan = LoopPlan(loop, [plans[m] for m in loop.members], tear, np.zeros(n), np.zeros(n),
                                    np.zeros(n), np.zeros((n, n)))
                    self._loops.append(plan)
                    schedule.append(plan)
            self._schedule = schedule
            self._evaluate_feedthrough = self._evaluate_feedthrough_with_loops
        # a multi-rate component is recorded only at its own communication points (held in between)
        recorders = [(c.record, settings.step_multiples.get(c.name, 1)) for c in self.components if rec_by_comp[c.name]]
        self._recorders = [record for record, multiple in recorders if multiple == 1]
        self._multirate_recorders = [(record, multiple) for record, multiple in recorders if multiple > 1]
        self._weights = {(order, m): extrapolation_weights(order, m) for order in range(3)
                         for m in {1, *[plan.multiple for plan in self._stepping]}}
        self._gauss_seidel = gauss_seidel
        # scheduled events (sorted by step, then declaration order) and condition events, whose
        # conditions read the staging row of the recorded values
        self.events = [ev for ev in structure.events if ev.condition is None]
        self.condition_events = [ev for ev in structure.events if ev.condition is not None]
        column = {name: k for k, name in enumerate(self.columns)}
        self._conditions = [ev.condition.bind(column, self._stage) for ev in self.condition_events]
        self.fired: list[tuple[float, Event, float | None]] = []  # (held [s], event, applied [s] when located)
        self._saved_outputs, self._saved_step = np.zeros(len(self.outputs)), -1  # the rollback point
        self._reset_events()
        self.ended: EndRequested | None = None  # an FMU's request to end the simulation, if one came
        self.chunk = RecordChunk(self.sink, self.columns, self.n_rows + 1, settings.start,
                                 settings.decimation * settings.step, self._stage_row,
                                 Plausibility(structure, self.columns, self.signal_index, self.outputs, self.by_name))
        # the compiled step kernel takes the steps without events or conditions (None: this loop does)
        self._kernel, self.kernel = compiled_kernel(self)

    # -- running --

    def initialize(self) -> None:
        s = self.settings
        for comp in self.components:
            comp.initialize(s.start, s.stop, self.start_values.get(comp.name, {}))
            self._publish(self._plans[comp.name])
        self._evaluate_feedthrough(s.start)
        # the other components get their inputs at t0 too (their outputs do not depend on them), so
        # that the first recorded row shows the inputs they start from, not their start values
        take = self.outputs.take
        for plan in self._stepping:
            if plan.component.name not in self.ft_order and len(plan.inputs):
                take(plan.sources, out=plan.inputs)
                plan.component.evaluate(s.start)

    def _publish(self, plan: StepPlan) -> None:
        self.outputs.put(plan.output_signals, plan.output_buffer)

    def _evaluate_feedthrough(self, time: float) -> None:
        take, put = self.outputs.take, self.outputs.put
        for _, sources, inputs, evaluate, output_signals, output_buffer in self._feedthrough_plan:
            take(sources, out=inputs)
            evaluate(time)
            put(output_signals, output_buffer)

    def _evaluate_feedthrough_with_loops(self, time: float) -> None:
        # a non-finite value is caught where it appears, before a loop hands it to another FMU (which
        # would refuse it, and be blamed)
        take, put = self.outputs.take, self.outputs.put
        if not math.isfinite(np.dot(self.outputs, self._zero_probe)):  # from the components that stepped
            self._raise_non_finite(self._step_of(time), time)
        for plan in self._schedule:
            if isinstance(plan, LoopPlan):
                self._loop_solver.solve(plan, time)
                continue
            _, sources, inputs, evaluate, output_signals, output_buffer = plan
            take(sources, out=inputs)
            evaluate(time)
            put(output_signals, output_buffer)
            if not np.isfinite(output_buffer).all():  # (a sum of finite values may overflow)
                self._raise_non_finite(self._step_of(time), time)

    def _step_of(self, time: float) -> int:
        return int(round((time - self.settings.start) / self.settings.step))

    def run(self, progress=None) -> int:
        """Initialize and run all macro steps; returns the number of recorded rows, which are in the
        sink. Raises SimulationFailed (the rows so far are in the sink). An FMU's request to end the
        simulation ends it there: `ended` says who and when, the last row holds the values then.
        An interruption (KeyboardInterrupt, a signal) leaves the rows so far in the sink too."""
        s = self.settings
        H, t0, n = s.step, s.start, self.n_steps
        self._reset_events()  # a second run replays every event
        self.ended = None
        self.chunk.restart()
        marker = CALLS.step  # the macro step, for the message of a component that crashes the process
        kernel, markers = self._kernel, (ctypes.addressof(CALLS.call), ctypes.addressof(marker))
        try:
            self.initialize()
            k = 0
            while k < n:
                marker.value = k
                if kernel is None or self._locating:  # (a condition located by rollback needs this loop's steps)
                    self._macro_step(k, t0 + k * H, t0 + (k + 1) * H, H)
                    k += 1
                else:  # step 1 here, steps 2-5 compiled: up to the next boundary with an event or a condition
                    self._boundary(k, t0 + k * H)
                    following = self._next_event_step if self._next_event_step > k else n
                    k_end = k + 1 if self._watching else min(n, k + KERNEL_STRETCH, following)
                    kernel.run(k, k_end, markers)
                    k = k_end
                if progress is not None:
                    progress(k, n)
            self._record_row(n)
            self.chunk.flush()
        except EndRequested as end:
            self.ended = end
            try:
                self._record_end(end)
                self.chunk.flush()
            except ComponentError as exc:  # the FMUs no longer answer: the rows so far stand
                self.chunk.flush(check=False)
                raise SimulationFailed(exc, self.chunk.written) from exc
        except ComponentError as exc:
            try:
                self.chunk.flush()
            except ComponentError as implausible:  # a value left its bound before this failure: the first fault
                raise SimulationFailed(implausible, self.chunk.written) from exc
            if exc.status != "a non-finite output" and not math.isfinite(np.dot(self.outputs, self._zero_probe)):
                exc = self._non_finite(exc.time, f"; {exc.component} then failed: {exc.status}")  # its source's fault
            raise SimulationFailed(exc, self.chunk.written) from exc
        except BaseException:  # interrupted: the rows so far go to the sink all the same
            self.chunk.flush(check=False)
            raise
        return self.chunk.written

    def _macro_step(self, k: int, t: float, t_next: float, H: float) -> None:
        # 1. events at the macro-step boundary t_k: conditions that now hold schedule theirs
        self._boundary(k, t)
        # 2. record the values at t_k; keep the state there while a condition is to be located
        if k % self.settings.decimation == 0:
            self._record_row(k)
        if self._locating:
            self._save_point(k)
        # 3. history: the rows rotate so that row k % 3 holds y_k (only needed to extrapolate)
        outputs, extrapolated = self.outputs, self.extrapolated
        order = min(self.settings.extrapolation, k)  # fewer past values at the start: lower order
        if self.settings.extrapolation:
            rows = self._history_rows
            y_k = rows[k % 3]
            np.copyto(y_k, outputs)
        # 4. step the components; a hold (order 0) takes the inputs straight from the outputs at t_k,
        # which no component has overwritten yet when its inputs are taken
        take_current, put = outputs.take, outputs.put
        take_stale = extrapolated.take if order else take_current
        gauss_seidel = self._gauss_seidel
        last_m = 0
        for (_, m, n_fresh, fresh_sources, stale_sources, fresh_inputs, stale_inputs, sources, inputs,
             do_step, read_outputs, output_signals, output_buffer) in self._step_rows:
            if k % m:  # multi-rate, inside its step: its outputs become known at the step's end
                if gauss_seidel and (k + 1) % m == 0:
                    read_outputs()
                    put(output_signals, output_buffer)
                continue
            if order and m != last_m:  # the mean of the extrapolation over this component's step of m*H
                w0, w1, w2 = self._weights[(order, m)]
                np.multiply(y_k, w0, out=extrapolated)
                if w1:
                    np.multiply(rows[(k - 1) % 3], w1, out=self._scratch)
                    np.add(extrapolated, self._scratch, out=extrapolated)
                if w2:
                    np.multiply(rows[(k - 2) % 3], w2, out=self._scratch)
                    np.add(extrapolated, self._scratch, out=extrapolated)
                np.copyto(self._extrapolated_discrete, self._history_discrete[k % 3])  # sampled: held
                last_m = m
            if n_fresh:
                take_current(fresh_sources, out=fresh_inputs)
                take_stale(stale_sources, out=stale_inputs)
            else:
                take_stale(sources, out=inputs)
            do_step(t, m * H)
            if gauss_seidel and m == 1:
                read_outputs()
                put(output_signals, output_buffer)
        if not gauss_seidel:
            for m, read_outputs, output_signals, output_buffer in self._jacobi_readers:  # feed-through: step 5
                if (k + 1) % m == 0:
                    read_outputs()
                    put(output_signals, output_buffer)
        # 5. direct feed-through at t_k+1, then the finiteness check
        self._evaluate_feedthrough(t_next)
        if not math.isfinite(np.dot(outputs, self._zero_probe)):
            self._raise_non_finite(k + 1, t_next)

    def _boundary(self, k: int, t: float) -> None:
        """Step 1 at t_k: the waiting conditions are checked, the events due are applied."""
        if self._watching:
            self._watch_conditions(k, t)
        if k == self._next_event_step:
            self._apply_events(k, t)

    def _raise_non_finite(self, k: int, time: float) -> None:
        self._record_row(k)  # keep the row that shows the bad value
        raise self._non_finite(time)

    def _non_finite(self, time: float, then: str = "") -> ComponentError:
        bad = [f"{name}.{var}" for (name, var), k in self.signal_index.items() if not math.isfinite(self.outputs[k])]
        comp = bad[0].split(".")[0]
        return ComponentError(comp, time, "a non-finite output", "non-finite values in " + ", ".join(bad) + then,
                              list(getattr(self.by_name[comp], "log_lines", [])))

    def _reset_events(self) -> None:
        self._staged = -1  # the step whose values the staging row holds (-1: none)
        self._next_event = 0  # index into self.events
        self._due: list[tuple[int, int, Event]] = []  # condition events that fired: (step, declaration, event)
        self._watching = list(range(len(self.condition_events)))  # conditions not yet held
        self._locating = [j for j in self._watching if self.condition_events[j].locate]
        self.fired = []
        self._schedule_next_event()

    def _schedule_next_event(self) -> None:
        steps = [self.events[self._next_event].step] if self._next_event < len(self.events) else []
        steps += [self._due[0][0]] if self._due else []
        self._next_event_step = min(steps) if steps else -1

    def _watch_conditions(self, k: int, t: float) -> None:
        """A waiting condition that holds at t_k schedules its event here, or at the boundary at or past t_k + delay."""
        self._stage_values(k)  # the values at t_k, recorded from there unless an event changes them
        self._staged = k
        try:
            held = [j for j in self._watching if self._conditions[j](t)]
        except Exception as exc:  # checked when read; what remains is the values', e.g. an overflow
            raise ComponentError("events", t, "a condition that cannot be evaluated", str(exc)) from exc
        if not held:
            return
        located = next((j for j in held if j in self._locating and self._saved_step == k - 1), None)
        if located is not None:  # found inside the step just taken: applied there, the step taken again
            self._watching.remove(located)
            self._locating.remove(located)
            self.fired.append(self._locate(located, k - 1))
            self._saved_step = -1  # a second rollback would undo this event: the others at the boundary
            self._watch_conditions(k, t)  # the others, on the values the located event changed
            return
        for j in held:
            self._watching.remove(j)
            ev = self.condition_events[j]
            if j in self._locating:  # already at the start, or after another one's location
                self._locating.remove(j)
            self.fired.append((t, ev, None))
            self._due.append((k + math.ceil(ev.delay / self.settings.step - 1e-9), j, ev))
        self._due.sort(key=lambda item: (item[0], item[1]))
        self._schedule_next_event()

    def _apply_events(self, k: int, t: float) -> None:
        self._staged = -1  # the values change: stage them again for the record
        events = self.events
        while self._next_event < len(events) and events[self._next_event].step == k:
            ev = events[self._next_event]
            self._next_event += 1
            self.by_name[ev.component].set_value(ev.variable, ev.value, t)
        while self._due and self._due[0][0] == k:  # condition events after the scheduled ones
            ev = self._due.pop(0)[2]
            self.by_name[ev.component].set_value(ev.variable, ev.value, t)
        self._schedule_next_event()
        for plan in self._stepping:  # an event may change an output at once (a gain, a scale)
            if plan.component.name not in self.ft_order and k % plan.multiple == 0:
                plan.read_outputs()
                self._publish(plan)
        self._evaluate_feedthrough(t)

    def fired_log(self) -> list[dict]:
        """The condition events that fired: when their condition held and when they were applied [s]
        (the first boundary at or past held + delay; None: after the run's end)."""
        H, t0 = self.settings.step, self.settings.start
        log = []
        for held, ev, located in self.fired:
            applied = located if located is not None else t0 + (round((held - t0) / H) + math.ceil(ev.delay / H - 1e-9)) * H
            log.append({"when": ev.condition.text, "held_s": held, "delay_s": ev.delay,
                        "applied_s": applied if applied <= self.settings.stop + 1e-9 * H else None,
                        "set": f"{ev.component}.{ev.variable}", "value": ev.value})
        return log

    # -- locating a condition inside a macro step (every component an FMU that saves its state) --

    def _save_point(self, k: int) -> None:
        for comp in self.components:
            comp.save_state()
        np.copyto(self._saved_outputs, self.outputs)
        self._saved_step = k

    def _restep(self, t: float, h: float) -> None:
        """From the rollback point at t, every component steps h (inputs held from t) to t + h."""
        for comp in self.components:
            comp.restore_state(t)
        np.copyto(self.outputs, self._saved_outputs)
        self._advance(t, h)

    def _advance(self, t: float, h: float) -> None:
        take, put = self.outputs.take, self.outputs.put
        for plan in self._stepping:
            take(plan.sources, out=plan.inputs)
            plan.do_step(t, h)
            if self._gauss_seidel:
                plan.read_outputs()
                put(plan.output_signals, plan.output_buffer)
        if not self._gauss_seidel:
            for _, read_outputs, output_signals, output_buffer in self._jacobi_readers:
                read_outputs()
                put(output_signals, output_buffer)
        self._evaluate_feedthrough(t + h)

    def _locate(self, j: int, k: int) -> tuple[float, Event, float]:
        """The first instant in (t_k, t_k+1] where condition j holds, by bisection on the step from the
        rollback point at t_k (to LOCATE_TOLERANCE of H); its event is applied there and the step is
        finished from there, so the run stays on its grid. Returns the fired-log entry."""
        H = self.settings.step
        t = self.settings.start + k * H
        condition, ev = self._conditions[j], self.condition_events[j]
        low, high = 0.0, H  # the condition does not hold at t + low, holds at t + high
        while high - low > LOCATE_TOLERANCE * H:
            middle = 0.5 * (low + high)
            self._restep(t, middle)
            self._stage_values(k + 1)
            if condition(t + middle):
                high = middle
            else:
                low = middle
        self._restep(t, high)
        self.by_name[ev.component].set_value(ev.variable, ev.value, t + high)
        self._evaluate_feedthrough(t + high)
        if high < H:
            self._advance(t + high, H - high)
        self._stage_values(k + 1)
        self._staged = k + 1
        return (t + high, ev, t + high)

    def _stage_values(self, k: int) -> None:
        for record in self._recorders:
            record()
        for record, multiple in self._multirate_recorders:
            if k % multiple == 0:  # else its staged values (those of its last communication point) stay
                record()

    def _record_row(self, k: int) -> None:
        if k % self.settings.decimation:
            return
        if self._staged != k:  # staged already by the conditions, and no event since
            self._stage_values(k)
        self.chunk.add(k // self.settings.decimation)

    def _record_end(self, end: EndRequested) -> None:
        """The row of an end request, stamped at the requesting FMU's last successful time: the values
        as the components left it (those that had stepped already show their step's end); none when
        the last recorded row has that time."""
        s = self.settings
        last = s.start + (self.chunk.written - 1) * s.decimation * s.step  # the last recorded row's time [s]
        if self.chunk.written and last >= end.time - 1e-9 * s.step:
            return  # the row at that time is recorded already (components that stepped on are past it)
        self._stage_values(-1)
        self.chunk.end_time = end.time
        self.chunk.add(-1)  # stamped with the end's time when flushed

    @property
    def rows_written(self) -> int:
        return self.chunk.written

    def close(self) -> list[str]:
        """Terminate and free every component (extracted FMU folders are removed); returns what went
        wrong in the teardown, which costs no result."""
        problems = []
        for comp in self.components:
            try:
                comp.close()
            except Exception as exc:  # close everything
                problems.append(f"{comp.name}: closing failed: {exc}")
            problems += getattr(comp, "problems", [])
            if hasattr(comp, "problems"):
                comp.problems.clear()  # a cached instance's next run starts without them
        return problems
