"""Figures of a run (PNG): contact force against the reference, blade position, motor voltage and
current. Columns are found by role, as in cosim.metrics."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, no display needed
import matplotlib.pyplot as plt  # noqa: E402

FIGURES = {
    "force.png": ("contact force", "N", [("cable", "f", "contact force f"), ("reference", "value", "reference f_r")]),
    "position.png": ("blade position", "mm", [("gear", "x", "blade position x"), ("controller", "x_ref", "reference x_ref"),
                                             ("controller", "x_d", "command x_d")]),
    "voltage.png": ("motor voltage", "V", [("motor", "u", "voltage command u")]),
    "current.png": ("motor current", "A", [("motor", "i", "armature current i")]),
}


def plot_run(frame, roles: dict[str, str], folder: Path, title: str = "") -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    time = frame.index.to_numpy()
    for filename, (quantity, unit, lines) in FIGURES.items():
        present = [(f"{roles[r]}.{v}", label) for r, v, label in lines
                   if r in roles and f"{roles[r]}.{v}" in frame.columns]
        if not present:
            continue
        fig, ax = plt.subplots(figsize=(7, 3.2), constrained_layout=True)
        scale = 1e3 if unit == "mm" else 1.0
        for column, label in present:
            ax.plot(time, frame[column].to_numpy() * scale, label=label, linewidth=1.2)
        ax.set_xlabel("time [s]")
        ax.set_ylabel(f"{quantity} [{unit}]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
        if title:
            ax.set_title(title, fontsize=9)
        path = folder / filename
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written
