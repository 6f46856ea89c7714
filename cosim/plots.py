"""Figures on matplotlib :class:`~matplotlib.figure.Figure` objects with their own Agg canvas: no
pyplot state, and the global backend is never changed (a notebook keeps its inline figures).
Applications draw their figures with these helpers."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pandas as pd

MAX_AXES = 6  # one axis per unit; more units than this share the last axis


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


def signals_figure(frame, columns: list[str], units: dict[str, str], title: str = ""):
    """The columns against time, one axis per unit (lengths shown in mm or µm)."""
    groups: dict[str, list[str]] = {}
    for column in columns:
        groups.setdefault(units.get(column, "1"), []).append(column)
    keys = list(groups)
    if len(keys) > MAX_AXES:  # the rest share the last axis
        merged = [c for key in keys[MAX_AXES - 1:] for c in groups[key]]
        groups = {**{key: groups[key] for key in keys[:MAX_AXES - 1]}, "mixed units": merged}
    fig = new_figure(7.5, 1.2 + 1.9 * len(groups))
    axes = np.atleast_1d(fig.subplots(len(groups), 1, sharex=True, squeeze=False)[:, 0])
    time = frame.index.to_numpy()
    for ax, (unit, cols) in zip(axes, groups.items()):
        scale, shown = length_scale(unit, frame[cols].to_numpy()) if unit != "mixed units" else (1.0, unit)
        for column in cols:
            ax.plot(time, frame[column].to_numpy(dtype=float) * scale, linewidth=1.1, label=column)
        ax.set_ylabel(f"[{shown}]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=7)
    axes[-1].set_xlabel("time [s]")
    if title:
        axes[0].set_title(title, fontsize=9)
    return fig


def component_figures(frame, title: str = "") -> dict:
    """'<component>.png' -> the recorded signals of that component (columns 'component.variable')."""
    units = frame.attrs.get("units", {})
    by_component: dict[str, list[str]] = {}
    for column in frame.columns:
        if pd.api.types.is_numeric_dtype(frame[column]):  # texts (String outputs) are not plotted
            by_component.setdefault(column.partition(".")[0], []).append(column)
    return {f"{name}.png": signals_figure(frame, columns, units, f"{title} — {name}" if title else name)
            for name, columns in by_component.items()}


def line_figure(time, curves: dict, quantity: str, unit: str, title: str = ""):
    """One axis: label -> values against time."""
    fig = new_figure()
    ax = fig.add_subplot()
    values = [np.asarray(v, dtype=float) for v in curves.values()]
    scale, shown = length_scale(unit, np.concatenate(values) if values else [])
    for label, y in zip(curves, values):
        ax.plot(time, y * scale, label=label, linewidth=1.2)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(f"{quantity} [{shown}]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    if title:
        ax.set_title(title, fontsize=9)
    return fig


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
