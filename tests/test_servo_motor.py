"""ServoMotor FMU against its Modelica specification (rumoca) and the analytic steady state."""

import numpy as np
import pytest
from fmpy import simulate_fmu

from conftest import fmu
from modelica import max_relative_error, simulate_modelica

R, L, K_T, K_EMF = 2.18, 0.238e-3, 23.4e-3, 23.4e-3  # DESIGN.md motor row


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
