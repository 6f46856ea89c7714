"""Figures, defined once and drawn twice: a :class:`Chart` (panels of traces, axis labels with units,
log axes, error bars, bands) says what a figure shows; :func:`draw` draws it with matplotlib (the
PNGs of reports and runs) and :func:`to_plotly` with plotly (the interactive HTML pages of
:mod:`cosim.html_report`). Applications define their figures as charts.

Matplotlib figures are :class:`~matplotlib.figure.Figure` objects with their own Agg canvas: no
pyplot state, and the global backend is never changed (a notebook keeps its inline figures)."""

from __future__ import annotations

import io
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

MAX_AXES = 6  # one axis per unit; more units than this share the last axis
MAX_BROWSER_POINTS = 20_000  # per trace on an HTML page: longer traces are reduced to a min/max envelope
GREY, BLACK = "#999999", "black"


@dataclass
class Trace:
    """One curve of a panel. `style`: "line", "dots" (markers only), "points" (markers joined by
    lines, with `error` as symmetric error bars) or "band" (the area between `low` and `high`);
    `labels`: a text shown at each point; `color` a CSS colour (None: the backend's cycle)."""

    x: np.ndarray
    y: np.ndarray | None = None
    label: str = ""
    style: str = "line"
    color: str | None = None
    dashed: bool = False
    width: float = 1.1  # [pt] line width
    error: np.ndarray | None = None
    low: np.ndarray | None = None
    high: np.ndarray | None = None
    labels: list[str] | None = None


@dataclass
class Panel:
    """One axis: its traces, the axis labels (units in brackets), log axes and an optional y range."""

    traces: list[Trace] = field(default_factory=list)
    xlabel: str = ""
    ylabel: str = ""
    title: str = ""
    xlog: bool = False
    ylog: bool = False
    ylim: tuple[float, float] | None = None
    legend_columns: int = 1
    legend_size: float = 7  # [pt]; 0: no legend


@dataclass
class Chart:
    """A figure: panels on a grid of `rows` x `columns` (filled row by row; empty cells left blank),
    `size` (width, height) [in] for matplotlib, x axes shared down a column with `share_x`."""

    panels: list[Panel]
    size: tuple[float, float] = (7.0, 3.2)
    rows: int | None = None  # default: one panel per row
    columns: int = 1
    share_x: bool = False
    title: str = ""

    @property
    def shape(self) -> tuple[int, int]:
        return (self.rows or -(-len(self.panels) // self.columns)), self.columns


def new_figure(width: float = 7.0, height: float = 3.2):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), constrained_layout=True)
    FigureCanvasAgg(fig)
    return fig


def length_scale(unit: str, values) -> tuple[float, str]:
    """(factor, unit) for readable axes: lengths in mm or µm."""
    if unit != "m":
        return 1.0, unit
    magnitude = np.abs(np.asarray(values, dtype=float))
    magnitude = magnitude[np.isfinite(magnitude)]
    largest = float(magnitude.max()) if len(magnitude) else 0.0
    if 0 < largest < 1e-6:
        return 1e9, "nm"
    if 0 < largest < 1e-3:
        return 1e6, "µm"
    if 0 < largest < 1.0:
        return 1e3, "mm"
    return 1.0, "m"


# ---- charts of recorded signals -----------------------------------------------------------------------


def signals_chart(frame, columns: list[str], units: dict[str, str], title: str = "") -> Chart:
    """The columns against time, one axis per unit (lengths shown in mm or µm)."""
    groups: dict[str, list[str]] = {}
    for column in columns:
        groups.setdefault(units.get(column, "1"), []).append(column)
    keys = list(groups)
    if len(keys) > MAX_AXES:  # the rest share the last axis
        merged = [c for key in keys[MAX_AXES - 1:] for c in groups[key]]
        groups = {**{key: groups[key] for key in keys[:MAX_AXES - 1]}, "mixed units": merged}
    time = frame.index.to_numpy()
    panels = []
    for unit, cols in groups.items():
        scale, shown = length_scale(unit, frame[cols].to_numpy()) if unit != "mixed units" else (1.0, unit)
        panels.append(Panel([Trace(time, frame[c].to_numpy(dtype=float) * scale, c) for c in cols],
                            ylabel=f"[{shown}]"))
    panels[-1].xlabel = "time [s]"
    panels[0].title = title
    return Chart(panels, size=(7.5, 1.2 + 1.9 * len(groups)), share_x=True)


def component_charts(frame, title: str = "") -> dict[str, Chart]:
    """'<component>.png' -> the recorded signals of that component (columns 'component.variable')."""
    units = frame.attrs.get("units", {})
    by_component: dict[str, list[str]] = {}
    for column in frame.columns:
        if pd.api.types.is_numeric_dtype(frame[column]):  # texts (String outputs) are not plotted
            by_component.setdefault(column.partition(".")[0], []).append(column)
    return {f"{name}.png": signals_chart(frame, columns, units, f"{title} — {name}" if title else name)
            for name, columns in by_component.items()}


def line_chart(time, curves: dict, quantity: str, unit: str, title: str = "") -> Chart:
    """One axis: label -> values against time."""
    values = [np.asarray(v, dtype=float) for v in curves.values()]
    scale, shown = length_scale(unit, np.concatenate(values) if values else [])
    traces = [Trace(time, y * scale, label, width=1.2) for label, y in zip(curves, values)]
    return Chart([Panel(traces, "time [s]", f"{quantity} [{shown}]", title, legend_size=8)])


# ---- matplotlib ---------------------------------------------------------------------------------------


def draw_panel(ax, panel: Panel):
    """Draw a panel onto matplotlib axes; returns the axes."""
    for trace in panel.traces:
        style = {"label": trace.label or None, **({"color": trace.color} if trace.color else {})}
        line = "--" if trace.dashed else "-"
        if trace.style == "band":
            ax.fill_between(trace.x, trace.low, trace.high, alpha=0.2, **style)
        elif trace.style == "dots":
            ax.plot(trace.x, trace.y, ".", markersize=4, **style)
        elif trace.style == "points":
            ax.errorbar(trace.x, trace.y, yerr=trace.error, fmt="o", linestyle=line, capsize=3, **style)
        else:
            ax.plot(trace.x, trace.y, linestyle=line, linewidth=trace.width, **style)
        for xi, yi, text in zip(trace.x, trace.y, trace.labels) if trace.labels else ():
            ax.annotate(text, (xi, yi), textcoords="offset points", xytext=(0, 6), ha="center", fontsize=7)
    if panel.xlog:
        ax.set_xscale("log")
    if panel.ylog:
        ax.set_yscale("log")
    if panel.ylim is not None:
        ax.set_ylim(*panel.ylim)
    if panel.xlabel:
        ax.set_xlabel(panel.xlabel)
    ax.set_ylabel(panel.ylabel)
    if panel.title:
        ax.set_title(panel.title, fontsize=9)
    ax.grid(True, alpha=0.3)
    if panel.legend_size and any(t.label for t in panel.traces):
        ax.legend(loc="best", fontsize=panel.legend_size, ncol=panel.legend_columns)
    return ax


def draw(chart: Chart, axes=None):
    """The chart as a matplotlib Figure (its own Agg canvas), or onto `axes` (a grid of matplotlib
    axes, e.g. a notebook's pyplot figure) when given; returns the figure."""
    if axes is None:
        rows, columns = chart.shape
        axes = new_figure(*chart.size).subplots(rows, columns, sharex="col" if chart.share_x else False,
                                                squeeze=False)
    axes = np.asarray(axes).ravel()
    for k, ax in enumerate(axes):
        if k < len(chart.panels):
            draw_panel(ax, chart.panels[k])
        else:
            ax.set_axis_off()
    if chart.title:
        axes[0].figure.suptitle(chart.title, fontsize=11)
    return axes[0].figure


def draw_all(charts: dict) -> dict:
    """File name -> Chart drawn: file name -> Figure."""
    return {name: draw(chart) for name, chart in charts.items()}


# ---- plotly -------------------------------------------------------------------------------------------

# matplotlib's default colour cycle (tab10): a curve has the same colour on the page as in the PNG
COLOURS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22",
           "#17becf"]


def envelope(y, max_points: int) -> np.ndarray:
    """Indices of at most `max_points` samples of `y` that keep its peaks: `y` cut into max_points/2
    bins of equal length (± 1 sample), of each bin the sample of its minimum and that of its maximum,
    in order. A bin of NaNs only keeps its first (a gap stays a gap)."""
    y = np.asarray(y, dtype=float)
    n = len(y)
    if n <= max_points:
        return np.arange(n)
    bins = max(max_points // 2, 1)
    size, longer = divmod(n, bins)  # the first `longer` bins have one sample more
    split = longer * (size + 1)
    kept = []
    for offset, cells in ((0, y[:split].reshape(longer, size + 1)), (split, y[split:].reshape(bins - longer, size))):
        missing = np.isnan(cells)
        start = offset + np.arange(len(cells)) * cells.shape[1]
        kept += [start + np.where(missing, np.inf, cells).argmin(axis=1),
                 start + np.where(missing, -np.inf, cells).argmax(axis=1)]
    return np.unique(np.concatenate(kept))


def _rgba(colour: str, alpha: float) -> str:
    from matplotlib.colors import to_rgba

    r, g, b, _ = to_rgba(colour)
    return f"rgba({round(255 * r)}, {round(255 * g)}, {round(255 * b)}, {alpha})"


def _plotly_trace(trace: Trace, colour: str, legend: str, show_legend: bool, max_points: int, notes: list):
    import plotly.graph_objects as go

    x, y = np.asarray(trace.x, dtype=float), None if trace.y is None else np.asarray(trace.y, dtype=float)
    common = dict(name=trace.label, legend=legend, showlegend=show_legend and bool(trace.label))
    if trace.style == "band":
        return go.Scatter(x=np.concatenate([x, x[::-1]]), y=np.concatenate([trace.high, trace.low[::-1]]),
                          fill="toself", fillcolor=_rgba(colour, 0.2), mode="lines", line=dict(width=0),
                          hoverinfo="skip", **common)
    if len(y) > max_points:  # the browser gets a min/max envelope; the peaks survive
        kept = envelope(y, max_points)
        notes.append(f"{trace.label or 'a trace'}: {len(y):,} samples shown as {len(kept):,} (the minimum and "
                     f"maximum of each of {max_points // 2:,} intervals)")
        x, y = x[kept], y[kept]
    dash = "dash" if trace.dashed else "solid"
    if trace.style == "dots":
        return go.Scatter(x=x, y=y, mode="markers", marker=dict(color=colour, size=5), **common)
    if trace.style == "points":
        error = None if trace.error is None else dict(type="data", array=np.asarray(trace.error, dtype=float))
        return go.Scatter(x=x, y=y, mode="lines+markers" + ("+text" if trace.labels else ""), text=trace.labels,
                          textposition="top center", error_y=error, line=dict(color=colour, dash=dash),
                          marker=dict(color=colour, size=7), **common)
    return go.Scatter(x=x, y=y, mode="lines", line=dict(color=colour, width=trace.width * 1.2, dash=dash), **common)


def to_plotly(chart: Chart, max_points: int = MAX_BROWSER_POINTS):
    """(plotly Figure, notes): the chart for a browser, each trace of more than `max_points` samples
    reduced to its min/max envelope (:func:`envelope`), which the notes say; a legend per panel."""
    from plotly.subplots import make_subplots

    rows, columns = chart.shape
    titles = [p.title for p in chart.panels] + [""] * (rows * columns - len(chart.panels))
    fig = make_subplots(rows=rows, cols=columns, shared_xaxes=chart.share_x, subplot_titles=titles,
                        vertical_spacing=min(0.12, 0.3 / rows) if rows > 1 else 0.1, horizontal_spacing=0.1)
    notes: list[str] = []
    for k, panel in enumerate(chart.panels):
        row, column = k // columns + 1, k % columns + 1
        legend = "legend" if k == 0 else f"legend{k + 1}"
        cycle = {"band": 0, "line": 0}  # matplotlib cycles lines and filled areas apart
        for trace in panel.traces:
            key = "band" if trace.style == "band" else "line"
            colour = trace.color or COLOURS[cycle[key] % len(COLOURS)]
            cycle[key] += trace.color is None  # an explicit colour does not advance the cycle
            fig.add_trace(_plotly_trace(trace, colour, legend, bool(panel.legend_size), max_points, notes),
                          row=row, col=column)
        log = {True: "log", False: "linear"}
        fig.update_xaxes(title_text=panel.xlabel, type=log[panel.xlog], showgrid=True, row=row, col=column)
        y_range = panel.ylim if panel.ylim is None or not panel.ylog else [float(np.log10(v)) for v in panel.ylim]
        fig.update_yaxes(title_text=panel.ylabel, type=log[panel.ylog], showgrid=True, range=y_range, row=row,
                         col=column)
        axes = fig.get_subplot(row, column)
        fig.update_layout({legend: dict(x=axes.xaxis.domain[1], y=axes.yaxis.domain[1], xanchor="right",
                                        yanchor="top", bgcolor="rgba(255,255,255,0.7)", font=dict(size=10))})
    fig.update_layout(title=dict(text=chart.title) if chart.title else None, template="plotly_white",
                      height=max(320, int(110 * chart.size[1])), margin=dict(l=70, r=20, t=60, b=50),
                      font=dict(size=12))
    fig.update_annotations(font_size=12)  # the panels' titles
    return fig, notes


# ---- files --------------------------------------------------------------------------------------------


def save(figures: dict, folder: Path, dpi: int = 110) -> list[Path]:
    """Write file name -> Figure into `folder`; returns the paths."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for name, fig in figures.items():
        path = folder / name
        fig.savefig(path, dpi=dpi)
        written.append(path)
    return written


def png_bytes(fig, dpi: int = 90) -> bytes:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi)
    return buffer.getvalue()
