"""The wire stripper's analysis (``[analysis] kind = "wire_stripper"``): the stripping metrics of
:mod:`cosim.wirestripper.metrics` and the figures of :mod:`cosim.wirestripper.plots`, reading the
signals below. Each signal defaults to the name the project's scenarios use (components motor,
gear, cable, controller, reference); a scenario that names its components otherwise says where
they are::

    [analysis]
    kind = "wire_stripper"
    signals = { force = "knife.f", blade_position = "drive.x" }
"""

from __future__ import annotations

from ..analysis import Analysis, Signal, register_analysis
from . import metrics as _metrics
from .plots import run_charts

SIGNALS = {
    "force": Signal("contact force on the blade [N]", ("cable.f",), required=True),
    "force_reference": Signal("reference force f_r [N]", ("reference.value", "controller.f_ref")),
    "phase": Signal("the controller's phase: 0 approach, 1 force control, 2 hold, 3 retract", ("controller.phase",)),
    "blade_position": Signal("true blade position [m]", ("gear.x",)),
    "position_reference": Signal("the controller's position reference [m]", ("controller.x_ref",)),
    "position_command": Signal("the inner position loop's command [m]", ("controller.x_d",)),
    "voltage": Signal("motor voltage [V]", ("motor.u",)),
    "current": Signal("armature current [A]", ("motor.i",)),
    "cut_depth": Signal("depth of the cut groove [m]", ("cable.cut_depth",)),
    "conductor_damage": Signal("the blade's penetration into the conductor [m]", ("cable.conductor_damage",)),
    "residue": Signal("insulation left under the blade [m]", ("cable.residue",)),
    "residue_max": Signal("the largest residue around the ring [m]", ("cable.residue_max",)),
    "residue_mean": Signal("the mean residue around the ring [m]", ("cable.residue_mean",)),
    "cut_through_fraction": Signal("the share of the ring's angle cut through", ("cable.cut_through_fraction",)),
    "engaged_length": Signal("length of the edge pressing the insulation [m]", ("cable.engaged_length",)),
    "worst_dent_angle": Signal("angle of the worst-dented strand's crown [rad]", ("cable.worst_dent_angle",)),
    "strip_state": Signal("the strip: 0 not pulled, 1 coming off, 2 stripped, 3 failed", ("cable.strip_state",)),
    "stripped_length": Signal("axially stripped length [m]", ("cable.stripped_length",)),
    "stiffness_estimate": Signal("the controller's identified stiffness k̂_env [N/m]", ("controller.k_env_estimate",)),
    "contact_stiffness": Signal("the cable's true contact stiffness [N/m]", ("cable.contact_stiffness",)),
    "stiffness_scale": Signal("the cable's stiffness multiplier: events on it are stiffness jumps",
                              ("cable.stiffness_scale",)),
    "cutting": Signal("the cable's cutting switch (a parameter)", ("cable.cutting",)),
    "rotation_speed": Signal("the head's rotation speed: an operation strips when it is > 0 at some time",
                             ("cable.rotation_speed",)),
    "stripping": Signal("the stripper's pull (a parameter): an operation strips when it is on at some time",
                        ("cable.stripping",)),
}


@register_analysis("wire_stripper")
class StrippingAnalysis(Analysis):
    """Force tracking, the cut, conductor damage, the strip and the stability score of one run."""

    SIGNALS = SIGNALS
    KEY_METRICS = ("success", "force_rmse_N", "conductor_damage_m", "efficiency_m_per_min")
    OUTCOME = "success"

    def context(self, fired_events=()) -> dict:
        """What the frame alone does not carry: the stiffness-jump times and whether the run is a
        stripping operation (cutting on and the blade rotating at some time), from the structure and
        the condition events that fired (their times are the run's)."""
        structure, signals = self.structure, self.signals
        jump_times = []
        if "stiffness_scale" in signals:
            jump_times = [t for t, _ in structure.value_changes(signals["stiffness_scale"]) if t == t]
            jump_times += [e["applied_s"] for e in fired_events
                           if e.get("set") == signals["stiffness_scale"] and e.get("applied_s") is not None]
            jump_times = sorted(set(jump_times))
        stripping = None  # success and efficiency mean something only for an operation that cuts and strips
        if "cutting" in signals:
            cutting = bool(structure.start_value(signals["cutting"]))
            rotation = []
            if "rotation_speed" in signals:
                ref = signals["rotation_speed"]
                rotation = [structure.start_value(ref) or 0.0] + [v for _, v in structure.value_changes(ref)]
            pulled = []
            if "stripping" in signals:
                ref = signals["stripping"]
                pulled = [structure.start_value(ref) or False] + [v for _, v in structure.value_changes(ref)]
            stripping = cutting and (any(r > 0 for r in rotation) or any(bool(p) for p in pulled))
        return {"jump_times": jump_times, "cutting": stripping}

    def metrics(self, frame, fired_events=()) -> dict:
        return _metrics.compute(frame, self.signals, **self.context(fired_events))

    def charts(self, frame, title: str = "") -> dict:
        return run_charts(frame, self.signals, title)
