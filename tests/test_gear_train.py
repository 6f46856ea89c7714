"""GearTrain FMU against its Modelica specification (rumoca), analytic results and docs/design.md's
sanity numbers, for both mesh models (1 = quasi-static, 2 = compliant)."""

import math
import re

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from conftest import fmu
from modelica import max_relative_error, simulate_modelica

# docs/design.md "Plant parameters", computed here independently of the model
J_MOTOR, B_MOTOR = 1.03e-6, 2e-7                  # motor row (rotor)
RATIO, R_B1, K_MESH, ZETA = 10.0, 5e-3, 1e8, 0.07  # spur gear pair
ETA_G, J_GEAR, BACKLASH = 0.98, 2e-5, 5e-5
LEAD, ETA_S = 2e-3, 0.35                          # lead screw Tr8x2
M_C, C_C, F_C = 0.2, 20.0, 1.0                    # carriage
X_MAX = 0.01
L = LEAD / (2 * math.pi)
J_GT = J_GEAR + M_C * L**2
J_EQ = J_MOTOR + J_GT / RATIO**2
R_MOTOR, K_T = 2.18, 23.4e-3                      # motor row (ServoMotor)
# the axial chain along the feed (variables.toml): Tr8x2 root 5.5 mm (DIN 103), 30 mm of steel, nut, bearing, frame
NUT_PLAY = 5e-5
K_AXIAL = 1.0 / (0.03 / (210e9 * math.pi * 5.5e-3**2 / 4) + 1 / 1e8 + 1 / 2e7 + 1 / 1e7)


def behind_the_nut(nut_force):
    """How far the blade is behind the gear side under the nut force: the play side and the chain."""
    return NUT_PLAY / 2 * np.tanh(np.asarray(nut_force) / 0.5) + np.asarray(nut_force) / K_AXIAL

MODELS = {"quasi-static": 1, "compliant": 2}


def gear() -> str:
    return fmu("GearTrain")


def harness(tau: float, f: float, mesh_model: int, **params) -> str:
    mods = "".join(f", {k} = {v!r}" for k, v in params.items())
    return f"model GearHarness GearTrain gear(tau = {tau!r}, f = {f!r}, mesh_model = {mesh_model}{mods}); end GearHarness;"


def simulate(stop, dt, tau=0.0, f=0.0, output=("w", "phi", "x", "v"), **start_values):
    return simulate_fmu(gear(), stop_time=stop, step_size=dt, output_interval=dt,
                        start_values={"tau": tau, "f": f, **start_values}, output=list(output))


# ---- the FMU against its Modelica specification (rumoca) --------------------------------------------


@pytest.mark.parametrize("tau", [0.02, 0.05])
def test_quasi_static_matches_modelica(tau):
    stop, dt = 0.02, 1e-4
    ref = simulate_modelica(harness(tau, 0.0, 1), "GearHarness", stop, dt)
    res = simulate(stop, dt, tau=tau, mesh_model=1, solver_step=2e-6, output=("w", "phi", "x", "v", "x_encoder"))
    for name in ("w", "phi", "x", "v"):
        reference = np.interp(res["time"], ref["time"], ref[f"gear.{name}"])
        assert max_relative_error(res[name], reference) <= 1e-4, name
    # the encoder is a staircase: at most one count apart where the two angles straddle an edge
    reference = np.interp(res["time"], ref["time"], ref["gear.x_encoder"])
    assert np.max(np.abs(res["x_encoder"] - reference)) <= LEAD / (2048 * RATIO) * (1 + 1e-9)


def test_compliant_matches_modelica():
    # flanks touching at the start: the mesh stays in contact (no vibro-impact in the backlash,
    # whose impact sequence is too sensitive for a 1e-4 comparison); the 19 kHz mode is resolved
    stop, dt, tau = 0.01, 1e-5, 0.05
    params = {"deflection_start": BACKLASH / 2}
    ref = simulate_modelica(harness(tau, 0.0, 2, **params), "GearHarness", stop, dt)
    res = simulate(stop, dt, tau=tau, mesh_model=2, solver_step=1e-6, **params)
    for name in ("w", "phi", "x", "v"):
        reference = np.interp(res["time"], ref["time"], ref[f"gear.{name}"])
        assert max_relative_error(res[name], reference) <= 1e-4, name


def test_compliant_agrees_with_quasi_static_at_low_frequency():
    # default substep, centred backlash (the compliant pinion rattles in the gap first)
    qs = simulate(0.05, 1e-3, tau=0.05, f=100.0, mesh_model=1)
    co = simulate(0.05, 1e-3, tau=0.05, f=100.0, mesh_model=2)
    # they differ by design only in the gear loss: the quasi-static one acts on the screw torque, the
    # compliant one on the tooth force, which also accelerates the gear (0.3 % of the acceleration here)
    late = qs["time"] >= 0.01
    assert np.max(np.abs(co["w"][late] - qs["w"][late])) <= 3e-3 * np.max(np.abs(qs["w"]))
    assert np.max(np.abs(co["x"] - qs["x"])) <= 3e-3 * np.max(np.abs(qs["x"])) + 5e-7


# ---- physics ---------------------------------------------------------------------------------------


def test_encoder_counts_the_motor_angle_and_is_blind_to_the_mesh(fmu_instance):
    """maxon MR Type ML 512 CPT, x4: 2048 counts per motor turn, lead/(2048 ratio) = 0.098 um of blade
    travel per count; the encoder sits on the motor shaft, so the mesh's transmission error under load
    (and the backlash side) separates it from the true blade position."""
    resolution = LEAD / (2048 * RATIO)
    s = fmu_instance("GearTrain", tau=0.03, f=200.0)
    assert s.get("encoder_resolution") == pytest.approx(resolution, rel=1e-12)
    assert s.get("axial_stiffness") == pytest.approx(K_AXIAL, rel=1e-12)   # 6.0e6 N/m
    rows = []
    for _ in range(200):
        s.step(1e-3)
        rows.append((s.get("phi"), s.get("x_encoder"), s.get("x"), s.get("mesh_stiffness"), s.get("mesh_force"),
                     s.get("nut_force")))
    phi, x_encoder, x, k_mesh, mesh_force, nut_force = (np.array(col) for col in zip(*rows))
    counts = (x_encoder - 0.0) / resolution
    assert np.allclose(counts, np.round(counts), atol=1e-6)              # whole counts only
    rigid = L * phi / RATIO                                               # the rigid chain's travel
    assert np.all((rigid - x_encoder >= -1e-15) & (rigid - x_encoder < resolution))  # floor of the angle
    assert np.ptp(counts) > 100                                           # it moved many counts
    # pushing 200 N the pinion drives on its forward flank and the nut on its front flank: the true blade
    # is behind the motor side by l (F_m/k + backlash/2) / r_b2 (the tooth force F_m of a few newtons
    # deflects the mesh by nanometres), the nut's play/2 and the axial chain's deflection F/k_axial
    assert np.all(mesh_force > 1.0) and np.all(nut_force > 199.0)
    behind = L * (mesh_force / k_mesh + BACKLASH / 2) / (RATIO * R_B1) + behind_the_nut(nut_force)
    assert np.allclose(rigid - x, behind, rtol=1e-4)
    assert np.all(rigid - x > 0.9 * (L * BACKLASH / 2 / (RATIO * R_B1) + NUT_PLAY / 2 + 199.0 / K_AXIAL))
    # the mesh stiffness varies at tooth frequency, k_mesh (1 + 0.2 cos(z phi)) (ISO 6336-1 typical)
    assert np.allclose(k_mesh, K_MESH * (1 + 0.2 * np.cos(20 * phi)), rtol=1e-12)
    assert np.ptp(k_mesh) > 0.3 * K_MESH


def test_calculated_parameters_match_design_numbers():
    res = simulate(1e-3, 1e-3, output=("reflected_inertia", "mesh_frequency", "c_mesh", "J_eq", "m_eq"))
    m_eq = 1.0 / (R_B1**2 / J_MOTOR + (RATIO * R_B1) ** 2 / J_GT)
    assert res["J_eq"][-1] == pytest.approx(J_EQ, rel=1e-12)
    assert res["reflected_inertia"][-1] == pytest.approx(J_EQ * (RATIO / L) ** 2, rel=1e-12)
    assert res["reflected_inertia"][-1] == pytest.approx(1200.0, rel=0.02)  # docs/design.md: about 1200 kg
    assert res["m_eq"][-1] == pytest.approx(m_eq, rel=1e-12)
    assert res["c_mesh"][-1] == pytest.approx(2 * ZETA * math.sqrt(K_MESH * m_eq), rel=1e-12)
    assert res["mesh_frequency"][-1] == pytest.approx(19e3, rel=0.05)  # docs/design.md: near 19 kHz


def _free_run_constants(b_motor, model):
    """Forward motion with f = 0 and saturated friction signs: J dw/dt = tau - tau_c - b_eff w.
    The quasi-static gear loss acts on the screw torque (J = J_eq); the compliant one on the tooth
    force, which also accelerates the gear: in the rigid limit J = J_motor + J_gear_total/(ratio^2 eta_gear)."""
    tau_c = F_C * L / (RATIO * ETA_S * ETA_G)                      # carriage Coulomb through screw + gear
    b_eff = b_motor + C_C * (L / RATIO) ** 2 / (ETA_S * ETA_G)     # rotor + carriage viscous
    inertia = J_EQ if model == "quasi-static" else J_MOTOR + J_GT / (RATIO**2 * ETA_G)
    return tau_c, b_eff, inertia


@pytest.mark.parametrize("model", MODELS)
def test_constant_torque_accelerates_with_the_analytic_time_constant(model):
    # defaults: time constant J_eq/b_eff ~ 4.7 s, so 50 ms is the accelerating branch of the exponential
    tau = 0.05
    tau_c, b_eff, inertia = _free_run_constants(B_MOTOR, model)
    res = simulate(0.05, 1e-3, tau=tau, mesh_model=MODELS[model])
    t = res["time"]
    w = (tau - tau_c) / b_eff * (1.0 - np.exp(-t * b_eff / inertia))
    late = t >= 0.01
    tol = 1e-6 if model == "quasi-static" else 1e-3  # compliant: mesh vibration rides on w
    assert max_relative_error(res["w"][late], w[late]) <= tol
    assert max_relative_error(res["v"][late], L * w[late] / RATIO) <= 5 * tol


@pytest.mark.parametrize("model", MODELS)
def test_constant_torque_reaches_the_terminal_speed(model):
    # a large rotor viscous term shortens the time constant to ~12 ms: w -> (tau - tau_c)/b_eff
    tau, b_motor = 0.01, 1e-4
    tau_c, b_eff, inertia = _free_run_constants(b_motor, model)
    time_constant = inertia / b_eff
    res = simulate(0.2, 1e-3, tau=tau, mesh_model=MODELS[model], b_motor=b_motor)
    w_end = (tau - tau_c) / b_eff  # reached to exp(-16) after 16 time constants
    assert res["w"][-1] == pytest.approx(w_end, rel=1e-5 if model == "quasi-static" else 1e-3)
    k = int(round(time_constant / 1e-3))  # w(T) = (1 - 1/e) w_end at t = T (grid point nearest T)
    expected = w_end * (1.0 - math.exp(-res["time"][k] / time_constant))
    assert res["w"][k] == pytest.approx(expected, rel=1e-3 if model == "quasi-static" else 1e-2)


@pytest.mark.parametrize("model", MODELS)
def test_self_locking_screw_holds_a_large_force(model):
    # tau = 0, f = 500 N pushing the blade back: the regularised friction lets it creep at
    # v = -v_reg atanh(eta/(1 - eta)) (~3 um/s), the rotor only marginally back-driven
    v_reg = 5e-6
    res = simulate(0.5, 1e-3, f=500.0, mesh_model=MODELS[model], x_start=0.005)
    creep = -v_reg * math.atanh(ETA_S / (1.0 - ETA_S))
    assert res["v"][-1] == pytest.approx(creep, rel=0.05)
    # [m] creep and mesh deflection, behind the play and the axial chain's 83 um under 500 N
    assert abs(res["x"][-1] - (0.005 - behind_the_nut(500.0))) < 3e-6
    # and a screw that is not self-locking (eta > 0.5) is back-driven by the same force
    free = simulate(0.05, 1e-3, f=500.0, mesh_model=MODELS[model], x_start=0.005, eta_screw=0.6)
    assert free["x"][-1] < 0.005 - 1e-4


@pytest.mark.parametrize("model", MODELS)
def test_end_stop_holds_the_blade_near_the_travel_end(fmu_instance, model):
    # from rest at the travel end, a torque above the stall torque (drive force ~1400 N): the penalty
    # stop (1e7 N/m) holds the blade within 0.3 mm, the self-locking screw keeps the peak force, and
    # the reversed torque backs the blade out again
    # (the stop acts on the rigid chain, read here through the motor-side encoder; the blade itself sits
    # behind it by the play and the axial chain's deflection under the stop force)
    s = fmu_instance("GearTrain", mesh_model=MODELS[model], x_start=X_MAX)
    H, xs = 1e-3, []
    s.set_values(tau=0.13)
    for _ in range(300):
        s.step(H)
        xs.append(s.get("x_encoder"))
    x_held, v_held, stop_force, x_blade, nut_force = s.values("x_encoder", "v", "stop_force", "x", "nut_force")
    s.set_values(tau=-0.13)
    s.step(H, 200)
    x_back = s.get("x_encoder")
    assert max(xs) < X_MAX + 3e-4
    assert x_held > X_MAX and abs(v_held) < 1e-4
    assert 1300.0 < stop_force < 3000.0  # at least the drive force, at most twice (dynamic overshoot)
    assert x_blade == pytest.approx(x_held - behind_the_nut(nut_force), abs=1e-6)
    assert x_back < X_MAX - 1e-3


def test_servo_motor_at_12_V_gives_design_speed_and_stall_force(fmu_instance):
    """docs/design.md sanity numbers with the ServoMotor at 12 V: no-load blade speed 16.3 mm/s, stall
    force ~1390 N. The self-locking screw holds whatever force it reached, and the regularised friction
    lets the force creep on above the stall value once v ~ v_reg; so the stall force is read when the
    blade, slowed by a wall, has come (almost) to rest: v < 50 um/s = 10 v_reg."""
    motor = fmu_instance("ServoMotor")
    drive = fmu_instance("GearTrain")
    wall, k_wall = 1e-3, 1e6  # a wall at 1 mm, soft enough for an overdamped (quasi-static) approach
    H, speed, stall_force = 1e-4, None, None
    for k in range(10000):
        t = k * H
        w, x, v = drive.values("w", "x", "v")
        tau = motor.get("tau")
        f = max(0.0, k_wall * (x - wall))
        if f > 0 and v < 5e-5:
            stall_force = f
            break
        motor.set_values(u=12.0, w=w)
        drive.set_values(tau=tau, f=f)
        motor.step(H)
        drive.step(H)
        if abs(t + H - 0.05) < H / 2:
            speed = drive.get("v")
    assert speed == pytest.approx(16.3e-3, rel=0.01)
    assert speed < L * 12.0 / K_T / RATIO  # below the no-friction no-load speed
    assert stall_force is not None
    stall = K_T * 12.0 / R_MOTOR * RATIO * ETA_G * ETA_S / L
    assert stall_force == pytest.approx(stall, rel=0.01)
    assert stall_force == pytest.approx(1390.0, rel=0.02)


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("H", [1e-4, 1e-3, 1e-2])
def test_stable_for_macro_steps(fmu_instance, model, H):
    """Default substep, inputs changed every macro step: a reversing torque and a cable-like spring."""
    s = fmu_instance("GearTrain", mesh_model=MODELS[model], x_start=0.002)
    xs, ws = [], []
    for k in range(int(round(0.4 / H))):
        t = k * H
        x, w = s.values("x", "w")
        s.set_values(tau=0.1 * math.sin(2 * math.pi * 5 * t), f=max(0.0, 5e4 * (x - 0.004)))
        s.step(H)
        xs.append(x)
        ws.append(w)
    x_end, v_end = s.values("x", "v")
    xs, ws = np.array(xs), np.array(ws)
    assert np.all(np.isfinite(xs)) and np.all(np.isfinite(ws))
    assert -1e-3 < xs.min() and xs.max() < X_MAX + 1e-3
    assert np.max(np.abs(ws)) < 1e4
    assert math.isfinite(x_end) and math.isfinite(v_end)


@pytest.mark.parametrize("name, value", [("eta_gear", 1.2), ("eta_gear", 0.0), ("eta_screw", 0.0),
                                         ("eta_screw", 1.5), ("k_variation", 1.0), ("k_mesh", -1e8),
                                         ("J_gear", 0.0), ("x_start", 0.02), ("x_max", -1.0)])
def test_invalid_parameters_are_rejected(fmu_instance, name, value):
    failed, messages = fmu_instance("GearTrain", initialize=False).initialization_errors({name: value})
    assert failed
    # a message names the variable (as a word: not "x_max" within "x_max_reached") and its value
    assert any(re.search(rf"\b{name}\b", m) and f"{value:g}" in m for m in messages), messages


def test_fmu_validates_without_feedthrough():
    assert validate_fmu(gear()) == []
    md = read_model_description(gear())
    # every output is listed in the model structure (an empty list would check nothing below)
    assert [u.variable.name for u in md.outputs] == [v.name for v in md.modelVariables if v.causality == "output"]
    for unknown in md.outputs:
        # outputs depend on the states only: an empty list, i.e. dependencies="" in the model
        # description (fmpy gives None for an absent attribute, which means "depends on every input");
        # but the true blade position feeds through from the force (the axial chain deflects under it)
        expected = ["tau", "f"] if unknown.variable.name == "x" else []
        assert [d.name for d in unknown.dependencies] == expected, unknown.variable.name


# ---- the default numerics against an independent solution (issue 14) -------------------------------------


def _gear_parameters() -> dict[str, float]:
    return {v.name: float(v.start) for v in read_model_description(gear()).modelVariables
            if v.causality == "parameter" and v.type in ("Real", "Integer") and v.start is not None}


def quasi_static_rhs(p: dict[str, float]):
    """GearTrain.mo's quasi-static mesh (mesh_model 1) written again here in Python, independently of
    model.c: state (phi, w), inputs (tau, f)."""
    lever = p["lead"] / (2 * math.pi)
    j_eq = p["J_motor"] + (p["J_gear"] + p["m_carriage"] * lever**2) / p["ratio"] ** 2
    w_reg = p["v_reg"] * p["ratio"] / lever

    def rhs(_t, y, tau, f):
        phi, w = y
        v = lever * w / p["ratio"]
        x_nut = p["x_start"] + lever * phi / p["ratio"]
        stop = 0.0
        if x_nut > p["x_max"]:
            stop = p["k_stop"] * (x_nut - p["x_max"]) + p["d_stop"] * v
        elif x_nut < p["x_min"]:
            stop = p["k_stop"] * (x_nut - p["x_min"]) + p["d_stop"] * v
        sgn_v = math.tanh(v / p["v_reg"])
        nut = f + p["c_carriage"] * v + p["F_coulomb"] * sgn_v + stop
        screw = lever * nut + lever * (1 / p["eta_screw"] - 1) * abs(nut) * sgn_v
        pinion = screw / p["ratio"]
        load = pinion + (1 / p["eta_gear"] - 1) * abs(pinion) * math.tanh(w / w_reg)
        return [w, (tau - p["b_motor"] * w - load) / j_eq]

    return rhs


def independent_solution(tau, f, H=1e-3, **params):
    """phi, w after every step of H with tau, f held over it: scipy's Radau at rtol 1e-10."""
    from scipy.integrate import solve_ivp

    p = {**_gear_parameters(), **params}
    rhs, y, rows = quasi_static_rhs(p), [0.0, 0.0], [[0.0, 0.0]]
    for k, (tk, fk) in enumerate(zip(tau, f)):
        sol = solve_ivp(rhs, (k * H, (k + 1) * H), y, method="Radau", rtol=1e-10, atol=[1e-12, 1e-9],
                        args=(float(tk), float(fk)))
        assert sol.success, sol.message
        y = sol.y[:, -1]
        rows.append(list(y))
    return np.array(rows)


def motor_driven_inputs(fmu_instance, voltages, wall=None, k_wall=0.0, **gear_params):
    """(tau, f) per 1 ms step of the ServoMotor and a GearTrain coupled as a master couples them, the
    voltage piecewise constant [(seconds, volts)], against a wall k_wall (x - wall)+: torques that the
    back-EMF limits, as in operation (a constant torque on the gear alone runs away into the end stop)."""
    motor, drive = fmu_instance("ServoMotor"), fmu_instance("GearTrain", **gear_params)
    tau_rows, f_rows = [], []
    for seconds, volts in voltages:
        for _ in range(int(round(seconds / 1e-3))):
            w, x = drive.values("w", "x")
            tau = motor.get("tau")
            f = max(0.0, k_wall * (x - wall)) if wall is not None else 0.0
            motor.set_values(u=volts, w=w)
            drive.set_values(tau=tau, f=f)
            motor.step(1e-3)
            drive.step(1e-3)
            tau_rows.append(tau)
            f_rows.append(f)
    return np.array(tau_rows), np.array(f_rows)


PROFILES = {
    # 12 V from rest: the free run (16 mm/s), into a 1e6 N/m wall at 2 mm, stalled there (~1390 N), held by
    # the self-locking screw at 0 V, backed out at -12 V
    "free run, stall, self-locking, back out": dict(voltages=[(0.3, 12.0), (0.1, 0.0), (0.2, -12.0)], wall=2e-3,
                                                   k_wall=1e6),
    # a cutting-like load: 2 V against a 1e5 N/m spring at 1 mm (tens of newtons), then 4 V (~100 N)
    "load ramp to the cutting forces": dict(voltages=[(0.3, 2.0), (0.3, 4.0)], wall=1e-3, k_wall=1e5),
}


@pytest.mark.parametrize("name", PROFILES)
def test_default_numerics_keep_the_accuracy_the_study_chose(fmu_instance, name):
    """The quasi-static mesh at its DEFAULT integrator and substep (SDIRK3, 100 us), its inputs changed
    every 1 ms step, against the same equations solved by scipy (Radau, rtol 1e-10): the accuracy that
    scripts/numerics_study.py measured and README.md states is kept: the blade's rigid-chain travel within
    0.1 um, about an encoder count (measured 0.012 um on both profiles; the study: 0.24 um over the full
    operation; the cable decides at 10-50 um), the motor speed within 5e-5 of its largest value (measured
    4e-6). A wrong friction or efficiency term, or a 1 % inertia error, misses both by far."""
    tau, f = motor_driven_inputs(fmu_instance, **PROFILES[name])
    s = fmu_instance("GearTrain")
    assert s.get("solver_step") == 1e-4 and s.get("solver_method") == 2
    rows = [s.values("phi", "w")]
    for tk, fk in zip(tau, f):
        s.set_values(tau=float(tk), f=float(fk))
        s.step(1e-3)
        rows.append(s.values("phi", "w"))
    fmu_rows, reference = np.array(rows), independent_solution(tau, f)
    travel = L / RATIO * (fmu_rows[:, 0] - reference[:, 0])  # [m] the rigid chain's position error
    speed = np.max(np.abs(fmu_rows[:, 1] - reference[:, 1])) / np.max(np.abs(reference[:, 1]))
    assert np.max(np.abs(travel)) <= 1e-7, np.max(np.abs(travel))
    assert speed <= 5e-5, speed
