"""The master algorithm: steps components (FMU slaves and Python blocks) over fixed macro steps.

Four small ideas, after libcosim: an :class:`Execution` steps *components* with an *algorithm*
(Jacobi or Gauss-Seidel); *events* (manipulators) change variables at scheduled macro-step
boundaries; a *recorder* (observer) keeps chosen variables in a preallocated array.

One macro step k -> k+1, from t_k = t0 + k H (time is always the step count times H, never a float
accumulated step by step), reads top to bottom in :meth:`Execution._macro_step`:

1. events due at t_k are applied and direct feed-through is re-evaluated;
2. the values at t_k are recorded (every `decimation`-th step), stamped t_k;
3. the outputs at t_k enter the history from which inputs are extrapolated: order 0 holds y_k,
   orders 1 and 2 feed the mean of the linear/quadratic extrapolation over the step (the
   Adams-Bashforth weights) — FMUs hold their inputs constant over a step, so the mean is the best
   constant. Outputs of Python blocks are sampled signals and are never extrapolated;
4. every component due to step (multi-rate: every `step_multiple`-th macro step) gets its inputs
   and does its step: Jacobi from the values at t_k; Gauss-Seidel in order, a component taking the
   new outputs of those before it (so the cable reads the blade position at t_k+1);
5. at t_k+1 the outputs are read and direct feed-through is evaluated in dependency order (the cable's
   force is read *after* the new blade position reached it; the controller samples f and x at t_k+1);
   a non-finite output stops the run.

The step loop allocates nothing: every buffer, index array and bound method is prepared in
:meth:`Execution.__init__`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .slaves import Component, ComponentError


@dataclass(frozen=True)
class Connection:
    source: str  # component name
    source_var: str
    target: str
    target_var: str

    def __str__(self):
        return f"{self.source}.{self.source_var} -> {self.target}.{self.target_var}"


@dataclass(frozen=True)
class Event:
    time: float  # [s]
    component: str
    variable: str
    value: float


@dataclass
class Settings:
    start: float = 0.0  # [s]
    stop: float = 1.0  # [s]
    step: float = 1e-3  # [s] macro step H
    algorithm: str = "gauss-seidel"  # or "jacobi"
    extrapolation: int = 0  # 0, 1 or 2
    order: list[str] | None = None  # Gauss-Seidel order; derived from the connections when None
    step_multiples: dict[str, int] = field(default_factory=dict)
    decimation: int = 1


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


def feedthrough_order(components: list[Component], connections: list[Connection]) -> list[str]:
    """Components evaluated at communication points (outputs that depend directly on inputs, and
    sampled Python blocks), in the order their inputs become known.

    Raises ValueError naming the cycle when feed-through forms an algebraic loop."""
    by_name = {c.name: c for c in components}
    # variable graph: connection edges and, inside a component, input -> output feed-through edges
    edges: dict[str, list[str]] = {}
    for conn in connections:
        edges.setdefault(f"{conn.source}.{conn.source_var}", []).append(f"{conn.target}.{conn.target_var}")
    for comp in components:
        for out, ins in comp.feedthrough.items():
            for inp in ins:
                edges.setdefault(f"{comp.name}.{inp}", []).append(f"{comp.name}.{out}")
    cycle = _find_cycle(edges)
    if cycle:
        raise ValueError("algebraic loop through direct feed-through: " + " -> ".join(cycle))
    return _topological([c.name for c in components if c.evaluates_at_communication_points], connections, by_name)


def _find_cycle(edges: dict[str, list[str]]) -> list[str] | None:
    state: dict[str, int] = {}  # 1 on the stack, 2 done
    stack: list[str] = []

    def visit(node):
        state[node] = 1
        stack.append(node)
        for nxt in edges.get(node, ()):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = 2
        return None

    for node in list(edges):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None


def _topological(names: list[str], connections: list[Connection], by_name) -> list[str]:
    """Kahn's algorithm on 'A before B when A feeds an input of B that B feeds through';
    ties keep the declaration order, so the result never depends on hashing."""
    members = set(names)
    before: dict[str, list[str]] = {n: [] for n in names}
    for conn in connections:
        target = by_name[conn.target]
        feeds_through = any(conn.target_var in ins for ins in target.feedthrough.values())
        if conn.source in members and conn.target in members and feeds_through and conn.source != conn.target:
            if conn.source not in before[conn.target]:
                before[conn.target].append(conn.source)
    order: list[str] = []
    remaining = list(names)
    while remaining:
        ready = [n for n in remaining if all(p in order for p in before[n])]
        if not ready:
            raise ValueError("components feed through each other in a cycle: " + ", ".join(remaining))
        order.append(ready[0])
        remaining.remove(ready[0])
    return order


def stepping_order(components: list[Component], connections: list[Connection]) -> list[str]:
    """The Gauss-Seidel order derived from the connection graph: a component whose input feeds an
    output directly steps after the component driving that input (gear before cable before
    controller); otherwise declaration order."""
    return _topological([c.name for c in components], connections, {c.name: c for c in components})


class Execution:
    """A prepared co-simulation: components, connections, events, settings and recording."""

    def __init__(self, components: list[Component], connections: list[Connection], settings: Settings,
                 events: list[Event] | None = None, recorded: list[str] | None = None,
                 start_values: dict[str, dict[str, float]] | None = None):
        self.components = components
        self.by_name = {c.name: c for c in components}
        self.connections = connections
        self.settings = settings
        self.start_values = start_values or {}
        H = settings.step
        self.n_steps = int(round((settings.stop - settings.start) / H))
        if self.n_steps < 1 or abs(self.n_steps * H - (settings.stop - settings.start)) > 1e-9 * H * self.n_steps:
            raise ValueError(f"stop - start = {settings.stop - settings.start:g} s is not a whole number of "
                             f"macro steps of {H:g} s")

        # -- the order of stepping and of feed-through evaluation
        self.ft_order = feedthrough_order(components, connections)  # first: it names an algebraic loop
        if settings.algorithm == "gauss-seidel":
            self.order = list(settings.order) if settings.order else stepping_order(components, connections)
        else:
            self.order = [c.name for c in components]
        position = {name: k for k, name in enumerate(self.order)}

        # -- signals: every connected output, continuous ones first (only those are extrapolated)
        sources: list[tuple[str, str]] = []
        for conn in connections:
            if (conn.source, conn.source_var) not in sources:
                sources.append((conn.source, conn.source_var))

        def is_continuous(key):
            spec = self.by_name[key[0]].variables[key[1]]
            return spec.variability == "continuous" and spec.type == "Real"

        sources.sort(key=lambda key: not is_continuous(key))  # stable: declaration order otherwise
        n_signals = len(sources)
        self.n_continuous = nc = sum(1 for key in sources if is_continuous(key))
        self.signal_index = {key: k for k, key in enumerate(sources)}
        self.outputs = np.zeros(n_signals)  # y at the current communication point
        self.extrapolated = np.zeros(n_signals)  # what the inputs of a step are taken from
        self._scratch = np.zeros(n_signals)
        self._zero_probe = np.zeros(n_signals)  # dot(y, 0) is finite exactly when every y is
        history = np.zeros((3, n_signals))
        self._history_rows = [history[0], history[1], history[2]]
        self._history_discrete = [row[nc:] for row in self._history_rows]
        self._extrapolated_discrete = self.extrapolated[nc:]

        # -- recording: a staging row the components fill, copied into a preallocated table
        self.recorded = recorded if recorded is not None else self.default_recorded()
        rec_by_comp: dict[str, list[str]] = {c.name: [] for c in components}
        for item in self.recorded:
            comp_name, var = item.split(".", 1)
            rec_by_comp[comp_name].append(var)
        self.n_rows = self.n_steps // settings.decimation + 1
        self.record = np.full((self.n_rows, len(self.recorded)), np.nan)
        self._record_rows = list(self.record)
        self._stage = np.zeros(len(self.recorded))
        self.columns: list[str] = []

        # -- bind every component: its input layout (Gauss-Seidel: fresh sources first), outputs, records
        self._out_buffers: dict[str, np.ndarray] = {}
        self._out_signal_idx: dict[str, np.ndarray] = {}
        self._plans: dict[str, tuple] = {}
        for comp in components:
            conns = [c for c in connections if c.target == comp.name]
            if settings.algorithm == "gauss-seidel":
                conns.sort(key=lambda c: position[c.source] >= position[comp.name])  # stable
            n_fresh = sum(1 for c in conns if settings.algorithm == "gauss-seidel"
                          and position[c.source] < position[comp.name])
            outs = comp.arrange([var for (name, var) in sources if name == comp.name])
            rec = comp.arrange(rec_by_comp[comp.name])
            a = len(self.columns)
            self.columns += [f"{comp.name}.{var}" for var in rec]
            buffer = np.zeros(len(outs))
            comp.bind([c.target_var for c in conns], outs, buffer, rec, self._stage[a:a + len(rec)])
            self._out_buffers[comp.name] = buffer
            self._out_signal_idx[comp.name] = np.array([self.signal_index[(comp.name, v)] for v in outs],
                                                       dtype=np.intp)
            src = np.array([self.signal_index[(c.source, c.source_var)] for c in conns], dtype=np.intp)
            inputs = comp.input_values
            self._plans[comp.name] = (comp, src, src[:n_fresh], src[n_fresh:], inputs[:n_fresh],
                                      inputs[n_fresh:], n_fresh)

        # -- events, sorted by step index then declaration order
        self.events = []
        for k, ev in enumerate(events or []):
            step_index = round((ev.time - settings.start) / H)
            if abs(settings.start + step_index * H - ev.time) > 1e-9 * max(1.0, abs(ev.time)):
                raise ValueError(f"event at t = {ev.time:g} s is not on a macro-step boundary (H = {H:g} s)")
            if not 0 <= step_index <= self.n_steps:
                raise ValueError(f"event at t = {ev.time:g} s lies outside [{settings.start:g}, {settings.stop:g}] s")
            self.events.append((step_index, k, ev))
        self.events.sort(key=lambda item: (item[0], item[1]))
        self.all_events = list(self.events)  # `events` is consumed while running
        self.rows_written = 0

    def default_recorded(self) -> list[str]:
        """Every input and output of every component, and the internal signals of Python blocks
        (k̂_env, x_r, ...: cheap to read, and what one wants to see of a controller)."""
        kinds = {True: ("input", "output", "local"), False: ("input", "output")}
        return [f"{comp.name}.{name}" for comp in self.components
                for name, spec in comp.variables.items() if spec.causality in kinds[not hasattr(comp, "description")]]

    # -- running --

    def initialize(self) -> None:
        s = self.settings
        for comp in self.components:
            comp.initialize(s.start, s.stop, self.start_values.get(comp.name, {}))
            self._publish(comp)
        self._evaluate_feedthrough(s.start)

    def _publish(self, comp: Component) -> None:
        self.outputs.put(self._out_signal_idx[comp.name], self._out_buffers[comp.name])

    def _evaluate_feedthrough(self, time: float) -> None:
        take, put = self.outputs.take, self.outputs.put
        for comp, src, inputs, evaluate, signal_idx, buffer in self._feedthrough_plan:
            take(src, out=inputs)
            evaluate(time)
            put(signal_idx, buffer)

    def run(self, progress=None) -> int:
        """Initialize and run all macro steps; returns the number of recorded rows.
        Raises SimulationFailed (the rows so far stay in self.record)."""
        s = self.settings
        H, t0, n = s.step, s.start, self.n_steps
        gauss_seidel = s.algorithm == "gauss-seidel"
        # everything the step loop touches, bound once: (component, step multiple, plan, methods)
        self._stepping = [(comp, s.step_multiples.get(name, 1), plan[2], plan[3], plan[4], plan[5], plan[6],
                           plan[1], comp.input_values, comp.do_step, comp.read_outputs,
                           (self._out_signal_idx[name], self._out_buffers[name]))
                          for name in self.order for comp, plan in [(self.by_name[name], self._plans[name])]]
        self._weights = {(order, m): extrapolation_weights(order, m) for order in range(3)
                         for m in {1, *[entry[1] for entry in self._stepping]}}
        self._gauss_seidel = gauss_seidel
        self.events = list(self.all_events)  # a second run replays every event
        self._jacobi_readers = [entry for entry in self._stepping if entry[0].name not in self.ft_order]
        self._recorders = [c.record for c in self.components if any(col.startswith(c.name + ".") for col in self.columns)]
        self._feedthrough_plan = [(self.by_name[name], self._plans[name][1], self.by_name[name].input_values,
                                   self.by_name[name].evaluate, self._out_signal_idx[name], self._out_buffers[name])
                                  for name in self.ft_order]
        try:
            self.initialize()
            for k in range(n):
                self._macro_step(k, t0 + k * H, t0 + (k + 1) * H, H)
                if progress is not None:
                    progress(k + 1, n)
            self._record_row(n)
        except ComponentError as exc:
            raise SimulationFailed(exc, self.rows_written) from exc
        return self.rows_written

    def _macro_step(self, k: int, t: float, t_next: float, H: float) -> None:
        # 1. events at the macro-step boundary t_k
        if self.events and self.events[0][0] == k:
            self._apply_events(k, t)
        # 2. record the values at t_k
        if k % self.settings.decimation == 0:
            self._record_row(k)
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
        last_m = 0
        for (comp, m, src_fresh, src_stale, in_fresh, in_stale, n_fresh, src, inputs,
             do_step, read_outputs, publish) in self._stepping:
            if k % m:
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
                take_current(src_fresh, out=in_fresh)
                take_stale(src_stale, out=in_stale)
            else:
                take_stale(src, out=inputs)
            do_step(t, m * H)
            if self._gauss_seidel:
                read_outputs()
                put(*publish)
        if not self._gauss_seidel:
            for entry in self._jacobi_readers:  # feed-through components are read in step 5
                if k % entry[1] == 0:
                    entry[10]()
                    put(*entry[11])
        # 5. direct feed-through at t_k+1, then the finiteness check
        self._evaluate_feedthrough(t_next)
        if not math.isfinite(np.dot(outputs, self._zero_probe)):
            self._raise_non_finite(k + 1, t_next)

    def _raise_non_finite(self, k: int, time: float) -> None:
        self._record_row(k)  # keep the row that shows the bad value
        bad = [f"{name}.{var}" for (name, var), k in self.signal_index.items() if not math.isfinite(self.outputs[k])]
        comp = bad[0].split(".")[0]
        raise ComponentError(comp, time, "a non-finite output", "non-finite values in " + ", ".join(bad),
                             list(getattr(self.by_name[comp], "log_lines", [])))

    def _apply_events(self, k: int, t: float) -> None:
        while self.events and self.events[0][0] == k:
            _, _, ev = self.events.pop(0)
            self.by_name[ev.component].set_value(ev.variable, ev.value, t)
        for comp in self.components:  # an event may change an output at once (stiffness_scale -> f)
            if comp.name not in self.ft_order:
                comp.read_outputs()
                self._publish(comp)
        self._evaluate_feedthrough(t)

    def _record_row(self, k: int) -> None:
        if k % self.settings.decimation:
            return
        for record in self._recorders:
            record()
        np.copyto(self._record_rows[k // self.settings.decimation], self._stage)
        self.rows_written = k // self.settings.decimation + 1

    def times(self) -> np.ndarray:
        """Time stamps of the recorded rows: t0 + row * decimation * H (from integers), rounded to
        1e-12 s so that row 1900 at H = 1 ms is the double 1.9 (frame.loc[1.9] works)."""
        s = self.settings
        return np.round(s.start + np.arange(self.n_rows) * (s.decimation * s.step), 12)

    def close(self) -> None:
        """Terminate and free every component (extracted FMU folders are removed)."""
        errors = []
        for comp in self.components:
            try:
                comp.close()
            except Exception as exc:  # close everything, report the first failure
                errors.append(exc)
        if errors:
            raise errors[0]
