"""Analyses: the metrics and figures of a run, chosen by the scenario's ``[analysis]`` table.

An analysis declares the *signals* it reads by name (each a 'component.variable' of the scenario,
with defaults the application knows), computes metrics from a run's frame and defines its figures
as :class:`cosim.plots.Chart` objects, drawn on matplotlib :class:`~matplotlib.figure.Figure`
objects (never through pyplot, so the global backend is never touched) or on an HTML page. A scenario without ``[analysis]`` gets :class:`GenericAnalysis`:
per-output statistics and one figure per component of its recorded signals. Applications
register their own (``@register_analysis("name")``)::

    [analysis]
    kind = "generic"
    # signals = { name = "component.variable", ... }   # the signals a kind reads; defaults apply
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from .applications import Registry

ANALYSES = Registry("kind")  # name -> Analysis subclass
register_analysis = ANALYSES.register
find_analysis = ANALYSES.find


def signal_values(frame, signals: dict, signal: str):
    """The values of a signal ('name' -> 'component.variable' in `signals`) in a run's frame, or None
    when the scenario has no such signal or does not record it."""
    column = signals.get(signal)
    return frame[column].to_numpy() if column is not None and column in frame.columns else None


def analysis_of(structure) -> "Analysis":
    """The analysis a system structure's [analysis] table chose, for that structure."""
    cls, _ = find_analysis(structure.analysis.kind)
    return (cls or GenericAnalysis)(structure)


def recorded_analysis(recorded: dict) -> "Analysis":
    """The analysis of a run read back, from what its metadata recorded ({"kind", "signals"}): enough
    for its charts, not its metrics (which the metadata holds)."""
    cls, _ = find_analysis(recorded.get("kind"))
    return (cls or GenericAnalysis)(None, recorded.get("signals", {}))


@dataclass(frozen=True)
class Signal:
    """A signal an analysis reads: what it is, the 'component.variable' names it is found under when
    the scenario does not say (the first one the scenario has), and whether it must exist."""

    description: str
    defaults: tuple[str, ...] = ()
    required: bool = False


class Analysis:
    """Base class: metrics and figures of one run of a system structure."""

    kind = "analysis"
    SIGNALS: dict[str, Signal] = {}
    KEY_METRICS: tuple[str, ...] = ()  # the metrics a sweep report's overview shows first
    OUTCOME: str | None = None  # a metric that is 1 for a successful run, 0 else: reported as a rate

    def __init__(self, structure, signals: dict | None = None):
        """`structure`: the system structure of the runs; None for a run read back from its folder,
        whose charts need only the `signals` its metadata recorded."""
        self.structure = structure
        self.signals: dict[str, str] = dict(structure.analysis.signals if structure is not None else signals or {})

    def metrics(self, frame, fired_events=()) -> dict:
        """Metrics of a run's frame; `fired_events`: the run's condition events that fired (the dicts
        of Execution.fired_log), whose times only the run knows."""
        raise NotImplementedError

    def charts(self, frame, title: str = "") -> dict:
        """File name -> cosim.plots.Chart: the run's figures, drawn by `figures` or on an HTML page."""
        raise NotImplementedError

    def figures(self, frame, title: str = "") -> dict:
        """File name -> matplotlib Figure of each chart."""
        from .plots import draw_all

        return draw_all(self.charts(frame, title))


SUFFIX_UNITS = [("_m_per_min", "m/min"), ("_pct", "%"), ("_Ns", "N.s"), ("_N", "N"), ("_V", "V"), ("_s", "s"),
                ("_m", "m")]
STATISTICS = ("final", "min", "max", "mean")


def unit_of_metric(metric: str, variable_units: dict | None = None) -> str:
    """The unit of a metric: a generic statistic 'component.variable:stat' has its variable's unit;
    a named metric carries its unit as a suffix (peak_N, overshoot_pct, settling_time_s)."""
    column, sep, stat = metric.rpartition(":")
    if sep and stat in STATISTICS:
        return (variable_units or {}).get(column, "1")
    for suffix, unit in SUFFIX_UNITS:
        if metric.endswith(suffix):
            return unit
    return "1"


@register_analysis("generic")
class GenericAnalysis(Analysis):
    """For any scenario: the final value, minimum, maximum and mean of every recorded output
    ('component.variable:final', ...), and one figure per component of its recorded variables, an
    axis per unit."""

    KEY_METRICS = ()

    def recorded_outputs(self, frame) -> list[str]:
        outputs = []
        for column in frame.columns:
            name, _, var = column.partition(".")
            comp = self.structure.components.get(name)
            if comp is not None and var in comp.variables and comp.variables[var].causality == "output":
                outputs.append(column)
        return outputs

    def metrics(self, frame, fired_events=()) -> dict:
        out: dict[str, float] = {}
        if len(frame) == 0:
            return out
        for column in self.recorded_outputs(frame):
            if not pd.api.types.is_numeric_dtype(frame[column]):  # a String output has no statistics
                continue
            values = frame[column].to_numpy(dtype=float)
            finite = values[np.isfinite(values)]
            out[f"{column}:final"] = float(values[-1])
            out[f"{column}:min"] = float(finite.min()) if len(finite) else math.nan
            out[f"{column}:max"] = float(finite.max()) if len(finite) else math.nan
            out[f"{column}:mean"] = float(finite.mean()) if len(finite) else math.nan
        return out

    def charts(self, frame, title: str = "") -> dict:
        from .plots import component_charts

        return component_charts(frame, title)
