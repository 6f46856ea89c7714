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
