"""The monolithic reference: the whole coupled plant (ServoMotor + quasi-static GearTrain + CablePlant)
as ONE ordinary differential equation, integrated by scipy with tight tolerances, with a sampled
controller block in the loop. No co-simulation: no macro step, no hold, no extrapolation between
the three models — which is what the co-simulation's coupling error is measured against.

The equations are written here again from the model specifications (``models_src/*/*.mo``), in
plain Python, independently of the FMUs' C code. Parameters are the FMUs' start values with the
scenario's parameter values on top, so both sides simulate the same plant.

Limits (stated, not hidden): the quasi-static mesh only (``mesh_model = 1``); the cable plunged at a fixed head
angle (no rotation, no pull: the ring bins at angle 0 and the crowns under the edge). The plant's algebraic
loop (blade position -> contact force -> the axial chain's deflection and the mesh's transmission
error -> blade position) is solved exactly at every evaluation by Brent's method on the force.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

GOLDEN_ANGLE = 2.39996322972865332  # pi (3 - sqrt 5) [rad]
GOLDEN_RATIO = 1.618033988749895


def _start_values(fmu_path) -> dict[str, float]:
    from fmpy import read_model_description

    values = {}
    for v in read_model_description(str(fmu_path)).modelVariables:
        if v.causality in ("parameter", "input") and v.start is not None:
            values[v.name] = float(v.start) if v.type != "Boolean" else (v.start in (True, "true"))
    return values


class CableHistory(NamedTuple):
    """The contact's history (CablePlant.mo): per angle bin the cut and the wedge's dent [m], per outer
    strand its crown's dent [m]; committed at the end of every cable substep. ``CableHistory.fresh(n, k)``
    is an uncut cable."""

    cut: np.ndarray
    dent: np.ndarray
    strand_dent: np.ndarray

    @classmethod
    def fresh(cls, bins: int, strands: int) -> "CableHistory":
        return cls(np.zeros(bins), np.zeros(bins), np.zeros(strands))

    @property
    def conductor_damage(self) -> float:
        return float(np.max(self.strand_dent)) if len(self.strand_dent) else 0.0


class Contact(NamedTuple):
    force: float                # [N]
    history: CableHistory       # as committed at this blade position


def _layer_compliance(h: float, w: float, modulus: float, nu: float) -> float:
    """Elastic compliance per unit length [m2/N] of a layer h bonded to a rigid base under a flat contact
    of width w (CablePlant README: thin limit M/h, thick limit the 2D punch); 0 where h <= 0."""
    if h <= 0:
        return 0.0
    e_plane = modulus / (1 - nu ** 2)
    constrained = modulus * (1 - nu) / ((1 + nu) * (1 - 2 * nu))
    c = 0.78962 + 1.72943 * nu - 4.93533 * nu ** 2
    rho = h / w
    return math.log(1 + math.pi * e_plane / constrained * rho + math.exp(2 * c) * rho ** 2) / (math.pi * e_plane)


def _ring_bins(re, tan_clip, kappa, offsets, bin_width, metal_depth, cut, dent, r_out, cos_tilt, tip_width, tan_beta,
               p_cut, h_ins, mu, fracture_energy, cutting, e_ins, nu_ins, d_al, e_al, nu_al):
    """The insulation's force [N] on the edge over the ring's bins (CablePlant.mo, one bin after the other)
    and every bin's cut and dent as they would be committed: scalar code, compiled by numba where it is
    installed (the test extra), else run as Python."""
    n = len(offsets)
    new_cut, new_dent = cut.copy(), dent.copy()
    force = 0.0
    half = 0.5 * bin_width
    for i in range(n):
        offset = offsets[i]  # in (-pi, pi]
        if abs(offset) >= 0.5 * math.pi - half:
            continue
        lo = max(math.tan(offset - half), -tan_clip)
        hi = min(math.tan(offset + half), tan_clip)
        if hi <= lo:
            continue
        s_mid = 0.5 * re * (lo + hi)
        approach = r_out - math.sqrt(re * re + s_mid * s_mid) - cut[i] - dent[i]
        room = metal_depth[i] - cut[i] - dent[i]
        if approach <= 0 or room <= 1e-12:
            continue
        length = re * (hi - lo) / cos_tilt
        width = tip_width + 2 * dent[i] * tan_beta
        compliance = _layer_compliance(room, width, e_ins, nu_ins) / kappa + _layer_compliance(d_al, width + room, e_al, nu_al)
        trial = approach / compliance
        limit_dent = kappa * h_ins * (tip_width + 2 * dent[i] * (tan_beta + mu)) if (
            not cutting or dent[i] < p_cut * (1 - 1e-12)) else 1e300
        limit_cut = kappa * (fracture_energy + h_ins * tip_width + 2 * mu * h_ins * dent[i]) if cutting else 1e300
        if limit_cut <= limit_dent:  # on a tie the cut
            limit, hardening = limit_cut, 0.0
        else:
            limit, hardening = limit_dent, 2 * kappa * h_ins * (tan_beta + mu)
        if trial >= limit * (1 - 1e-9):
            excess = max(trial - limit, 0.0) * compliance
            if hardening == 0.0:
                taken = min(excess, room)
                new_cut[i] = cut[i] + taken
            else:
                taken = min(excess / (1 + hardening * compliance), min(p_cut - dent[i], room) if cutting else room)
                new_dent[i] = dent[i] + taken
            force += length * min(trial, limit + hardening * taken)
        else:
            force += length * trial
    return force, new_cut, new_dent


try:  # compiled where numba is installed (the test extra): the reference's ODE calls it ~1e6 times
    import numba

    _layer_compliance = numba.njit(cache=False)(_layer_compliance)
    _ring_bins = numba.njit(cache=False)(_ring_bins)
except ImportError:  # plain Python: the same code, slower
    pass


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
        area = math.pi * g["screw_root_diameter"] ** 2 / 4  # the axial chain: screw E A / l, nut, bearing, frame
        self.axial_stiffness = 1 / (g["screw_free_length"] / (g["E_screw"] * area) + 1 / g["k_nut_axial"]
                                    + 1 / g["k_bearing_axial"] + 1 / g["k_frame_axial"])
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
        # the contact's constants: tip width, Prandtl punch flow pressures (von Mises)
        self.tip_width = 2 * c["blade_tip_radius"] * math.cos(c["blade_wedge_angle"] / 2)
        self.insulation_flow_pressure = (2 + math.pi) * c["insulation_yield_stress"] / math.sqrt(3)
        self.conductor_flow_pressure = (2 + math.pi) * c["aluminium_yield_stress"] / math.sqrt(3)
        if c["pitch"] != 0.0 or c["rotation_speed"] != 0.0:
            raise ValueError("the monolithic reference implements the plunge at a fixed head angle (rotation_speed 0, "
                             "pitch 0) only")
        # the ring (CablePlant.mo): bins around the stripper's axis, their local thickness to the crowns'
        # circle and the metal's depth (the nearest crown's parabola, one strand radius at most)
        n, rc, e, psi = int(c["ring_bins"]), c["conductor_diameter"] / 2, c["eccentricity"], c["eccentricity_angle"]
        self.bins, self.r_s = n, c["aluminium_strand_diameter"] / 2
        self.outer_radius = rc + c["insulation_thickness"]
        self.bin_width = 2 * math.pi / n
        angle = (np.arange(n) + 0.5) * self.bin_width
        self.bin_angle = angle
        thickness = self.outer_radius - e * np.cos(angle - psi) - np.sqrt(rc ** 2 - e ** 2 * np.sin(angle - psi) ** 2)
        self.crown_curvature = self.r_s / math.cos(c["lay_angle"] - c["edge_tilt"]) ** 2
        strand_angle = 2 * math.pi / int(c["outer_strand_count"])
        seen = angle - e / rc * np.sin(angle - psi) - c["strand_phase"]
        offset = seen - strand_angle * np.floor(seen / strand_angle + 0.5)
        self.bin_thickness = thickness
        self.bin_metal_depth = thickness + np.minimum((rc * offset) ** 2 / (2 * self.crown_curvature), self.r_s)
        crown = c["strand_phase"] + strand_angle * np.arange(int(c["outer_strand_count"]))
        self.strand_centres = np.column_stack([e * math.cos(psi) + (rc - self.r_s) * np.cos(crown),
                                               e * math.sin(psi) + (rc - self.r_s) * np.sin(crown)])
        self.tan_beta = math.tan(c["blade_wedge_angle"] / 2)
        self.p_cut = c["insulation_fracture_energy"] / (2 * self.insulation_flow_pressure * self.tan_beta)
        # seen from the edge's middle at the head's angle 0: the bins' offsets in (-pi, pi], the crowns'
        # centres along the edge's normal and across it
        self._offsets = np.angle(np.exp(1j * angle))
        self._normal, self._lateral = self.strand_centres[:, 0].copy(), self.strand_centres[:, 1].copy()
        self._ring_constants = (
            self.outer_radius, math.cos(c["edge_tilt"]), self.tip_width, self.tan_beta, self.p_cut,
            self.insulation_flow_pressure, float(c["flank_friction"]), float(c["insulation_fracture_energy"]),
            bool(c["cutting"]), float(c["E_insulation"]), float(c["nu_insulation"]), float(c["aluminium_strand_diameter"]),
            float(c["E_aluminium"]), float(c["nu_aluminium"]))
        nodes = 48  # the crown's area: the specification's midpoint rule
        self._crown_nodes = np.cos((np.arange(nodes) + 0.5) * (math.pi / 2 / nodes))

    def fresh_history(self) -> CableHistory:
        return CableHistory.fresh(self.bins, len(self.strand_centres))

    # -- the cable: force from the edge's depth and the contact's history --

    def encoder_position(self, phi: float) -> float:
        """The blade position the motor-shaft encoder reports for the motor angle phi [rad]
        (GearTrain.mo: whole counts of 2 pi / encoder_counts, floor)."""
        g = self.gear
        count = 2 * math.pi / g["encoder_counts"]
        return g["x_start"] + self.lever * math.floor(phi / count) * count / g["ratio"]

    def crown_area(self, dent: float) -> float:
        """[m2] what the round-tipped wedge projects into a crown at the dent (CablePlant.mo, CrownArea)."""
        if dent <= 0:
            return 0.0
        c = self.cable
        rho, beta = c["blade_tip_radius"], c["blade_wedge_angle"] / 2
        h = dent * self._crown_nodes ** 2
        h_t = rho * (1 - math.sin(beta))
        width = np.where(h < h_t, 2 * np.sqrt(np.maximum(2 * rho * h - h * h, 0.0)),
                         self.tip_width + 2 * (h - h_t) * self.tan_beta)
        return float(2 * math.sqrt(2 * self.crown_curvature * dent) * np.sum(width * self._crown_nodes)
                     * (math.pi / 2 / len(self._crown_nodes)))

    def crown_compliance(self, area: float) -> float:
        """Boussinesq's flat punch of the area, the tip's own square the least [m/N]."""
        c = self.cable
        return math.sqrt(math.pi) * (1 - c["nu_aluminium"] ** 2) / (
            2 * c["E_aluminium"] * math.sqrt(max(area, self.tip_width ** 2)))

    def kappa(self, x: float) -> float:
        """The material multiplier at the blade position x (the unevenness of the depth x - gap)."""
        c = self.cable
        s = x - c["gap"]
        lam, seed = c["unevenness_wavelength"], c["seed"]
        n = (math.sin(2 * math.pi * s / lam + seed * GOLDEN_ANGLE)
             + math.sin(2 * math.pi * s / (lam / GOLDEN_RATIO) + seed * 2 * GOLDEN_ANGLE)
             + math.sin(2 * math.pi * s / (lam / GOLDEN_RATIO ** 2) + seed * 3 * GOLDEN_ANGLE)) / 3
        return c["stiffness_scale"] * (1 + c["unevenness_amplitude"] * n)

    def contact_at_depth(self, depth: float, kappa: float, history: CableHistory) -> Contact:
        """The force of the edge at `depth` (its middle below the original surface, net of bending; the
        head at angle 0) for the committed history, and the history as it would be committed there:
        each bin and crown takes the approach beyond its limit (its compliance frozen)."""
        c = self.cable
        if depth <= 0:
            return Contact(0.0, history)
        r_out = self.outer_radius
        re = r_out - depth
        half_lateral = min(math.sqrt(max(r_out ** 2 - re ** 2, 0.0)), c["blade_edge_length"] * math.cos(c["edge_tilt"]) / 2)
        tan_clip = half_lateral / re
        force, new_cut, new_dent = _ring_bins(re, tan_clip, kappa, self._offsets, self.bin_width, self.bin_metal_depth,
                                              history.cut, history.dent, *self._ring_constants)
        # the crowns of the outer strands under the edge
        normal, lateral = self._normal, self._lateral
        q = normal + self.r_s - re
        if float(np.max(q - history.strand_dent)) <= 0:  # no crown under the edge
            return Contact(force, CableHistory(new_cut, new_dent, history.strand_dent))
        strand_dent = history.strand_dent.copy()
        h_al = self.conductor_flow_pressure
        for k in np.nonzero((q - history.strand_dent > 0) & (np.abs(lateral) <= tan_clip * re) & (normal > 0))[0]:
            d0 = history.strand_dent[k]
            area = self.crown_area(d0)
            elastic = (q[k] - d0) / self.crown_compliance(area)
            if elastic >= h_al * area * (1 - 1e-9):
                def flow(dent_k, q_k=q[k]):
                    a = self.crown_area(dent_k)
                    return q_k - dent_k - self.crown_compliance(a) * h_al * a
                strand_dent[k] = brentq(flow, d0, q[k], xtol=1e-16, rtol=1e-15) if flow(d0) > 0 else d0
                force += h_al * self.crown_area(strand_dent[k])
            else:
                force += elastic
        return Contact(force, CableHistory(new_cut, new_dent, strand_dent))

    def contact(self, x: float, history: CableHistory) -> Contact:
        """The force at blade position x, the cable's bending in series: a root of
        f = F(x - gap - C_b f), by Brent's method (model.c: Newton)."""
        kappa, depth0, cb = self.kappa(x), x - self.cable["gap"], self.compliance_bend
        first = self.contact_at_depth(depth0, kappa, history)
        if cb <= 0 or first.force <= 0:
            return first
        def residual(f):
            return self.contact_at_depth(depth0 - cb * f, kappa, history).force - f

        # (F is flat where every engaged bin cuts: then the root is the upper end)
        f = first.force if residual(first.force) >= 0 else brentq(residual, 0.0, first.force, xtol=1e-13, rtol=1e-14)
        return self.contact_at_depth(depth0 - cb * f, kappa, history)

    def residue(self, history: CableHistory) -> float:
        """[m] insulation left over the crowns' circle under the edge's middle (the bin at angle 0)."""
        r = self.bin_thickness[0] - history.cut[0] - history.dent[0]
        return float(r) if r > 1e-12 else 0.0

    # -- the coupled right-hand side --

    def outputs(self, y, u: float, history: CableHistory):
        """(x, v, contact, dydt) for state y = [i, phi, w, stripped_length], voltage u and the
        cable's committed history."""
        m, g, c = self.motor, self.gear, self.cable
        i, phi, w, _ = y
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

        def drive(f):
            """(blade position, rotor acceleration) with the contact force f: the transmission error
            of the mesh, the nut's play side and the axial chain's deflection under the nut force."""
            nut = f + g["c_carriage"] * v + g["F_coulomb"] * sgn_v + stop
            screw = lever * nut + lever * (1 / g["eta_screw"] - 1) * abs(nut) * sgn_v
            tau_pinion = screw / ratio
            load = tau_pinion + (1 / g["eta_gear"] - 1) * abs(tau_pinion) * math.tanh(w / self.w_reg)
            alpha = (tau - g["b_motor"] * w - load) / self.J_eq
            mesh_force = (screw + self.J_gear_total * alpha / ratio) / self.r_gear
            k_mesh = g["k_mesh"] * (1 + g["k_variation"] * math.cos(g["z_pinion"] * phi))
            transmission_error = mesh_force / k_mesh + g["backlash"] / 2 * math.tanh(mesh_force / g["F_backlash_reg"])
            x = (g["x_start"] + lever * (phi / ratio - transmission_error / self.r_gear)
                 - g["nut_play"] / 2 * math.tanh(nut / g["F_play_reg"]) - nut / self.axial_stiffness)
            return x, alpha

        # the x -> f -> x loop through the axial chain (the contact can be stiffer than the chain: no
        # fixed-point iteration): a root of f = contact(x(f)), bracketed by 0 and the force at the
        # unloaded chain's position (widened while the unevenness, a function of x, lifts it)
        # the edge's depth net of the cable's bending in the same root: f = F(x(f) - gap - C_b f)
        def contact_with(f):
            x_f = drive(f)[0]
            return self.contact_at_depth(x_f - c["gap"] - self.compliance_bend * f, self.kappa(x_f), history)

        def residual(f):
            return contact_with(f).force - f

        f_hi = residual(0.0)
        if f_hi > 0.0:
            while residual(f_hi) > 0.0:
                f_hi *= 1.5
            f = brentq(residual, 0.0, f_hi, xtol=1e-13, rtol=1e-14)
        else:
            f = 0.0
        x, alpha = drive(f)
        contact = contact_with(f)
        u_applied = min(max(u, -m["u_max"]), m["u_max"])
        di = (u_applied - m["R"] * i - m["k_emf"] * w) / m["L"]
        return x, v, contact, (di, w, alpha, 0.0)  # no pull: the stripped length stays 0


def simulate_closed_loop(plant: Plant, controller, stop: float, sample_period: float,
                         controller_inputs=("x", "f"), rtol: float = 1e-9) -> dict[str, np.ndarray]:
    """Integrate the plant as one ODE from rest with `controller` (a cosim PythonBlock with inputs x
    and/or f and output u; x is the encoder's) sampled every `sample_period`; between samples u is held. The cable's
    history is committed every cable `solver_step`, as its specification samples it, the ODE
    integrated between. Returns arrays 'time', 'x', 'v', 'f', 'u', 'cut_depth', 'i' at the sample
    instants."""
    n = int(round(stop / sample_period))
    commits = max(1, int(round(sample_period / plant.cable["solver_step"])))
    controller.bind(list(controller_inputs), ["u"], np.zeros(1), [], np.zeros(0))
    controller.initialize(0.0, stop, {})
    y = np.zeros(4)
    y[1] = plant.gear.get("x_start", 0.0) * plant.gear["ratio"] / plant.lever
    history = plant.fresh_history()
    rows = {key: np.zeros(n + 1) for key in ("time", "x", "v", "f", "u", "cut_depth", "i")}
    # the state's scales: current [A], angle [rad], speed [rad/s], length [m]
    atol = np.array([1e-9, 1e-9, 1e-7, 1e-13])
    for k in range(n + 1):
        t = k * sample_period
        x, v, contact, _ = plant.outputs(y, 0.0, history)
        signals = {"x": plant.encoder_position(y[1]), "v": v, "f": contact.force}  # the encoder, as scenarios wire it
        controller.input_values[:] = [signals[name] for name in controller_inputs]
        controller.evaluate(t)
        u = float(controller.output_values[0])
        for key, value in (("time", t), ("x", x), ("v", v), ("f", contact.force), ("u", u),
                           ("cut_depth", contact.history.cut[0]), ("i", y[0])):
            rows[key][k] = value
        if k == n:
            break
        for j in range(commits):
            t0, t1 = t + j * sample_period / commits, t + (j + 1) * sample_period / commits
            solution = solve_ivp(lambda _t, state: plant.outputs(state, u, history)[3], (t0, t1), y,
                                 method="Radau", rtol=rtol, atol=atol)
            if not solution.success:
                raise RuntimeError(f"reference integration failed at t = {t0:g} s: {solution.message}")
            y = solution.y[:, -1]
            history = plant.outputs(y, u, history)[2].history
    return rows
