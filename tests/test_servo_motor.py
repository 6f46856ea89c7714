"""ServoMotor FMU against its Modelica specification (rumoca) and the analytic steady state."""

import numpy as np
import pytest
from fmpy import simulate_fmu

from conftest import fmu
from modelica import max_relative_error, simulate_modelica

R, L, K_T, K_EMF = 2.18, 0.238e-3, 23.4e-3, 23.4e-3  # docs/design.md motor row


def harness(u_in: float, w_in: float) -> str:
    return f"model MotorHarness ServoMotor motor(u = {u_in!r}, w = {w_in!r}); end MotorHarness;"


@pytest.mark.parametrize("u_in, w_in", [(5.0, 100.0), (20.0, -50.0), (-3.0, 0.0)])
def test_step_response_matches_modelica(u_in, w_in):
    stop, dt = 2e-3, 1e-5  # about 18 electrical time constants
    ref = simulate_modelica(harness(u_in, w_in), "MotorHarness", stop, dt)
    res = simulate_fmu(fmu("ServoMotor"), stop_time=stop, step_size=dt, output_interval=dt,
                       start_values={"u": u_in, "w": w_in}, output=["i", "tau"])
    for name in ("i", "tau"):
        reference = np.interp(res["time"], ref["time"], ref[f"motor.{name}"])
        assert max_relative_error(res[name], reference) <= 1e-6, name


@pytest.mark.parametrize("u_in, w_in", [(5.0, 100.0), (12.0, 0.0), (30.0, 200.0)])
def test_steady_state_is_analytic(u_in, w_in):
    res = simulate_fmu(fmu("ServoMotor"), stop_time=0.01, step_size=1e-3,
                       start_values={"u": u_in, "w": w_in}, output=["i", "tau"])
    u_applied = min(max(u_in, -12.0), 12.0)
    i_ss = (u_applied - K_EMF * w_in) / R
    assert res["i"][-1] == pytest.approx(i_ss, rel=1e-9)
    assert res["tau"][-1] == pytest.approx(K_T * i_ss, rel=1e-9)


# ---- the exact step (solver_method 3, the default) ------------------------------------------------------

U_MAX = 12.0  # docs/design.md motor row


def varying_inputs(n: int, seed: int = 14):
    """Voltages beyond the clamp in both directions, speeds of both signs, step sizes that change: the
    exact step's cache is recomputed for each new one."""
    rng = np.random.default_rng(seed)
    u = rng.uniform(-20.0, 20.0, n)
    w = rng.uniform(-600.0, 600.0, n)
    h = rng.choice([1e-3, 2.5e-4, 1e-4, 1e-5, 3e-3], n)
    return u, w, h


def analytic_current(u, w, h, i0=0.0):
    """i after each step: i_ss + (i - i_ss) e^(-R h/L), i_ss = (clamp(u) - k_emf w)/R (inputs held)."""
    i, out = i0, []
    for uk, wk, hk in zip(u, w, h):
        i_ss = (min(max(uk, -U_MAX), U_MAX) - K_EMF * wk) / R
        i = i_ss + (i - i_ss) * np.exp(-R * hk / L)
        out.append(i)
    return np.array(out)


def stepped_current(instance, u, w, h):
    out = []
    for uk, wk, hk in zip(u, w, h):
        instance.set_values(u=float(uk), w=float(wk))
        instance.step(float(hk))
        out.append(instance.get("i"))
    return np.array(out)


def test_the_default_is_the_exact_step_and_it_is_the_analytic_solution(fmu_instance):
    """One step per doStep, the closed form to rounding (1e-12 of the largest current) at every step size,
    with the clamp at u_max and changing step sizes; torque k_t i."""
    motor = fmu_instance("ServoMotor")
    assert motor.get("solver_method") == 3
    u, w, h = varying_inputs(300)
    current = stepped_current(motor, u, w, h)
    expected = analytic_current(u, w, h)
    assert np.max(np.abs(current - expected)) <= 1e-12 * np.max(np.abs(expected))
    assert motor.get("tau") == pytest.approx(K_T * current[-1], rel=1e-15)
    assert np.max(np.abs(expected)) > 5.0  # the clamp and the back-EMF both reached: currents of amperes
    # a wrong time constant would show: with L 1 % off the same steps miss by far more than the tolerance
    assert np.max(np.abs(analytic_current(u, w, h) - _with_inductance(u, w, h, 1.01 * L))) > 1e-4


def _with_inductance(u, w, h, inductance):
    i, out = 0.0, []
    for uk, wk, hk in zip(u, w, h):
        i_ss = (min(max(uk, -U_MAX), U_MAX) - K_EMF * wk) / R
        i = i_ss + (i - i_ss) * np.exp(-R * hk / inductance)
        out.append(i)
    return np.array(out)


def test_the_exact_step_agrees_with_rk4_at_a_fine_substep(fmu_instance):
    """RK4 (solver_method 1) at a 1 us substep, h/(L/R) = 0.009: its error per unit time ~(h R/L)^4/120,
    under 1e-9 of the current; the exact step agrees with it to that."""
    exact = fmu_instance("ServoMotor")
    rk4 = fmu_instance("ServoMotor", solver_method=1, solver_step=1e-6)
    u, w, h = varying_inputs(100, seed=3)
    h = np.where(h > 1e-3, 1e-3, h)  # shorter runs for RK4
    a, b = stepped_current(exact, u, w, h), stepped_current(rk4, u, w, h)
    assert np.max(np.abs(a - b)) <= 1e-9 * np.max(np.abs(a))


def test_a_model_without_an_exact_step_refuses_solver_method_3(fmu_instance):
    for identifier in ("GearTrain", "CablePlant"):
        failed, messages = fmu_instance(identifier, initialize=False).initialization_errors({"solver_method": 3})
        assert failed
        assert any("'solver_method'" in m and "no exact step" in m and "model_exact_step" in m for m in messages), \
            messages


def test_state_restore_replays_the_exact_step_bit_for_bit(fmu_instance):
    """The exponential cached for the step size is no FMU state: a restored state replays bit for bit
    whatever the cache holds (here: another step size's, or none in a fresh instance)."""
    u, w, h = varying_inputs(40, seed=5)
    h[:] = 1e-3
    motor = fmu_instance("ServoMotor")
    stepped_current(motor, u[:5], w[:5], h[:5])
    state = motor.slave.getFMUstate()
    first = stepped_current(motor, u[5:], w[5:], h[5:])
    motor.slave.setFMUstate(state)
    motor.time = 5e-3
    stepped_current(motor, u[5:9], w[5:9], np.full(4, 2.5e-4))  # the cache now holds 2.5e-4 s
    motor.slave.setFMUstate(state)
    motor.time = 5e-3
    second = stepped_current(motor, u[5:], w[5:], h[5:])
    assert np.array_equal(first, second)
    blob = motor.slave.serializeFMUstate(state)
    fresh = fmu_instance("ServoMotor")  # its cache: empty
    restored = fresh.slave.deSerializeFMUstate(blob)
    fresh.slave.setFMUstate(restored)
    fresh.slave.freeFMUstate(restored)
    fresh.time = 5e-3
    third = stepped_current(fresh, u[5:], w[5:], h[5:])
    assert np.array_equal(first, third)
    motor.slave.freeFMUstate(state)
