"""The wire stripper's metrics, computed from a run's frame.

Columns are found by signal, not by component name: `signals` maps the signals of
:class:`cosim.wirestripper.analysis.StrippingAnalysis` (force, force_reference, phase, residue, ...) to
the scenario's 'component.variable' columns. Force-tracking metrics are taken over the
*force-control phase* (phase == 1 when the controller reports phases, else from first contact on).
Key names carry their unit.

| metric | definition |
|---|---|
| rise_time_s | from the start of force control (first contact) until abs(f − f_r) first falls within 5 % of f_r: the contact rise |
| force_rmse_N | RMS of f − f_r over the force-control phase *after the contact rise* and outside the window of JUMP_WINDOW s after each stiffness jump: what the controller holds (nan when the force never reaches its reference: a cut at a force the layer cannot carry) |
| force_rmse_phase_N, force_max_error_N, force_iae_Ns | RMS, max and integral of abs(f − f_r) over the whole force-control phase (the rise and the jumps included) |
| jump_rmse_N, jump_peak_force_N | RMS of f − f_r within the window after the (last) jump, and the peak force there: the plant's own spike, reported on its own |
| contact_overshoot_pct | the largest f − f_r after the contact rise and before any jump, % of f_r |
| steady_state_error_N / _pct | mean f − f_r over the last `steady_window` s of the force-control phase (% of f_r) |
| overshoot_after_jump_pct | after a stiffness jump: the largest abs(f − f_r) once the force has first come back to f_r (the jump's own spike is physics, not overshoot), % of f_r |
| settling_time_2pct_s, _5pct_s | time from the jump until abs(f − f_r) stays within 2 % / 5 % of f_r |
| stiffness_error_pct | abs(k̂_env − k_true)/k_true at the end, k_true the cable's contact_stiffness output |
| stiffness_convergence_s | time from the jump (or contact) until k̂_env stays within 5 % of k_true |
| stability_score | 10 / (1 + σ_e / (0.02 mean f_r)), σ_e the standard deviation of f − f_r over the force-control phase once the force has reached its reference (after contact and after each jump: from the first time abs(f − f_r) ≤ 5 % f_r, at least 0.2 s later): 10 for a steady force, 5 for a 2 % ripple |
| cut_force_ripple_N | standard deviation of the force while the cut advances (the cut depth grew since the last sample): mostly the material's (its unevenness); where the cable reports the edge's engaged length, of the force scaled to the mean engaged length (the cut runs over the chord, which grows with the depth: that growth is no ripple) |
| cut_force_jitter_N | standard deviation of the force's change from one sample to the next while the cut advances: what a chattering controller adds (the material's unevenness is slow) |
| voltage_reversals_per_s | jumps of the voltage from one extreme to the other (within 10 % of the largest abs(u) in force control, of either sign) per second of force control: chatter |
| conductor_damage_m, residue_m, stripped_length_m | the cable's outputs at the end: the worst strand's dent, the residue at the blade's angle, the length the pull stripped |
| residue_max_m, residue_mean_m, cut_through_fraction | the ring at the end: its largest and mean residue, the share of its angle cut through (residue ≤ residue_tolerance) |
| worst_dent_angle_rad | where around the cable the worst-dented strand's crown is (the cable's frame) |
| strip_state | the strip at the end: 0 not pulled, 1 coming off, 2 stripped, 3 failed (the ligament held) |
| strip_time_s | how long the pull ran (the insulation coming off) |
| operation_time_s | until the blade is back within 0.1 mm of its start after the release, else the run's length |
| efficiency_m_per_min | stripped_length / operation_time |
| success | cut through all around (the ring's largest residue ≤ residue_tolerance, else the residue at the blade's angle where the cable reports no ring), the worst strand's dent ≤ damage_tolerance, and stripped (strip_state 2, else stripped_length > 0) (only for an operation that cuts and strips: cutting on and the head turned or the pull switched on at some time; so is efficiency) |
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from ..analysis import signal_values

RESIDUE_TOLERANCE = 50e-6  # [m] the cut counts as through (CablePlant.residue_tolerance)
# [m] a crown's permanent dent of 10 um (a 0.33 mm mark on a 2.78 mm strand): the damage limit (judgement;
# a strand nicked deeper is the conductor damage the stripping standards' visual checks reject)
DAMAGE_TOLERANCE = 10e-6
SETTLE_EXCLUSION = 0.2  # [s] left out of the stability score after contact and after each jump
JUMP_WINDOW = 0.3  # [s] after a stiffness jump: the plant's spike and the controller's recovery, reported apart
RISE_BAND = 0.05  # the contact rise ends when abs(f − f_r) first falls within this share of f_r
STEADY_WINDOW = 0.5  # [s]


def _settling_time(t, error, band, start_index) -> float:
    """Time from t[start_index] until abs(error) stays within band to the end; nan if never."""
    outside = np.nonzero(np.abs(error[start_index:]) > band)[0]
    if len(outside) == 0:
        return 0.0
    last = start_index + outside[-1]
    if last + 1 >= len(t):
        return math.nan
    return float(t[last + 1] - t[start_index])


def compute(frame: pd.DataFrame, signals: dict[str, str], jump_times=(), cutting: bool | None = None,
            residue_tolerance: float = RESIDUE_TOLERANCE, damage_tolerance: float = DAMAGE_TOLERANCE) -> dict:
    """Metrics of one run; `jump_times` are the times of stiffness changes (scenario events);
    `cutting`: the run is a stripping operation (success and efficiency are defined)."""
    out: dict[str, float] = {}
    if len(frame) == 0:
        return out
    t = frame.index.to_numpy()
    force = signal_values(frame, signals, "force")
    reference = signal_values(frame, signals, "force_reference")
    phase = signal_values(frame, signals, "phase")
    if force is not None:
        out["peak_force_N"] = float(np.max(force))
        contact = np.nonzero(force > 0)[0]
        out["first_contact_s"] = float(t[contact[0]]) if len(contact) else math.nan
    for signal, key in (("cut_depth", "cut_depth_m"), ("conductor_damage", "conductor_damage_m"),
                        ("residue", "residue_m"), ("stripped_length", "stripped_length_m"),
                        ("residue_max", "residue_max_m"), ("residue_mean", "residue_mean_m"),
                        ("cut_through_fraction", "cut_through_fraction"), ("worst_dent_angle", "worst_dent_angle_rad"),
                        ("strip_state", "strip_state")):
        values = signal_values(frame, signals, signal)
        if values is not None:
            out[key] = float(values[-1])
    position = signal_values(frame, signals, "blade_position")
    if position is not None:
        out["max_blade_position_m"] = float(np.max(position))
    voltage = signal_values(frame, signals, "voltage")
    if voltage is not None:
        out["max_abs_voltage_V"] = float(np.max(np.abs(voltage)))
        out["saturated_fraction"] = float(np.mean(np.abs(voltage) >= 0.999 * np.max(np.abs(voltage)))) if np.max(
            np.abs(voltage)) > 0 else 0.0

    if force is not None and reference is not None:
        if phase is not None:
            mask = phase == 1.0
        else:
            mask = np.zeros(len(t), dtype=bool)
            if len(contact):
                mask[contact[0]:] = True
        if mask.any():
            out.update(_tracking(t, force, reference, mask, jump_times))

    stiffness = signal_values(frame, signals, "stiffness_estimate")
    true_stiffness = signal_values(frame, signals, "contact_stiffness")
    if stiffness is not None and true_stiffness is not None and true_stiffness[-1] > 0:
        out["stiffness_error_pct"] = float(100 * abs(stiffness[-1] - true_stiffness[-1]) / true_stiffness[-1])
        starts = [tj for tj in jump_times if tj <= t[-1]] or ([out.get("first_contact_s")] if force is not None else [])
        if starts and not math.isnan(starts[-1]):
            i0 = int(np.searchsorted(t, starts[-1]))
            rel = np.abs(stiffness - true_stiffness) / np.maximum(true_stiffness, 1e-30)
            out["stiffness_convergence_s"] = _settling_time(t, rel, 0.05, i0)

    cut = signal_values(frame, signals, "cut_depth")
    if cut is not None and force is not None:
        advancing = np.diff(cut, prepend=cut[0]) > 0
        if advancing.sum() > 2:
            engaged = signal_values(frame, signals, "engaged_length")
            cut_force = force[advancing]
            if engaged is not None and np.all(engaged[advancing] > 0):
                cut_force = cut_force * np.mean(engaged[advancing]) / engaged[advancing]
            out["cut_force_ripple_N"] = float(np.std(cut_force))
            out["cut_force_jitter_N"] = float(np.std(np.diff(force)[advancing[1:]]))
    if voltage is not None and phase is not None and np.any(phase == 1.0):
        u = voltage[phase == 1.0]
        extreme = 0.9 * float(np.max(np.abs(u)))  # of force control's own range (not the retract's)
        sides = np.sign(u[np.abs(u) >= extreme]) if extreme > 0 else np.zeros(0)
        duration = max(float(np.sum(phase == 1.0)) * float(np.median(np.diff(t))), 1e-12)
        out["voltage_reversals_per_s"] = float(np.count_nonzero(np.diff(sides) != 0)) / duration
    if position is not None:
        operation_end = t[-1]
        if phase is not None and np.any(phase == 3.0):  # the release: the screw reverses
            i_release = int(np.argmax(phase == 3.0))
            back = np.nonzero(np.abs(position[i_release:] - position[0]) < 1e-4)[0]
            if len(back):
                operation_end = t[i_release + back[0]]
        out["operation_time_s"] = float(operation_end - t[0])
        if cutting and "stripped_length_m" in out and out["operation_time_s"] > 0:
            out["efficiency_m_per_min"] = 60.0 * out["stripped_length_m"] / out["operation_time_s"]
    strip_state = signal_values(frame, signals, "strip_state")
    if strip_state is not None and len(t) > 1:
        out["strip_time_s"] = float(np.sum(strip_state[:-1] == 1) * np.median(np.diff(t)))
    residue_key = "residue_max_m" if "residue_max_m" in out else "residue_m"
    if cutting and residue_key in out and "conductor_damage_m" in out:
        stripped = out["strip_state"] == 2 if "strip_state" in out else out.get("stripped_length_m", 0.0) > 0
        out["success"] = float(out[residue_key] <= residue_tolerance and out["conductor_damage_m"] <= damage_tolerance
                               and stripped)
    return out


def _tracking(t, force, reference, mask, jump_times) -> dict:
    out = {}
    idx = np.nonzero(mask)[0]
    error = force - reference
    e = error[idx]
    dt = np.diff(t, prepend=t[0])
    out["force_rmse_phase_N"] = float(np.sqrt(np.mean(e ** 2)))
    out["force_max_error_N"] = float(np.max(np.abs(e)))
    # the contact rise, and the windows after the jumps, apart from what the controller holds
    inside = np.nonzero(np.abs(e) <= RISE_BAND * np.abs(reference[idx]))[0]
    jumps_inside = [tj for tj in jump_times if t[idx[0]] < tj <= t[idx[-1]]]
    if len(inside):
        i_rise = idx[inside[0]]
        out["rise_time_s"] = float(t[i_rise] - t[idx[0]])
        held = mask & (t >= t[i_rise])
        for tj in jumps_inside:
            held &= ~((t >= tj) & (t < tj + JUMP_WINDOW))
        if held.any():
            out["force_rmse_N"] = float(np.sqrt(np.mean(error[held] ** 2)))
        before_jump = mask & (t >= t[i_rise]) & (t < (jumps_inside[0] if jumps_inside else math.inf))
        f_ref_rise = max(float(np.mean(np.abs(reference[before_jump]))), 1e-9) if before_jump.any() else 1.0
        if before_jump.any():
            out["contact_overshoot_pct"] = float(100 * max(0.0, float(np.max(error[before_jump]))) / f_ref_rise)
    else:
        out["rise_time_s"] = math.nan
        out["force_rmse_N"] = math.nan
    out["force_iae_Ns"] = float(np.sum(np.abs(e) * dt[idx]))
    t_end = t[idx[-1]]
    steady = idx[t[idx] >= t_end - STEADY_WINDOW]
    f_ref_steady = float(np.mean(np.abs(reference[steady]))) or 1.0
    out["steady_state_error_N"] = float(np.mean(error[steady]))
    out["steady_state_error_pct"] = 100 * out["steady_state_error_N"] / f_ref_steady
    # stability: the force ripple about its mean error once the force has reached its reference,
    # i.e. without the transients after contact and after each jump (until abs(error) first falls
    # within 5 % of f_r, and at least SETTLE_EXCLUSION)
    keep = mask.copy()
    band = 0.05 * np.abs(reference)
    for t_start in [t[idx[0]]] + [tj for tj in jump_times if t[idx[0]] < tj <= t[idx[-1]]]:
        i0 = int(np.searchsorted(t, t_start))
        inside = np.nonzero(np.abs(error[i0:]) <= band[i0:])[0]
        t_enter = t[i0 + inside[0]] if len(inside) else math.inf
        keep &= ~((t >= t_start) & (t < max(t_enter, t_start + SETTLE_EXCLUSION)))
    if keep.sum() > 2:
        sigma = float(np.std(error[keep]))
        scale = 0.02 * max(float(np.mean(np.abs(reference[keep]))), 1e-9)
        out["force_ripple_N"] = sigma
        out["stability_score"] = 10.0 / (1.0 + sigma / scale)
    # after the (last) stiffness jump inside the force-control phase
    jumps = [tj for tj in jump_times if t[idx[0]] < tj <= t_end]
    if jumps:
        tj = jumps[-1]
        j0 = int(np.searchsorted(t, tj))
        after = np.arange(j0, idx[-1] + 1)
        err = error[after]
        f_ref_j = max(float(np.mean(np.abs(reference[after]))), 1e-9)
        sign_change = np.nonzero(np.sign(err) != np.sign(err[0]))[0]
        if len(sign_change):
            out["overshoot_after_jump_pct"] = float(100 * np.max(np.abs(err[sign_change[0]:])) / f_ref_j)
        for band, key in ((0.02, "settling_time_2pct_s"), (0.05, "settling_time_5pct_s")):
            out[key] = _settling_time(t[after], err, band * f_ref_j, 0)
        out["jump_peak_force_N"] = float(np.max(force[after]))
        window = mask & (t >= tj) & (t < tj + JUMP_WINDOW)
        if window.any():
            out["jump_rmse_N"] = float(np.sqrt(np.mean(error[window] ** 2)))
    return out
