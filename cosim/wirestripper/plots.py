"""The wire stripper's figures: contact force against the reference, blade position, motor voltage and
current, the force-tracking figure of the paper's Figs. 6-9, and the controller comparison. Columns
are found by the analysis's signals; each figure is a cosim.plots.Chart, drawn as a PNG or on an HTML page."""

from __future__ import annotations

import numpy as np

from ..analysis import signal_values
from ..plots import BLACK, Chart, Panel, Trace, line_chart

# file -> (quantity, unit, [(signal, label), ...])
RUN_FIGURES = {
    "force.png": ("contact force", "N", [("force", "contact force f"), ("force_reference", "reference f_r")]),
    "position.png": ("blade position", "m", [("blade_position", "blade position x"),
                                             ("position_reference", "reference x_ref"),
                                             ("position_command", "command x_d")]),
    "voltage.png": ("motor voltage", "V", [("voltage", "voltage command u")]),
    "current.png": ("motor current", "A", [("current", "armature current i")]),
}
PAPER_PAIR = ("rls_impedance", "general_impedance")


def tracking_chart(curves: dict, time, reference, title: str) -> Chart:
    """Force response against the reference (top) and the tracking error (bottom), paper Figs. 6-9."""
    top = Panel([Trace(time, reference, "reference f_r", color=BLACK, dashed=True, width=1.0)] if reference is not None
                else [], ylabel="contact force [N]", title=title, legend_columns=2)
    bottom = Panel(xlabel="time [s]", ylabel="error f − f_r [N]", legend_size=0)
    for label, force in curves.items():
        top.traces.append(Trace(time, force, label))
        if reference is not None:
            bottom.traces.append(Trace(time, force - reference, label, width=1.0))
    return Chart([top, bottom], size=(7.5, 5.2), share_x=True)


def run_charts(frame, signals: dict, title: str = "") -> dict[str, Chart]:
    charts = {}
    time = frame.index.to_numpy()
    for filename, (quantity, unit, lines) in RUN_FIGURES.items():
        curves = {label: values for signal, label in lines
                  if (values := signal_values(frame, signals, signal)) is not None}
        if curves:
            charts[filename] = line_chart(time, curves, quantity, unit, title)
    force, reference = signal_values(frame, signals, "force"), signal_values(frame, signals, "force_reference")
    if force is not None and reference is not None:
        charts["force_tracking.png"] = tracking_chart({"contact force f": force}, time, reference, title)
    return charts


def comparison_charts(frames: dict, signals: dict, title: str = "") -> dict[str, Chart]:
    """comparison_force.png (every controller) and rls_vs_general.png (the paper's pair), from the
    frames of each controller on the same cable."""
    if not frames:
        return {}
    time = max(frames.values(), key=len).index.to_numpy()
    curves, reference = {}, None
    for name, frame in frames.items():
        if len(frame) != len(time):
            continue  # a failed run: shorter; left out of the overlay
        force = signal_values(frame, signals, "force")
        phase = signal_values(frame, signals, "phase")
        if phase is not None:  # the error curve only where the force is controlled
            force = np.where(phase == 1.0, force, np.nan)
        curves[name] = force
        if reference is None:
            reference = signal_values(frame, signals, "force_reference")
    supervised = {k: v for k, v in curves.items() if k.endswith(" + supervisor")}
    curves = {k: v for k, v in curves.items() if k not in supervised}
    charts = {"comparison_force.png": tracking_chart(curves, time, reference,
                                                     title or "force tracking, every controller (nominal cable)")}
    if supervised:
        charts["comparison_force_supervisor.png"] = tracking_chart(
            supervised, time, reference, "force, every controller with the identification-based stop (nominal cable)")
    pair = {k: v for k, v in curves.items() if k in PAPER_PAIR}
    if len(pair) == 2:
        charts["rls_vs_general.png"] = tracking_chart(pair, time, reference,
                                                      "RLS impedance against general impedance (nominal cable)")
    return charts


def accuracy_figure(frame):
    """Accuracy (with its 95 % Wilson interval) against the thickness measurement's σ, one colour per
    controller: solid with the depth stop, dashed with the supervisor."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5), constrained_layout=True)
    controllers = list(dict.fromkeys(v.replace(" + supervisor", "") for v in frame.variant))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, controller in enumerate(controllers):
        for suffix, style in (("", "-"), (" + supervisor", "--")):
            rows = frame[frame.variant == controller + suffix].sort_values("sigma_um")
            if len(rows):
                ax.errorbar(rows.sigma_um * (1 + 0.02 * (k - len(controllers) / 2)), rows.accuracy_pct,
                            yerr=[rows.accuracy_pct - rows.ci95_low_pct, rows.ci95_high_pct - rows.accuracy_pct],
                            linestyle=style, marker="o", capsize=2, color=colours[k % len(colours)],
                            label=controller + suffix)
    ax.set_xscale("log")
    ax.set_xlabel("thickness measurement σ [µm]")
    ax.set_ylabel("accuracy [%] (95 % CI)")
    ax.set_ylim(-2, 102)
    ax.legend(fontsize=7, ncol=2)
    ax.set_title("accuracy against the thickness measurement's uncertainty: depth stop (solid), supervisor (dashed)")
    return fig
