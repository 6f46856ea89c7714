"""Python blocks: components written in Python (control laws, signal sources) that the master steps
exactly like FMUs.

A block declares its variables once (:class:`VariableSpec` rows, like an FMU's variable table) and
keeps all their values in one list ``values`` of Python floats (arithmetic on them costs a fraction of
numpy scalars' and gives the same doubles); its code reads and writes that list through integer
indices fixed at construction, so a step builds no dict. A block is *sampled*: it computes
its outputs in :meth:`PythonBlock.compute` at its sample instants (a multiple of the macro step)
and holds them in between — the outputs are discrete-time signals, never extrapolated.

Blocks are found by name through :data:`BLOCKS` (``@register_block("name")``); the blocks of the
installed applications (entry points ``cosim.applications``) register themselves when first looked
up (:func:`find_block`).
"""

from __future__ import annotations

import math
import operator

import numpy as np

from .applications import Registry
from .descriptions import VariableSpec
from .slaves import Component

BLOCKS = Registry("block_name")  # name -> PythonBlock subclass
register_block = BLOCKS.register
find_block = BLOCKS.find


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

    @classmethod
    def declared_variables(cls) -> list[VariableSpec]:
        return cls.COMMON + cls.VARIABLES

    def __init__(self, name: str):
        self.name = name
        specs = self.declared_variables()
        self.variables = {spec.name: spec for spec in specs}
        self.index = {spec.name: k for k, spec in enumerate(specs)}
        self.values = [float(spec.start or 0.0) for spec in specs]
        self.feedthrough = dict(self.FEEDTHROUGH)
        self._start_values = list(self.values)
        for spec_name, k in self.index.items():
            setattr(self, f"i_{spec_name}", k)  # integer indices for the subclass's compute()

    # -- set-up --

    def bind(self, inputs, outputs, output_buffer, recorded, record_buffer):
        self.inputs, self.outputs = list(inputs), list(outputs)
        self.input_values = np.zeros(len(inputs))
        self._in_idx = [self.index[n] for n in inputs]
        self._out_idx = [self.index[n] for n in outputs]
        self._rec_idx = [self.index[n] for n in recorded]
        self._pick_outputs, self._pick_recorded = _picker(self._out_idx), _picker(self._rec_idx)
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
        self._take_inputs()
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
        self.output_values[:] = self._pick_outputs(self.values)

    def _take_inputs(self):
        values = self.values
        for k, value in zip(self._in_idx, self.input_values.tolist()):  # Python floats
            values[k] = value

    def evaluate(self, time):
        self._calls.value = self._mark_evaluate
        self._take_inputs()
        self._sample(time)

    def do_step(self, time, step):
        pass  # sampled blocks change only at their sample instants (evaluate)

    def read_outputs(self):
        pass

    def record(self):
        self.record_values[:] = self._pick_recorded(self.values)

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


def _picker(indices: list[int]):
    """values -> the tuple of values[k] for k in indices (operator.itemgetter: one C call)."""
    if len(indices) > 1:
        return operator.itemgetter(*indices)
    if indices:
        k = indices[0]
        return lambda values: (values[k],)
    return lambda values: ()


def clamp(value: float, limit: float) -> float:
    return -limit if value < -limit else limit if value > limit else value


class ProfileSource(PythonBlock):
    """The scenario's [reference] profile as a signal (output `value`, in the unit of the input it
    drives), see cosim.profiles."""

    VARIABLES = [output("value", "1", "the reference profile's value")]

    def __init__(self, name: str, profile=None):
        super().__init__(name)
        self.profile = profile

    def compute(self, time):
        self.values[self.i_value] = self.profile(time)
