"""Figures of a run (PNG): contact force against the reference, blade position, motor voltage and
current. Columns are found by role, as in cosim.metrics."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, no display needed
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

FIGURES = {
    "force.png": ("contact force", "N", [("cable", "f", "contact force f"), ("reference", "value", "reference f_r")]),
    "position.png": ("blade position", "mm", [("gear", "x", "blade position x"), ("controller", "x_ref", "reference x_ref"),
                                             ("controller", "x_d", "command x_d")]),
    "voltage.png": ("motor voltage", "V", [("motor", "u", "voltage command u")]),
    "current.png": ("motor current", "A", [("motor", "i", "armature current i")]),
}


def _force_and_reference(frame, roles):
    force = frame[f"{roles['cable']}.f"].to_numpy()
    ref_col = f"{roles['reference']}.value" if "reference" in roles else f"{roles.get('controller')}.f_ref"
    reference = frame[ref_col].to_numpy() if ref_col in frame.columns else None
    return force, reference


def _tracking_figure(curves: dict, time, reference, path: Path, title: str) -> Path:
    """Force response against the reference (top) and the tracking error (bottom), paper Figs. 6-9."""
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7.5, 5.2), sharex=True, constrained_layout=True)
    if reference is not None:
        top.plot(time, reference, "k--", linewidth=1.0, label="reference f_r")
    for label, force in curves.items():
        top.plot(time, force, linewidth=1.1, label=label)
        if reference is not None:
            bottom.plot(time, force - reference, linewidth=1.0, label=label)
    top.set_ylabel("contact force [N]")
    bottom.set_ylabel("error f − f_r [N]")
    bottom.set_xlabel("time [s]")
    for ax in (top, bottom):
        ax.grid(True, alpha=0.3)
    top.legend(loc="best", fontsize=7, ncol=2)
    top.set_title(title, fontsize=9)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_comparison(frames: dict, roles: dict[str, str], folder: Path, title: str = "") -> list[Path]:
    """comparison_force.png (every controller) and rls_vs_general.png (the paper's pair)."""
    folder.mkdir(parents=True, exist_ok=True)
    if not frames:
        return []
    time = next(iter(frames.values())).index.to_numpy()
    curves, reference = {}, None
    for name, frame in frames.items():
        if len(frame) != len(time):
            continue  # a failed run: shorter; left out of the overlay
        force, reference_k = _force_and_reference(frame, roles)
        phase_col = f"{roles.get('controller')}.phase"
        if phase_col in frame.columns:  # the error curve only where the force is controlled
            force = np.where(frame[phase_col].to_numpy() == 1.0, force, np.nan)
        curves[name] = force
        reference = reference if reference is not None else reference_k
    written = [_tracking_figure(curves, time, reference, folder / "comparison_force.png",
                                title or "force tracking, every controller (nominal cable)")]
    pair = {k: v for k, v in curves.items() if k in ("rls_impedance", "general_impedance")}
    if len(pair) == 2:
        written.append(_tracking_figure(pair, time, reference, folder / "rls_vs_general.png",
                                        "RLS impedance against general impedance (nominal cable)"))
    return written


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
    if "cable" in roles:
        force, reference = _force_and_reference(frame, roles)
        if reference is not None:
            written.append(_tracking_figure({"contact force f": force}, time, reference,
                                            folder / "force_tracking.png", title))
    return written
