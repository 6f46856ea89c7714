"""The monolithic reference: the whole coupled plant (ServoMotor + quasi-static GearTrain + CablePlant)
as ONE ordinary differential equation, integrated by scipy with tight tolerances, with a sampled
controller block in the loop. No co-simulation: no macro step, no hold, no extrapolation between
the three models — which is what the co-simulation's coupling error is measured against.

The equations are written here again from the model specifications (``models_src/*/*.mo``), in
plain Python, independently of the FMUs' C code. Parameters are the FMUs' start values with the
scenario's parameter values on top, so both sides simulate the same plant.

Limits (stated, not hidden): the quasi-static mesh only (``mesh_model = 1``); the conductor-damage
peak hold is not reproduced (it does not feed back); the plant's sub-nanometre algebraic loop
(blade position -> force -> mesh transmission error -> blade position) is resolved by fixed-point
iteration, which converges in two passes because its loop gain is ~1e-8.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

GOLDEN_ANGLE = 2.39996322972865332  # pi (3 - sqrt 5) [rad]
GOLDEN_RATIO = 1.618033988749895


def _start_values(fmu_path) -> dict[str, float]:
    from fmpy import read_model_description

    values = {}
    for v in read_model_description(str(fmu_path)).modelVariables:
        if v.causality in ("parameter", "input") and v.start is not None:
            values[v.name] = float(v.start) if v.type != "Boolean" else (v.start in (True, "true"))
    return values


@dataclass
class Plant:
    """Parameters of the three models (names as in their variable tables)."""

    motor: dict
    gear: dict
    cable: dict

    @classmethod
    def from_fmus(cls, motor_fmu, gear_fmu, cable_fmu, motor=None, gear=None, cable=None) -> "Plant":
        plant = cls(_start_values(motor_fmu), _start_values(gear_fmu), _start_values(cable_fmu))
        plant.motor.update(motor or {})
        plant.gear.update(gear or {})
        plant.cable.update(cable or {})
        if int(plant.gear["mesh_model"]) != 1:
            raise ValueError("the monolithic reference implements the quasi-static mesh (mesh_model = 1) only")
        plant._derive()
        return plant

    def _derive(self):
        g, c = self.gear, self.cable
        self.lever = g["lead"] / (2.0 * math.pi)
        self.r_gear = g["ratio"] * g["r_base_pinion"]
        self.J_gear_total = g["J_gear"] + g["m_carriage"] * self.lever ** 2
        self.J_eq = g["J_motor"] + self.J_gear_total / g["ratio"] ** 2
        self.w_reg = g["v_reg"] * g["ratio"] / self.lever
        # paper Eq. 9: EI = sum E_i I_i of the layers, strands about the cable axis
        d_st, d_al = c["steel_strand_diameter"], c["aluminium_strand_diameter"]
        a_st, a_al = math.pi * d_st ** 2 / 4, math.pi * d_al ** 2 / 4
        i_st, i_al = math.pi * d_st ** 4 / 64, math.pi * d_al ** 4 / 64
        r1 = c["steel_core_diameter"] / 2 + d_al / 2
        r2 = r1 + d_al
        i_steel = 7 * i_st + 6 * a_st * d_st ** 2 / 2
        i_alu = 24 * i_al + a_al * (9 * r1 ** 2 + 15 * r2 ** 2) / 2
        d_c, t_ins = c["conductor_diameter"], c["insulation_thickness"]
        i_ins = math.pi / 64 * ((d_c + 2 * t_ins) ** 4 - d_c ** 4)
        self.EI = c["E_steel"] * i_steel + c["E_aluminium"] * i_alu + c["E_insulation"] * i_ins
        self.compliance_bend = c["span"] ** 3 / (3 * self.EI)

    # -- the cable: force from the blade position and speed --

    def contact_force(self, x: float, v: float, cut_depth: float) -> float:
        c = self.cable
        s = x - c["gap"]
        lam, seed = c["unevenness_wavelength"], c["seed"]
        n = (math.sin(2 * math.pi * s / lam + seed * GOLDEN_ANGLE)
             + math.sin(2 * math.pi * s / (lam / GOLDEN_RATIO) + seed * 2 * GOLDEN_ANGLE)
             + math.sin(2 * math.pi * s / (lam / GOLDEN_RATIO ** 2) + seed * 3 * GOLDEN_ANGLE)) / 3
        kappa = c["stiffness_scale"] * (1 + c["unevenness_amplitude"] * n)
        residue = c["insulation_thickness"] - cut_depth
        e = x - c["gap"] - cut_depth
        if e <= 0:
            return 0.0
        # the remaining layer stiffens as it thins (Winkler layer: k_insulation is the full layer's)
        k_ins = c["k_insulation"] * c["insulation_thickness"] / max(residue, 1e-6)
        k_cond, cb = c["k_conductor"], self.compliance_bend
        if e <= residue * (1 + kappa * k_ins * cb):
            return max(kappa * k_ins * e / (1 + kappa * k_ins * cb) + c["d_insulation"] * v, 0.0)
        elastic = kappa * (k_ins * residue + k_cond * (e - residue)) / (1 + kappa * k_cond * cb)
        return max(elastic + c["d_conductor"] * v, 0.0)

    # -- the coupled right-hand side --

    def outputs(self, y, u: float):
        """(x, v, f, dydt) for state y = [i, phi, w, cut_depth, stripped_length] and voltage u."""
        m, g, c = self.motor, self.gear, self.cable
        i, phi, w, cut_depth, _ = y
        ratio, lever = g["ratio"], self.lever
        v = lever * w / ratio
        x_nut = g["x_start"] + lever * phi / ratio
        sgn_v = math.tanh(v / g["v_reg"])
        stop = 0.0
        if x_nut > g["x_max"]:
            stop = g["k_stop"] * (x_nut - g["x_max"]) + g["d_stop"] * v
        elif x_nut < g["x_min"]:
            stop = g["k_stop"] * (x_nut - g["x_min"]) + g["d_stop"] * v
        tau = m["k_t"] * i
        x = x_nut
        f = 0.0
        for _ in range(3):  # the sub-nanometre x -> f -> transmission error -> x loop
            f = self.contact_force(x, v, cut_depth)
            nut = f + g["c_carriage"] * v + g["F_coulomb"] * sgn_v + stop
            screw = lever * nut + lever * (1 / g["eta_screw"] - 1) * abs(nut) * sgn_v
            tau_pinion = screw / ratio
            load = tau_pinion + (1 / g["eta_gear"] - 1) * abs(tau_pinion) * math.tanh(w / self.w_reg)
            alpha = (tau - g["b_motor"] * w - load) / self.J_eq
            mesh_force = (screw + self.J_gear_total * alpha / ratio) / self.r_gear
            k_mesh = g["k_mesh"] * (1 + g["k_variation"] * math.cos(g["z_pinion"] * phi))
            transmission_error = mesh_force / k_mesh + g["backlash"] / 2 * math.tanh(mesh_force / g["F_backlash_reg"])
            x = g["x_start"] + lever * (phi / ratio - transmission_error / self.r_gear)
        u_applied = min(max(u, -m["u_max"]), m["u_max"])
        di = (u_applied - m["R"] * i - m["k_emf"] * w) / m["L"]
        cutting = bool(c["cutting"]) and cut_depth < c["insulation_thickness"] and f > c["cutting_resistance"]
        dcut = (f - c["cutting_resistance"]) / c["c_cut"] if cutting else 0.0
        residue = c["insulation_thickness"] - cut_depth
        dstrip = c["rotation_speed"] * c["pitch"] if residue < c["residue_tolerance"] else 0.0
        return x, v, f, (di, w, alpha, dcut, dstrip)


def simulate_closed_loop(plant: Plant, controller, stop: float, sample_period: float,
                         controller_inputs=("x", "f"), rtol: float = 1e-9) -> dict[str, np.ndarray]:
    """Integrate the plant as one ODE from rest with `controller` (a cosim PythonBlock with inputs x
    and/or f and output u) sampled every `sample_period`; between samples u is held. Returns arrays
    'time', 'x', 'v', 'f', 'u', 'cut_depth', 'i' at the sample instants."""
    n = int(round(stop / sample_period))
    controller.bind(list(controller_inputs), ["u"], np.zeros(1), [], np.zeros(0))
    controller.initialize(0.0, stop, {})
    y = np.zeros(5)
    y[1] = plant.gear.get("x_start", 0.0) * plant.gear["ratio"] / plant.lever
    rows = {key: np.zeros(n + 1) for key in ("time", "x", "v", "f", "u", "cut_depth", "i")}
    # the state's scales: current [A], angle [rad], speed [rad/s], depths [m]
    atol = np.array([1e-9, 1e-9, 1e-7, 1e-13, 1e-13])
    for k in range(n + 1):
        t = k * sample_period
        x, v, f, _ = plant.outputs(y, 0.0)
        signals = {"x": x, "v": v, "f": f}
        controller.input_values[:] = [signals[name] for name in controller_inputs]
        controller.evaluate(t)
        u = float(controller.output_values[0])
        for key, value in (("time", t), ("x", x), ("v", v), ("f", f), ("u", u), ("cut_depth", y[3]), ("i", y[0])):
            rows[key][k] = value
        if k == n:
            break
        solution = solve_ivp(lambda _t, state: plant.outputs(state, u)[3], (t, t + sample_period), y,
                             method="Radau", rtol=rtol, atol=atol)
        if not solution.success:
            raise RuntimeError(f"reference integration failed at t = {t:g} s: {solution.message}")
        y = solution.y[:, -1]
    return rows
