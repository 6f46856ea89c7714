"""The wire stripper's metrics (cosim/wirestripper/metrics.py) on frames written here, each number
computed again from its definition: what a controller is measured by must measure it."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from cosim.wirestripper import metrics

SIGNALS = {"force": "cable.f", "force_reference": "reference.value", "phase": "controller.phase",
           "voltage": "motor.u", "cut_depth": "cable.cut_depth"}
DT = 1e-3


def frame(force, reference=20.0, phase=None, voltage=None, cut=None):
    t = np.round(np.arange(len(force)) * DT, 12)
    columns = {"cable.f": force, "reference.value": np.full(len(force), reference)}
    columns["controller.phase"] = np.ones(len(force)) if phase is None else phase
    if voltage is not None:
        columns["motor.u"] = voltage
    if cut is not None:
        columns["cable.cut_depth"] = cut
    return pd.DataFrame(columns, index=pd.Index(t, name="time"))


def test_force_rmse_after_the_rise_and_outside_the_jump_window():
    """A rise to 20 N in 0.3 s, a 1 N ripple, a jump at 1.0 s with a 30 N spike decaying over 0.2 s: the
    held RMSE is the ripple's alone, the spike is in jump_rmse_N, the rise in rise_time_s."""
    n = 2000
    t = np.arange(n) * DT
    force = np.minimum(t / 0.3, 1.0) * 20.0 + np.where(t > 0.3, np.sin(2 * np.pi * 7 * t), 0.0)
    spike = (t >= 1.0) & (t < 1.2)
    force[spike] += 30.0 * (1.2 - t[spike]) / 0.2
    out = metrics.compute(frame(force), SIGNALS, jump_times=[1.0])
    error = force - 20.0
    rise = np.argmax(np.abs(error) <= 1.0)  # 5 % of 20 N
    assert out["rise_time_s"] == pytest.approx(t[rise], abs=1e-12)
    held = (t >= t[rise]) & ~((t >= 1.0) & (t < 1.0 + metrics.JUMP_WINDOW))
    assert out["force_rmse_N"] == pytest.approx(np.sqrt(np.mean(error[held] ** 2)), rel=1e-12)
    assert out["force_rmse_N"] < 0.75  # the ripple's (1/sqrt 2), not the spike's
    window = (t >= 1.0) & (t < 1.0 + metrics.JUMP_WINDOW)
    assert out["jump_rmse_N"] == pytest.approx(np.sqrt(np.mean(error[window] ** 2)), rel=1e-12)
    assert out["force_rmse_phase_N"] == pytest.approx(np.sqrt(np.mean(error ** 2)), rel=1e-12)
    before = (t >= t[rise]) & (t < 1.0)
    assert out["contact_overshoot_pct"] == pytest.approx(100 * np.max(error[before]) / 20.0, rel=1e-12)


def test_a_force_that_never_reaches_its_reference_has_no_held_rmse():
    out = metrics.compute(frame(np.full(500, 15.0)), SIGNALS)
    assert np.isnan(out["rise_time_s"]) and np.isnan(out["force_rmse_N"])
    assert out["force_rmse_phase_N"] == pytest.approx(5.0)


def test_cut_ripple_jitter_and_voltage_reversals():
    rng = np.random.default_rng(1)
    n = 1000
    force = 20.0 + rng.normal(0.0, 0.4, n)
    cut = np.cumsum(np.where(np.arange(n) % 4 == 0, 0.0, 1e-6))  # the cut stalls every fourth sample
    voltage = np.where(np.arange(n) % 100 < 50, 12.0, -12.0)  # bang-bang every 50 ms: 19 reversals
    voltage[:10] = 3.0
    out = metrics.compute(frame(force, 80.0, voltage=voltage, cut=cut), SIGNALS)
    advancing = np.diff(cut, prepend=cut[0]) > 0
    assert out["cut_force_ripple_N"] == pytest.approx(np.std(force[advancing]), rel=1e-12)
    assert out["cut_force_jitter_N"] == pytest.approx(np.std(np.diff(force)[advancing[1:]]), rel=1e-12)
    assert out["voltage_reversals_per_s"] == pytest.approx(19 / (n * DT), rel=1e-12)
    steady = metrics.compute(frame(force, 80.0, voltage=np.full(n, 12.0), cut=cut), SIGNALS)
    assert steady["voltage_reversals_per_s"] == 0.0


def test_ripple_and_jitter_of_known_signals():
    """A slow 1 N sinusoid while the cut advances: ripple 1/sqrt(2), jitter ~ its tiny step; a force
    alternating ±0.3 N sample by sample: ripple 0.3, jitter 0.6."""
    n = 2000
    cut = np.arange(n) * 1e-6
    t = np.arange(n) * DT
    slow = metrics.compute(frame(20.0 + np.sin(2 * np.pi * 5 * t), 80.0, cut=cut), SIGNALS)
    assert slow["cut_force_ripple_N"] == pytest.approx(1 / np.sqrt(2), rel=1e-3)
    assert slow["cut_force_jitter_N"] == pytest.approx(2 * np.pi * 5 * DT / np.sqrt(2), rel=1e-2)
    alternating = metrics.compute(frame(20.0 + 0.3 * (-1.0) ** np.arange(n), 80.0, cut=cut), SIGNALS)
    assert alternating["cut_force_ripple_N"] == pytest.approx(0.3, rel=1e-6)  # (an odd count of samples)
    assert alternating["cut_force_jitter_N"] == pytest.approx(0.6, rel=1e-6)


RING = {"force": "cable.f", "residue": "cable.residue", "residue_max": "cable.residue_max",
        "conductor_damage": "cable.conductor_damage", "stripped_length": "cable.stripped_length",
        "strip_state": "cable.strip_state", "blade_position": "gear.x"}


def operation(residue_max=20e-6, damage=5e-6, strip_state=2, residue=0.0):
    """A stripping operation's last rows, the cable's ring outputs as given (the strip ran 0.4 s)."""
    n = 1000
    states = np.where(np.arange(n) < 500, 0, np.where(np.arange(n) < 900, 1, strip_state))
    columns = {"cable.f": np.full(n, 10.0), "cable.residue": np.full(n, residue),
               "cable.residue_max": np.full(n, residue_max), "cable.conductor_damage": np.full(n, damage),
               "cable.stripped_length": np.full(n, 0.1 if strip_state == 2 else 0.0),
               "cable.strip_state": states.astype(float), "gear.x": np.zeros(n)}
    return pd.DataFrame(columns, index=pd.Index(np.round(np.arange(n) * DT, 12), name="time"))


@pytest.mark.parametrize("residue_max, damage, strip_state, success", [
    (49e-6, 9.9e-6, 2, 1.0),   # through all around, the worst dent within the limit, stripped
    (51e-6, 9.9e-6, 2, 0.0),   # a sector 1 um past the residue tolerance (50 um)
    (49e-6, 10.1e-6, 2, 0.0),  # a strand 0.1 um past the damage limit (10 um)
    (49e-6, 9.9e-6, 3, 0.0),   # the strip failed: the ligament held
    (49e-6, 9.9e-6, 1, 0.0),   # the pull still running at the end
])
def test_success_is_pinned_on_both_sides_of_each_threshold(residue_max, damage, strip_state, success):
    out = metrics.compute(operation(residue_max, damage, strip_state), RING, cutting=True)
    assert out["success"] == success
    assert out["residue_max_m"] == residue_max and out["conductor_damage_m"] == damage
    assert out["strip_time_s"] == pytest.approx(0.4 if strip_state != 1 else 0.5, abs=1.5 * DT)


def test_success_reads_the_whole_ring_not_the_blades_angle():
    """The residue at the blade's angle is 0 (cut through there), the ring's largest 0.3 mm: not a success."""
    out = metrics.compute(operation(residue_max=300e-6, residue=0.0), RING, cutting=True)
    assert out["residue_m"] == 0.0 and out["success"] == 0.0
