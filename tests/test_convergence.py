"""The co-simulation against a monolithic solution of the whole coupled plant.

Open loop (2 V) and closed loop (a position-fed cut): the three models' equations as one scipy ODE,
the controller sampled in it (cosim.wirestripper.reference, written from the models' specifications
apart from their C; its cable is checked against the FMU in tests/test_cable_plant.py). The open loop
was rumoca's solution of models_src/WireStripperPlant.mo before the cable became a ring of angle bins:
rumoca integrates those arrays at some 0.1 s per simulated ms, too slow for a second of the plant. The FMUs' internal substeps are made small in the open-loop study so that what is
measured is the coupling error of the macro step alone."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import cosim
import references

ROOT = Path(__file__).resolve().parent.parent
OPEN_LOOP = ROOT / "scenarios" / "open_loop.toml"
DEFAULT = ROOT / "scenarios" / "default.toml"
STEPS = [2e-3, 1e-3, 5e-4, 2.5e-4]
# the cable's history is sampled every cable substep (CablePlant.mo): 25 us divides every macro step, so the
# FMU commits on the grid the reference commits on
FINE = {"gear.solver_step": 1e-5, "cable.solver_step": 2.5e-5, "motor.solver_step": 1e-6}


@pytest.fixture(scope="module")
def open_loop_reference():
    ref = references.load("open_loop")  # the whole plant as one scipy ODE (tests/references.py)
    assert ref["plant.cable.cut_depth"][-1] > 1e-3  # the blade reached the insulation and cuts
    return ref


def coupling_errors(reference, algorithm: str, extrapolation: int) -> list[float]:
    errors = []
    for step in STEPS:
        frame = cosim.run(OPEN_LOOP, {"simulation.step": step, "simulation.algorithm": algorithm,
                                      "simulation.extrapolation": extrapolation, **FINE}, write_files=False).frame
        force = frame["cable.f"].to_numpy()
        expected = np.interp(frame.index.to_numpy(), reference["time"], reference["plant.cable.f"])
        errors.append(float(np.max(np.abs(force - expected)) / np.max(np.abs(reference["plant.cable.f"]))))
    return errors


def loglog_slope(errors: list[float]) -> float:
    return float(np.polyfit(np.log(STEPS), np.log(errors), 1)[0])


def test_open_loop_error_falls_first_order_with_hold_and_faster_with_linear_extrapolation(open_loop_reference):
    """The hold converges at first order in the maximum norm, its largest error at first touch
    (0.385 s: 4.8 % of the peak force at 1 ms); linear extrapolation at about 1.3 (0.067 % at 1 ms,
    its largest error at the onset of the cut, 0.428 s, a corner of the force that a line overshoots)."""
    hold = coupling_errors(open_loop_reference, "jacobi", 0)
    linear = coupling_errors(open_loop_reference, "jacobi", 1)
    assert 0.85 <= loglog_slope(hold) <= 1.15, hold
    assert loglog_slope(linear) >= 1.2, linear
    assert all(lin < zoh / 10 for lin, zoh in zip(linear, hold))
    assert hold[1] < 0.06 and linear[1] < 0.001


def test_quadratic_extrapolation_converges_where_it_is_stable(open_loop_reference):
    """Order 2 (the mean of the quadratic extrapolation) converges too at H <= 1 ms — measured here at
    about first order in the maximum norm, like the others: the force has corners (first contact,
    the onset of flow and of the cut) that a quadratic through them overshoots, more than a line does.
    At H = 2 ms the Jacobi chain with order 2 is unstable (the error grows without bound), which
    orders 0 and 1 are not."""
    steps = STEPS[1:]
    errors = []
    for step in steps:
        frame = cosim.run(OPEN_LOOP, {"simulation.step": step, "simulation.algorithm": "jacobi",
                                      "simulation.extrapolation": 2, **FINE}, write_files=False).frame
        expected = np.interp(frame.index.to_numpy(), open_loop_reference["time"], open_loop_reference["plant.cable.f"])
        errors.append(float(np.max(np.abs(frame["cable.f"].to_numpy() - expected))
                            / np.max(np.abs(open_loop_reference["plant.cable.f"]))))
    slope = float(np.polyfit(np.log(steps), np.log(errors), 1)[0])
    assert errors[0] > errors[1] > errors[2] and slope >= 0.9, errors
    assert errors[0] < 0.05  # at 1 ms: 4.0 % of the peak force (linear: 0.067 %)
    unstable = cosim.run(OPEN_LOOP, {"simulation.step": 2e-3, "simulation.algorithm": "jacobi",
                                     "simulation.extrapolation": 2, **FINE}, write_files=False).frame
    assert np.max(np.abs(unstable["cable.f"])) > 1e3 * np.max(open_loop_reference["plant.cable.f"])


def test_gauss_seidel_converges_too(open_loop_reference):
    errors = coupling_errors(open_loop_reference, "gauss-seidel", 0)
    assert 0.8 <= loglog_slope(errors) <= 1.2, errors


@pytest.fixture(scope="module")
def closed_loop_reference():
    """The plant's equations and their monolithic solution (tests/references.py)."""
    return references.closed_loop_plant(), references.load("closed_loop")


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_closed_loop_follows_the_monolithic_plant(closed_loop_reference, algorithm):
    """The position-fed cut (2 mm/s to 2.6 mm, then held): the blade position within 1 um of the
    monolithic plant all along (0.04 % of the travel) but for the moment the nut's play is taken up at
    the start, when the friction's sign flips the blade across the play (25 um) a step late with
    Jacobi (measured: one step, t = 2 ms); the force within 1.5 % of its peak while the
    feed runs (measured: Gauss-Seidel 0.04 %, Jacobi 1.3 %); the cut's depth within 0.1 %. Once the
    blade is held the contact unloads elastically at ~1.4e6 N/m: the force error is then that
    stiffness times the difference in position and in the groove the cut left (0.7 um: 1 N)."""
    _, ref = closed_loop_reference
    frame = cosim.run(DEFAULT, {"simulation.stop": 1.5, "simulation.algorithm": algorithm,
                                "record.variables": ["gear.x", "cable.f", "cable.cut_depth", "cable.contact_stiffness"]},
                      write_files=False).frame
    time = frame.index.to_numpy()
    assert np.allclose(time, ref["time"], rtol=0, atol=1e-12)
    assert ref["cut_depth"][-1] > 1e-3  # it cuts
    position_error = np.abs(frame["gear.x"].to_numpy() - ref["x"])
    force_error = np.abs(frame["cable.f"].to_numpy() - ref["f"])
    peak = np.max(ref["f"])
    taking_up_play = time <= 0.002
    assert np.max(position_error[~taking_up_play]) < 1e-6
    assert np.max(position_error) < 5e-5 / 2 * 1.01
    feeding = time < 1.3
    assert np.max(force_error[feeding]) <= 0.015 * peak
    held = ~feeding
    stiffness = frame["cable.contact_stiffness"].to_numpy()[held]
    groove_error = np.abs(frame["cable.cut_depth"].to_numpy() - ref["cut_depth"])[held]
    assert np.all(force_error[held] <= 1.1 * np.max(stiffness) * (position_error[held] + groove_error) + 0.015 * peak)
    assert frame["cable.cut_depth"].iloc[-1] == pytest.approx(ref["cut_depth"][-1], rel=1e-3)


def test_force_is_read_after_the_new_blade_position_reached_the_cable(closed_loop_reference):
    """Every recorded force is the cable's force at the recorded position of the same instant. The cable's
    history is its own (no FMI variable), so the reference's cable replays it: fed each row's position,
    held over the step that follows (ten commits), it must give the next row's force at the next row's
    position."""
    plant, _ = closed_loop_reference
    frame = cosim.run(DEFAULT, {"simulation.stop": 0.8, "record.variables": ["cable.x", "cable.f"]},
                      write_files=False).frame
    xs, forces = frame["cable.x"].to_numpy(), frame["cable.f"].to_numpy()
    commits = int(round((frame.index[1] - frame.index[0]) / plant.cable["solver_step"]))
    history = plant.fresh_history()
    expected = [plant.contact(xs[0], history).force]
    for k in range(1, len(xs)):
        for _ in range(commits):
            history = plant.contact(xs[k - 1], history).history
        expected.append(plant.contact(xs[k], history).force)
    assert max(expected) > 10.0  # it cuts
    assert np.max(np.abs(forces - np.array(expected))) < 1e-6 * max(1.0, max(expected))
