"""The co-simulation against a monolithic solution of the whole coupled plant.

Open loop: models_src/WireStripperPlant.mo (the three Modelica models composed into one) simulated by
rumoca. Closed loop: the same equations as one scipy ODE with the controller sampled in it
(cosim.wirestripper.reference). The FMUs' internal substeps are made small in the open-loop study so that what is
measured is the coupling error of the macro step alone."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import cosim
from cosim.fmu_build import ensure_built
from cosim.wirestripper.controllers import PositionFeed
from cosim.wirestripper.reference import Plant, simulate_closed_loop
from modelica import simulate_modelica

ROOT = Path(__file__).resolve().parent.parent
OPEN_LOOP = ROOT / "scenarios" / "open_loop.toml"
DEFAULT = ROOT / "scenarios" / "default.toml"
STEPS = [2e-3, 1e-3, 5e-4, 2.5e-4]
FINE = {"gear.solver_step": 1e-5, "cable.solver_step": 1e-5, "motor.solver_step": 1e-6}


@pytest.fixture(scope="module")
def open_loop_reference():
    harness = ("model Harness WireStripperPlant plant(u_supply = 2.0, cable(d_insulation = 0, solver_step = 1e-3)); "
               "end Harness;")
    ref = simulate_modelica(harness, "Harness", 1.0, 1e-4, rtol=1e-10, atol=1e-13)
    assert np.max(ref["plant.cable.f"]) > 60.0  # the blade reached the insulation and cuts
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
    hold = coupling_errors(open_loop_reference, "jacobi", 0)
    linear = coupling_errors(open_loop_reference, "jacobi", 1)
    assert 0.85 <= loglog_slope(hold) <= 1.15, hold
    assert loglog_slope(linear) >= 1.3, linear
    assert all(lin < zoh for lin, zoh in zip(linear, hold))
    assert hold[1] < 0.01  # at H = 1 ms the contact force is within 1% of its peak


def test_quadratic_extrapolation_converges_where_it_is_stable(open_loop_reference):
    """Order 2 (the mean of the quadratic extrapolation) converges too at H <= 1 ms — measured here at
    about first order in the maximum norm, the same as a hold: the force has kinks (first contact,
    the onset of the cut) that a quadratic through them overshoots. At H = 2 ms the Jacobi chain with
    order 2 is unstable (the error grows without bound), which orders 0 and 1 are not."""
    steps = STEPS[1:]
    errors = []
    for step in steps:
        frame = cosim.run(OPEN_LOOP, {"simulation.step": step, "simulation.algorithm": "jacobi",
                                      "simulation.extrapolation": 2, **FINE}, write_files=False).frame
        expected = np.interp(frame.index.to_numpy(), open_loop_reference["time"], open_loop_reference["plant.cable.f"])
        errors.append(float(np.max(np.abs(frame["cable.f"].to_numpy() - expected))
                            / np.max(np.abs(open_loop_reference["plant.cable.f"]))))
    slope = float(np.polyfit(np.log(steps), np.log(errors), 1)[0])
    assert errors[0] > errors[1] > errors[2] and slope >= 1.0, errors
    assert errors[0] < 0.002  # at 1 ms within 0.2 % of the peak force


def test_gauss_seidel_converges_too(open_loop_reference):
    errors = coupling_errors(open_loop_reference, "gauss-seidel", 0)
    assert 0.8 <= loglog_slope(errors) <= 1.2, errors


@pytest.fixture(scope="module")
def closed_loop_reference():
    motor, gear, cable = ensure_built(["ServoMotor", "GearTrain", "CablePlant"])
    plant = Plant.from_fmus(motor, gear, cable, cable={"insulation_thickness": 3.3e-3, "cutting": True})
    controller = PositionFeed("controller")
    controller.set_value("feed_speed", 2e-3, 0.0)
    controller.set_value("target_position", 2.6e-3, 0.0)
    controller._start_values[:] = controller.values
    return plant, simulate_closed_loop(plant, controller, 1.5, 1e-3)


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_closed_loop_force_within_one_percent_of_monolithic(closed_loop_reference, algorithm):
    _, ref = closed_loop_reference
    frame = cosim.run(DEFAULT, {"simulation.stop": 1.5, "simulation.algorithm": algorithm}, write_files=False).frame
    force = frame["cable.f"].to_numpy()
    assert np.allclose(frame.index.to_numpy(), ref["time"], rtol=0, atol=1e-12)
    assert np.max(ref["f"]) > 60.0 and ref["cut_depth"][-1] > 1e-4  # it cuts
    assert np.max(np.abs(force - ref["f"])) <= 0.01 * np.max(ref["f"])
    assert frame["cable.cut_depth"].iloc[-1] == pytest.approx(ref["cut_depth"][-1], rel=0.01)


def test_force_is_read_after_the_new_blade_position_reached_the_cable(closed_loop_reference):
    """Every recorded force is the cable's force at the recorded position of the same instant."""
    plant, _ = closed_loop_reference
    frame = cosim.run(DEFAULT, {"simulation.stop": 1.5, "record.variables": ["gear.x", "gear.v", "cable.*"]},
                      write_files=False).frame
    rows = frame.iloc[::10]
    expected = [plant.contact_force(x, v, cut) for x, v, cut in
                zip(rows["gear.x"], rows["gear.v"], rows["cable.cut_depth"])]
    assert np.max(np.abs(rows["cable.f"].to_numpy() - expected)) < 1e-9 * max(1.0, max(expected))
