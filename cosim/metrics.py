"""Metrics computed from result frames.

Columns are found by role, not by component name: the cable is the component whose model is
CablePlant, and so on (`roles` maps a role to the component's name in the scenario).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd


def _column(frame: pd.DataFrame, roles: dict[str, str], role: str, variable: str):
    name = roles.get(role)
    column = f"{name}.{variable}" if name else None
    return frame[column].to_numpy() if column in frame.columns else None


def compute(frame: pd.DataFrame, roles: dict[str, str]) -> dict[str, float]:
    """Summary metrics of one run (units in the key names' docs in the README)."""
    out: dict[str, float] = {}
    if len(frame) == 0:
        return out
    t = frame.index.to_numpy()
    force = _column(frame, roles, "cable", "f")
    if force is not None:
        out["peak_force_N"] = float(np.max(force))
        out["final_force_N"] = float(force[-1])
        contact = np.nonzero(force > 0)[0]
        out["first_contact_s"] = float(t[contact[0]]) if len(contact) else math.nan
    for variable, key in (("cut_depth", "cut_depth_m"), ("conductor_damage", "conductor_damage_m"),
                          ("residue", "residue_m"), ("stripped_length", "stripped_length_m")):
        values = _column(frame, roles, "cable", variable)
        if values is not None:
            out[key] = float(values[-1])
    position = _column(frame, roles, "gear", "x")
    if position is not None:
        out["max_blade_position_m"] = float(np.max(position))
    voltage = _column(frame, roles, "motor", "u")
    if voltage is not None:
        out["max_abs_voltage_V"] = float(np.max(np.abs(voltage)))
    reference = _column(frame, roles, "reference", "value")
    if force is not None and reference is not None and len(contact):
        # tracking quality from first contact on, where force control is possible at all
        error = force[contact[0]:] - reference[contact[0]:]
        dt = np.diff(t[contact[0]:], prepend=t[contact[0]])
        out["force_rmse_N"] = float(np.sqrt(np.mean(error ** 2)))
        out["force_max_error_N"] = float(np.max(np.abs(error)))
        out["force_iae_Ns"] = float(np.sum(np.abs(error) * dt))
    return out
