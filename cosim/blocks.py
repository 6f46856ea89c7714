"""Python blocks: components written in Python (controllers, sources) that the master steps exactly
like FMUs.

A block declares its variables once (:class:`VariableSpec` rows, like an FMU's variable table) and
keeps all their values in one numpy array ``values``; its code reads and writes that array through
integer indices fixed at construction, so a step builds no dict. A block is *sampled*: it computes
its outputs in :meth:`PythonBlock.compute` at its sample instants (a multiple of the macro step)
and holds them in between — the outputs are discrete-time signals, never extrapolated.

Blocks are found by name through :data:`BLOCKS` (``@register_block("name")``).
"""

from __future__ import annotations

import math

import numpy as np

from .slaves import Component, VariableSpec

BLOCKS: dict[str, type["PythonBlock"]] = {}


def register_block(name: str):
    def decorate(cls):
        cls.block_name = name
        BLOCKS[name] = cls
        return cls

    return decorate


def parameter(name, start, unit="1", description="", min=None, max=None, variability="fixed"):
    return VariableSpec(name, "parameter", "Real", unit, description, variability, float(start), min, max)


def input_(name, unit="1", description="", start=0.0):
    return VariableSpec(name, "input", "Real", unit, description, "continuous", float(start))


def output(name, unit="1", description=""):
    return VariableSpec(name, "output", "Real", unit, description, "discrete", 0.0)


def local(name, unit="1", description=""):
    return VariableSpec(name, "local", "Real", unit, description, "discrete", 0.0)


class PythonBlock(Component):
    """Base class of Python blocks. Subclasses set VARIABLES and FEEDTHROUGH and implement
    :meth:`start` and :meth:`compute`."""

    block_name = "block"
    VARIABLES: list[VariableSpec] = []
    FEEDTHROUGH: dict[str, tuple[str, ...]] = {}  # output -> inputs read at the same instant
    COMMON = [parameter("sample_period", 0.0, "s", "sample period; 0 means every macro step "
                        "(must be a multiple of the macro step)", min=0.0)]

    def __init__(self, name: str):
        self.name = name
        specs = self.COMMON + self.VARIABLES
        self.variables = {spec.name: spec for spec in specs}
        self.index = {spec.name: k for k, spec in enumerate(specs)}
        self.values = np.array([spec.start or 0.0 for spec in specs], dtype=float)
        self.feedthrough = dict(self.FEEDTHROUGH)
        self._start_values = self.values.copy()
        for spec_name, k in self.index.items():
            setattr(self, f"i_{spec_name}", k)  # integer indices for the subclass's compute()

    evaluates_at_communication_points = True  # sampled: computes at its sample instants

    # -- set-up --

    def bind(self, inputs, outputs, output_buffer, recorded, record_buffer):
        self.inputs, self.outputs = list(inputs), list(outputs)
        self.input_values = np.zeros(len(inputs))
        self._in_idx = np.array([self.index[n] for n in inputs], dtype=np.intp)
        self._out_idx = np.array([self.index[n] for n in outputs], dtype=np.intp)
        self._rec_idx = np.array([self.index[n] for n in recorded], dtype=np.intp)
        self.output_values = output_buffer
        self.record_values = record_buffer

    def initialize(self, start_time, stop_time, start_values):
        self.values[:] = self._start_values
        for name, value in start_values.items():
            self.values[self.index[name]] = float(value)
        self.start_time = start_time
        period = self.values[self.i_sample_period]
        self._period = period if period > 0 else 0.0
        self._next_sample = start_time
        self.start(start_time)
        np.put(self.values, self._in_idx, self.input_values)
        self._sample(start_time)

    def set_value(self, name, value, time):
        self.values[self.index[name]] = float(value)

    # -- the hot loop --

    def _sample(self, time):
        if time + 1e-9 * max(self._period, 1e-9) >= self._next_sample:
            self.compute(time)
            if self._period:
                self._next_sample = self.start_time + self._period * (
                    math.floor((time - self.start_time) / self._period + 0.5) + 1)
        self.values.take(self._out_idx, out=self.output_values)

    def evaluate(self, time):
        self.values.put(self._in_idx, self.input_values)
        self._sample(time)

    def do_step(self, time, step):
        pass  # sampled blocks change only at their sample instants (evaluate)

    def read_outputs(self):
        pass

    def record(self):
        self.values.take(self._rec_idx, out=self.record_values)

    def reset(self):
        self.values[:] = self._start_values

    def close(self):
        pass

    # -- to implement --

    def start(self, time: float) -> None:
        """Initialise internal state from the parameters (once per run)."""

    def compute(self, time: float) -> None:
        """Read inputs from self.values, write outputs and locals into it."""
        raise NotImplementedError


def clamp(value: float, limit: float) -> float:
    return -limit if value < -limit else limit if value > limit else value


class PositionLoop:
    """PID from position error [m] to voltage [V], clamped to ±limit, with conditional integration
    (the integrator stops while the output saturates in the error's direction)."""

    def __init__(self):
        self.reset()

    def reset(self):
        self.integral = 0.0
        self.last_error = None

    def voltage(self, error: float, dt: float, kp: float, ki: float, kd: float, limit: float) -> float:
        derivative = 0.0 if self.last_error is None or dt <= 0 else (error - self.last_error) / dt
        self.last_error = error
        unclamped = kp * error + ki * (self.integral + error * dt) + kd * derivative
        u = clamp(unclamped, limit)
        if u == unclamped or (unclamped > 0) != (error > 0):
            self.integral += error * dt
        self.saturated = u != unclamped
        return u


@register_block("position_feed")
class PositionFeed(PythonBlock):
    """Position-controlled radial feed: the blade reference moves from its start at `feed_speed`
    to `target_position` (after `start_delay`) and a PID loop turns the position error into the motor
    voltage, clamped to ±u_limit with conditional-integration anti-windup. No force control: the
    plain feed the force controllers are compared against. Gains: DESIGN.md's prototype PID."""

    VARIABLES = [
        parameter("feed_speed", 2e-3, "m/s", "speed of the position reference", min=0.0),
        parameter("target_position", 1.5e-3, "m", "final blade position (blade starts at 0; surface at 1 mm)"),
        parameter("start_delay", 0.0, "s", "time before the reference starts to move", min=0.0),
        parameter("kp", 1e5, "V/m", "proportional gain (DESIGN.md prototype)", min=0.0),
        parameter("ki", 1e6, "V/(m.s)", "integral gain (DESIGN.md prototype)", min=0.0),
        parameter("kd", 0.0, "V.s/m", "derivative gain", min=0.0),
        parameter("u_limit", 12.0, "V", "voltage limit (the motor's supply)", min=0.0),
        input_("x", "m", "measured blade position"),
        input_("f", "N", "measured contact force (recorded only)"),
        output("u", "V", "motor voltage command"),
        local("x_ref", "m", "blade position reference"),
        local("position_error", "m", "x_ref - x"),
    ]
    FEEDTHROUGH = {"u": ("x",)}

    def start(self, time):
        self.loop = PositionLoop()
        self._last_time = time

    def compute(self, time):
        v = self.values
        elapsed = max(0.0, time - self.start_time - v[self.i_start_delay])
        target = v[self.i_target_position]
        x_ref = min(target, v[self.i_feed_speed] * elapsed) if target >= 0 else max(
            target, -v[self.i_feed_speed] * elapsed)
        error = x_ref - v[self.i_x]
        dt = time - self._last_time
        self._last_time = time
        u = self.loop.voltage(error, dt, v[self.i_kp], v[self.i_ki], v[self.i_kd], v[self.i_u_limit])
        v[self.i_u] = u
        v[self.i_x_ref] = x_ref
        v[self.i_position_error] = error


@register_block("reference")
class ReferenceSource(PythonBlock):
    """The scenario's reference force profile as a signal (output `value`), see cosim.profiles."""

    VARIABLES = [output("value", "N", "reference force f_r")]

    def __init__(self, name: str, profile=None):
        super().__init__(name)
        self.profile = profile

    def compute(self, time):
        self.values[self.i_value] = self.profile(time)
