"""CablePlant FMU against its Modelica specification (rumoca), against the monolithic reference's own
implementation of its equations (cosim.wirestripper.reference, written apart from model.c), and against
physics computed here, independently of the model code:

- per unit length of edge (a 0.2 mm edge, which one angle bin carries): the materials' flow pressures
  (Prandtl punch), the cut force from the fracture energy, the tip's ploughing and the flank friction,
  the wedge's hardening, elastic unloading, permanent dents;
- the cross-section: the chord a straight edge engages (2 sqrt(2 R d - d^2)), the eccentric ring's local
  thickness (a residue spread of 2 e around a ring cut at one radius), a flat cable's limit (the earlier
  constant cut force), the crowns of the round outer strands (the force of a dent against the exact
  geometry's projected area), the strip's ligament (it fails on an uncut sector, tears at its strength);
- Eq. 9 bending, in series.
The contact stiffness against a finite-element solution is in test_cable_contact.py."""

import math
import re

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2Error

from conftest import fmu
from modelica import max_relative_error, simulate_modelica

# geometry: docs/design.md row "conductor ACSR 150/20 (paper Table 1)"; materials and blade: variables.toml
T_INS, GAP, D_COND, D_CORE = 3.3e-3, 1e-3, 16.6e-3, 5.56e-3
D_STEEL, D_AL, E_STEEL, E_AL, E_INS = 1.85e-3, 2.78e-3, 200e9, 62e9, 0.25e9
NU_INS, NU_AL = 0.46, 0.33
SIGMA_Y_INS, SIGMA_Y_AL, G_C, MU = 10e6, 160e6, 1500.0, 0.3   # Pa, Pa, J/m^2 (Gent & Wang 1996), flank friction
TIP_RADIUS, WEDGE, LAY = 10e-6, math.radians(30.0), math.atan(math.pi / 12)
R_OUT, R_C = D_COND / 2 + T_INS, D_COND / 2
GOLDEN_ANGLE = math.pi * (3.0 - math.sqrt(5.0))
PHI = (1.0 + math.sqrt(5.0)) / 2.0
SHORT = 0.2e-3  # [m] an edge this short engages one angle bin's worth of insulation at one depth

# what the sources give, computed here from first principles
PRANDTL = (2.0 + math.pi) / math.sqrt(3.0)                    # punch flow pressure / tensile yield (von Mises)
H_INS, H_AL = PRANDTL * SIGMA_Y_INS, PRANDTL * SIGMA_Y_AL
TAN_B = math.tan(WEDGE / 2)
TIP_WIDTH = 2.0 * TIP_RADIUS * math.cos(WEDGE / 2)           # the rounded tip's contact width
P_CUT = G_C / (2 * H_INS * TAN_B)                            # the wedge's dent when its flow force meets the cut's
# energy balance per unit length: fracture + tip ploughing + friction on the flanks of the plastic dent
CUT_PER_LENGTH = G_C + H_INS * TIP_WIDTH + 2 * MU * H_INS * P_CUT
WEDGE_HARDENING = 2.0 * H_INS * (TAN_B + MU)                  # dF'/dp of a wedge flowing at H with flank friction


def chord(depth, radius=R_OUT):
    """The chord a straight edge engages on a circle of `radius` at `depth` below it."""
    return 2.0 * math.sqrt(max(2.0 * radius * depth - depth * depth, 0.0))


def bending_stiffness(thickness=T_INS):
    """Paper Eq. 9 from the layers: strands about the cable axis, ring of n at radius r: n (I + A r^2 / 2)."""
    def strand(d):
        return math.pi * d**2 / 4.0, math.pi * d**4 / 64.0

    a_s, i_s = strand(D_STEEL)
    a_a, i_a = strand(D_AL)
    i_steel = i_s + 6 * (i_s + a_s * D_STEEL**2 / 2)              # 1 centre + 6 around it
    r1 = D_CORE / 2 + D_AL / 2                                     # 9 aluminium strands
    r2 = r1 + D_AL                                                 # 15 aluminium strands
    i_al = 9 * (i_a + a_a * r1**2 / 2) + 15 * (i_a + a_a * r2**2 / 2)
    i_ins = math.pi / 4 * ((D_COND / 2 + thickness) ** 4 - (D_COND / 2) ** 4)
    return E_STEEL * i_steel + E_AL * i_al + E_INS * i_ins


def harness(x, v, **params):
    def modelica(value):
        return str(value).lower() if isinstance(value, bool) else repr(value)

    mods = ", ".join([f"x = {x!r}", f"v = {v!r}"] + [f"{k} = {modelica(val)}" for k, val in params.items()])
    return f"model CableHarness CablePlant plant({mods}); end CableHarness;"


NAMES = ("f", "residue", "cut_depth", "plastic_depth", "conductor_damage", "contact_pressure", "contact_width",
         "contact_stiffness", "layer", "engaged_length", "strand_force", "residue_max", "residue_mean",
         "cut_through_fraction")


def push(instance, xs, steps=2, h=1e-3, names=NAMES):
    """Move the blade through the positions xs, a few macro steps at each; the outputs after each."""
    rows = []
    for x in xs:
        instance.set("x", float(x))
        instance.step(h, steps)
        rows.append({name: instance.get(name) for name in names} | {"x": float(x)})
    return rows


# ---- FMU (fmpy.simulate_fmu) against the Modelica specification (rumoca) -----------------------------
# rumoca integrates the specification's arrays at some 0.1 s per simulated ms with 36 bins: short runs.
# A case with the cable's bending (span > 0) has an algebraic loop of switching equations that rumoca
# solves only where no switch folds: the rotating cases are rigid (span 0; model.c's Newton is checked on
# bending by the plunges and by the monolithic reference below).

CASES = {
    # blade in the gap: no contact at all
    "gap": dict(x=0.5e-3, params={}, outputs=["f", "depth", "cut_depth", "layer"], stop=0.01),
    # a shallow dent with cutting off: the wedge flows plastically at the insulation's flow pressure
    "dent": dict(x=GAP + 0.2e-3, params={"cutting": False}, outputs=["f", "plastic_depth", "engaged_length", "layer"]),
    # 1.5 mm into the insulation, cutting on, the cable bent in series over a long span, the material
    # scaled and uneven
    "cut_span": dict(x=2.5e-3, params={"span": 0.1, "stiffness_scale": 2.0, "seed": 3, "unevenness_amplitude": 0.2},
                     outputs=["f", "cut_depth", "plastic_depth", "residue", "depth", "engaged_length", "residue_mean"]),
    # past the crowns' circle: cut through at the edge's middle, a crown dented
    "conductor": dict(x=GAP + T_INS + 20e-6, params={},
                      outputs=["f", "cut_depth", "conductor_damage", "strand_force", "layer", "cut_through_fraction"]),
    # the head turning over an eccentric cable at one radius: the ring's residues, crowns met on the way
    "ring": dict(x=GAP + T_INS + 10e-6, params={"rotation_speed": 5.0, "eccentricity": 2e-4,
                                                 "eccentricity_angle": 0.5, "span": 0.0},
                 outputs=["f", "cut_through_fraction", "residue_max", "residue_mean", "conductor_damage",
                          "engaged_length", "blade_angle"], stop=0.03),
    # a helix (5 mm a revolution): each pass meets fresh material
    "helix": dict(x=GAP + 3.2e-3, params={"rotation_speed": 10.0, "pitch": 5e-3, "span": 0.0},
                  outputs=["f", "cut_depth", "residue", "residue_mean", "engaged_length"], stop=0.12, rtol=1e-7),
    # the pull switched on with the cut through at one angle only: the ligament's force exceeds the pull
    "strip": dict(x=GAP + T_INS + 10e-6, params={"stripping": True, "span": 0.0, "strip_force": 1e9},
                  outputs=["stripped_length", "strip_state", "strip_force_required", "f"], stop=0.03, rtol=1e-7),
}


@pytest.mark.parametrize("case", list(CASES))
def test_matches_modelica(case):
    c = CASES[case]
    stop, dt = c.get("stop", 0.02), 1e-3
    params = {"ring_bins": 36, **c["params"]}
    ref = simulate_modelica(harness(c["x"], 0.0, **params), "CableHarness", stop, dt, rtol=c.get("rtol", 1e-9))
    res = simulate_fmu(fmu("CablePlant"), stop_time=stop, output_interval=dt,
                       start_values={"x": c["x"], **params}, output=c["outputs"])
    for name in c["outputs"]:
        reference = np.interp(res["time"], ref["time"], ref[f"plant.{name}"])
        if case == "gap":
            assert np.all(res[name] == 0.0) and np.all(reference == 0.0), name
        else:
            assert max_relative_error(res[name][1:], reference[1:]) <= 1e-6, name
    if case == "conductor":
        assert res["layer"][-1] == 2 and res["conductor_damage"][-1] > 10e-6
    if case == "strip":
        assert res["strip_state"][-1] == 1 and res["stripped_length"][-1] > 0


# ---- the equations against the monolithic reference's implementation of them --------------------------

def test_a_plunge_matches_the_reference_implementation(fmu_instance):
    """model.c and cosim.wirestripper.reference (numpy and numba, Brent's method on the bending where
    model.c has Newton) on an eccentric, uneven cable, bent in series, from the surface to a crown's dent."""
    from cosim.fmu_build import ensure_built
    from cosim.wirestripper.reference import Plant

    params = dict(eccentricity=1e-4, eccentricity_angle=0.3, strand_phase=0.1, span=0.05)
    plant = Plant.from_fmus(*ensure_built(["ServoMotor", "GearTrain", "CablePlant"]), cable=params)
    history = plant.fresh_history()
    s = fmu_instance("CablePlant", **params)
    worst, peak = 0.0, 0.0
    for depth in np.arange(20e-6, T_INS + 0.25e-3, 20e-6):
        x = GAP + depth
        s.set("x", float(x))
        s.step(1e-3)
        for _ in range(10):  # the FMU's ten substeps commit at the held x
            contact = plant.contact(x, history)
            history = contact.history
        worst = max(worst, abs(s.get("f") - contact.force))
        peak = max(peak, contact.force)
    assert history.conductor_damage > 20e-6 and s.get("conductor_damage") == pytest.approx(history.conductor_damage, rel=1e-6)
    assert worst <= 1e-6 * peak


# ---- per unit length: one bin's law on a short edge --------------------------------------------------

def short_edge(fmu_instance, **params):
    return fmu_instance("CablePlant", blade_edge_length=SHORT, span=0.0, unevenness_amplitude=0.0, **params)


def test_calculated_constants_from_the_sources(fmu_instance):
    s = fmu_instance("CablePlant")
    assert s.get("tip_width") == pytest.approx(TIP_WIDTH, rel=1e-12)
    assert s.get("insulation_flow_pressure") == pytest.approx(H_INS, rel=1e-12)        # 29.7 MPa
    assert s.get("conductor_flow_pressure") == pytest.approx(H_AL, rel=1e-12)          # 475 MPa
    assert s.get("cut_force_per_length") == pytest.approx(CUT_PER_LENGTH, rel=1e-12)   # 3.75 kN/m
    assert s.get("cutting_resistance") == pytest.approx(CUT_PER_LENGTH * chord(T_INS), rel=1e-12)   # 61 N
    assert 3000 < CUT_PER_LENGTH < 4500 and 50 < s.get("cutting_resistance") < 70


def test_cut_runs_at_the_fracture_force_per_length(fmu_instance):
    s = short_edge(fmu_instance)
    rows = push(s, GAP + np.arange(5e-6, T_INS - 60e-6, 20e-6))
    forces = np.array([r["f"] for r in rows])
    cutting = [r for r in rows if r["cut_depth"] > 0]
    assert len(cutting) > 100
    assert np.all(forces <= CUT_PER_LENGTH * SHORT * (1 + 1e-9))
    # steady cutting: fracture + ploughing + flank friction over the engaged edge
    assert all(r["f"] == pytest.approx(CUT_PER_LENGTH * r["engaged_length"], rel=1e-6) for r in cutting[1:])
    assert all(r["engaged_length"] == pytest.approx(SHORT, rel=1e-6) for r in cutting)
    # the wedge's dent before the cut starts: F' = H (w0 + 2 p (tan b + mu)) at G_c = 2 H p tan(b)
    assert cutting[-1]["plastic_depth"] == pytest.approx(P_CUT, rel=1e-9)
    assert cutting[-1]["contact_width"] == pytest.approx(TIP_WIDTH + 2 * P_CUT * TAN_B, rel=1e-9)


@pytest.mark.parametrize("scale", [1.0, 4.0])
def test_dent_without_cutting_hardens_like_a_flowing_wedge_with_friction(fmu_instance, scale):
    s = short_edge(fmu_instance, cutting=False, stiffness_scale=scale)
    rows = push(s, GAP + np.arange(50e-6, 1.5e-3, 50e-6))
    loaded = [r for r in rows if r["plastic_depth"] > 0][2:]
    for r in loaded:  # on the flow surface: F = kappa H L (w0 + 2 p (tan(beta) + mu))
        assert r["f"] == pytest.approx(scale * H_INS * SHORT * (TIP_WIDTH + 2 * r["plastic_depth"] * (TAN_B + MU)),
                                       rel=1e-9)
        assert r["cut_depth"] == 0.0
    slope = np.diff([r["f"] for r in loaded]) / 50e-6
    assert np.all(slope < scale * WEDGE_HARDENING * SHORT)   # the hardening in series with elasticity


def test_unloading_is_elastic_and_the_dent_stays(fmu_instance):
    s = short_edge(fmu_instance, cutting=False)
    push(s, GAP + np.arange(50e-6, 0.6e-3, 50e-6))
    top = push(s, [GAP + 0.6e-3])[-1]
    back = push(s, [GAP + 0.6e-3 - 2e-6])[-1]
    assert back["plastic_depth"] == top["plastic_depth"]            # nothing recovers plastically
    k_unload = (top["f"] - back["f"]) / 2e-6
    assert k_unload == pytest.approx(back["contact_stiffness"], rel=1e-3)
    assert k_unload > 3 * WEDGE_HARDENING * SHORT                   # much stiffer than the loading branch
    gone = push(s, [GAP + top["plastic_depth"] - 1e-6])[-1]         # above the dent's bottom: free
    assert gone["f"] == 0.0 and gone["layer"] == 0 and gone["plastic_depth"] == top["plastic_depth"]


def test_stiffness_scale_step_scales_the_material_at_once(fmu_instance):
    s = short_edge(fmu_instance, cutting=False)
    push(s, GAP + np.arange(20e-6, 0.3e-3, 20e-6))
    before = push(s, [GAP + 0.3e-3 - 1e-6])[-1]                    # just unloaded: elastic
    s.set("stiffness_scale", 10.0)
    after = {name: s.get(name) for name in ("f", "contact_stiffness")}   # feedthrough
    assert after["f"] > 5 * before["f"] and after["contact_stiffness"] > 5 * before["contact_stiffness"]
    for name, value, reason in [("insulation_yield_stress", 1e7, "cannot be set after initialization"),
                                ("stiffness_scale", -1.0, "must be > 0")]:
        with pytest.raises(FMICallException) as info:
            s.set(name, value)
        assert (info.value.function, info.value.status) == ("fmi2SetReal", fmi2Error)
        assert f"'{name}'" in s.messages[-1][1] and reason in s.messages[-1][1], s.messages
    assert s.get("stiffness_scale") == 10.0


def unevenness_shape(s, seed=1, wavelength=0.8e-3):
    return sum(math.sin(2 * math.pi * s / (wavelength / PHI**k) + seed * (k + 1) * GOLDEN_ANGLE)
               for k in range(3)) / 3.0


def test_unevenness_scales_the_cut_force_along_the_depth(fmu_instance):
    xs = GAP + np.arange(0.2e-3, 2.5e-3, 20e-6)
    rows1 = push(fmu_instance("CablePlant", blade_edge_length=SHORT, span=0.0, seed=1), xs)
    rows2 = push(fmu_instance("CablePlant", blade_edge_length=SHORT, span=0.0, seed=2), xs)
    for rows, seed in ((rows1, 1), (rows2, 2)):
        cutting = [r for r in rows if r["cut_depth"] > 0][5:]
        expected = [CUT_PER_LENGTH * SHORT * (1 + 0.05 * unevenness_shape(r["x"] - GAP, seed=seed)) for r in cutting]
        assert np.allclose([r["f"] for r in cutting], expected, rtol=1e-6)
    assert max(abs(a["f"] - b["f"]) for a, b in zip(rows1, rows2)) > 0.01 * CUT_PER_LENGTH * SHORT


# ---- the cross-section ----------------------------------------------------------------------------------

def layer_compliance(h, w, modulus, nu):
    """The README's layer law per unit length (thin limit M/h, thick limit the 2D punch's logarithm), written
    here; the strands' elastic layer in series as the README has it."""
    e_plane = modulus / (1 - nu**2)
    m = modulus * (1 - nu) / ((1 + nu) * (1 - 2 * nu))
    c = 0.78962 + 1.72943 * nu - 4.93533 * nu**2
    rho = h / w
    return np.log(1 + math.pi * e_plane / m * rho + math.exp(2 * c) * rho**2) / (math.pi * e_plane)


def per_length_law(local):
    """[N/m] a straight edge's force per unit length at the local penetration `local` of a monotone plunge
    into the uncut layer (elastic, then the wedge's dent p at its flow force H (w0 + 2 p (tan b + mu)), then
    the cut once p reaches p_cut): local = p + f' C'(T - p, w(p)), tabulated in p and inverted."""
    dent = np.linspace(0.0, P_CUT, 2001)
    width = TIP_WIDTH + 2 * dent * TAN_B
    force = H_INS * (TIP_WIDTH + 2 * dent * (TAN_B + MU))
    compliance = (layer_compliance(T_INS - dent, width, E_INS, NU_INS)
                  + layer_compliance(D_AL, width + T_INS - dent, E_AL, NU_AL))
    depth = dent + force * compliance
    elastic = local / compliance[0]
    return np.where(local <= depth[0], elastic, np.where(local >= depth[-1], CUT_PER_LENGTH,
                                                         np.interp(local, depth, force)))


def plunge_law(depth, radius=R_OUT):
    """The analytic chord law of a straight radial plunge to `depth`: the per-length law at the edge's local
    penetration, integrated across the chord."""
    half = chord(depth, radius) / 2
    s = np.linspace(-half, half, 20001)
    local = np.maximum(radius - np.sqrt((radius - depth) ** 2 + s ** 2), 0.0)
    return float(np.trapezoid(per_length_law(local), s))


def test_a_straight_plunge_follows_the_chord_law(fmu_instance):
    """Concentric, no rotation: the force is the per-length law over the chord the edge engages,
    2 sqrt(2 R d - d^2) — 3 mm at 0.1 mm to 16 mm at 3.3 mm. From 0.3 mm on the 2 deg bins are within 2 %
    of the analytic law (measured 1.6 %: each bin is evaluated at its middle, and the chord's ends fall
    inside bins), 1 deg bins within 1 % (0.53 %), 0.5 deg within 0.3 % (0.13 %): first order in the bin.
    The engaged length is the chord."""
    deviations = {}
    for bins in (180, 360, 720):
        s = fmu_instance("CablePlant", span=0.0, unevenness_amplitude=0.0, ring_bins=bins)
        rows = push(s, GAP + np.arange(10e-6, T_INS - 50e-6, 20e-6), steps=1)
        checked = [r for r in rows if r["x"] - GAP >= 0.3e-3]
        for r in rows:
            assert r["engaged_length"] == pytest.approx(chord(r["x"] - GAP), rel=1e-9)
        deviations[bins] = max(abs(r["f"] / plunge_law(r["x"] - GAP) - 1) for r in checked)
        assert checked[-1]["f"] > 3 * checked[0]["f"]
    print(deviations)
    assert deviations[180] < 0.02 and deviations[360] < 0.01 and deviations[720] < 0.003
    assert deviations[180] > deviations[360] > deviations[720]


def test_a_flat_cable_under_a_short_blade_is_the_constant_cut_of_before(fmu_instance):
    """The limit in which the earlier law held: a cable so large that the chord outgrows a 10 mm blade at
    once, and no flank friction, cuts at L (G_c + H w0) = 20.7 N, the constant force of the version
    before the ring (which took the engaged edge as a constant 10 mm and neglected friction)."""
    s = fmu_instance("CablePlant", conductor_diameter=0.2, blade_edge_length=10e-3, flank_friction=0.0, span=0.0,
                     unevenness_amplitude=0.0)
    rows = push(s, GAP + np.arange(20e-6, 1.5e-3, 20e-6))
    cutting = [r for r in rows if r["cut_depth"] > 0 and r["x"] - GAP > 0.5e-3]
    assert cutting and all(r["f"] == pytest.approx(10e-3 * (G_C + H_INS * TIP_WIDTH), rel=1e-6) for r in cutting)
    assert 20.0 < cutting[-1]["f"] < 21.5


def ring_cut(fmu_instance, depth, eccentricity, revolutions=2.0, **params):
    """Plunge to `depth` at 1 mm/s, turn the head `revolutions` at 1 rev/s with the blade held, then one more
    read the residue at the edge's middle at every step (the bins' history, the blade pressing nothing new)."""
    s = fmu_instance("CablePlant", unevenness_amplitude=0.0, eccentricity=eccentricity, eccentricity_angle=1.0,
                     **params)
    for d in np.arange(1e-6, depth, 1e-6):
        s.set("x", GAP + d)
        s.step(1e-3)
    s.set("rotation_speed", 1.0)
    s.step(1e-3, int(round(1000 * revolutions)))
    residues, angles = [], []
    for _ in range(1000):
        s.step(1e-3)
        residues.append(s.get("residue"))
        angles.append(s.get("blade_angle") % (2 * math.pi))
    return s, np.array(residues), np.array(angles)


def test_an_eccentric_ring_cut_at_one_radius_leaves_a_residue_spread_of_twice_the_eccentricity(fmu_instance):
    _, concentric, _ = ring_cut(fmu_instance, 2.5e-3, 0.0)
    s, residues, angles = ring_cut(fmu_instance, 2.5e-3, 200e-6)
    spread = residues.max() - residues.min()
    assert spread == pytest.approx(400e-6, abs=5e-6)
    assert concentric.max() - concentric.min() < 6e-6   # the concentric ring: the valleys' compliance only
    # the residue is the local thickness less the groove's depth: a cosine of the eccentricity's amplitude,
    # thinnest where the conductor is offset to (eccentricity_angle 1 rad); fitted, since the crowns'
    # valleys ripple it by a few micrometres
    design = np.column_stack([np.ones_like(angles), np.cos(angles), np.sin(angles)])
    _, b, c = np.linalg.lstsq(design, residues, rcond=None)[0]
    assert math.hypot(b, c) == pytest.approx(200e-6, rel=0.02)
    assert abs(math.remainder(math.atan2(-c, -b) - 1.0, 2 * math.pi)) < math.radians(1)
    assert s.get("residue_max") == pytest.approx(residues.max(), abs=2e-6)


def test_a_second_pass_meets_the_groove_of_the_first_and_a_helix_fresh_material(fmu_instance):
    """Held at one radius, the ring's first revolution cuts over the leading half of the chord (the
    trailing half rides in the groove it leaves), the second cuts nothing (the ring's residues stay put; the
    edge only compresses the groove's bottom elastically, at a fraction of the cut's force); a helix meets
    fresh material on every pass and cuts on at the first pass's force."""
    forces, means = {}, {}
    for pitch in (0.0, 5e-3):
        s = fmu_instance("CablePlant", unevenness_amplitude=0.0, pitch=pitch)
        for d in np.arange(1e-6, 1.5e-3, 1e-6):
            s.set("x", GAP + d)
            s.step(1e-3)
        s.set("rotation_speed", 1.0)
        rows, residue_means = [], []
        for _ in range(2000):
            s.step(1e-3)
            rows.append(s.get("f"))
            residue_means.append(s.get("residue_mean"))
        forces[pitch], means[pitch] = np.array(rows), np.array(residue_means)
    ring, helix = forces[0.0], forces[5e-3]
    first = np.median(ring[100:900])
    assert first == pytest.approx(CUT_PER_LENGTH * chord(1.5e-3) / 2, rel=0.15)   # the leading half-chord
    assert np.max(ring[1100:]) < 0.25 * first                                  # the second meets its groove
    assert np.max(means[0.0][1100:]) - np.min(means[0.0][1100:]) < 0.1e-6       # and cuts nothing
    assert np.median(helix[1100:]) == pytest.approx(np.median(helix[100:900]), rel=0.05)   # a helix cuts on


# ---- the crowns of the outer strands -------------------------------------------------------------------

def crown_force_reference(dent, rho=TIP_RADIUS, beta=WEDGE / 2, strand_radius=D_AL / 2, lay=LAY, cells=4001):
    """[N] the aluminium's flow pressure times the area a round-tipped wedge projects into a strand at the
    dent: the exact geometry here (the strand's section in the edge's plane the ellipse of semi-axes
    r_s / cos(lay) along the edge and r_s across; the tip a circle of radius rho tangent to the flanks),
    integrated on a fine grid — not the model's parabolic crown and midpoint rule."""
    a_ell = strand_radius / math.cos(lay)
    s = np.linspace(-a_ell, a_ell, cells)
    crown = strand_radius * (1 - np.sqrt(np.maximum(1 - (s / a_ell) ** 2, 0)))   # depth below the crown's top
    local = np.maximum(dent - crown, 0.0)
    h_t = rho * (1 - math.sin(beta))
    width = np.where(local < h_t, 2 * np.sqrt(np.maximum(2 * rho * local - local ** 2, 0)),
                     2 * rho * math.cos(beta) + 2 * (local - h_t) * math.tan(beta))
    return H_AL * float(np.trapezoid(width, s))


def press_crown(fmu_instance, dents, **params):
    """A short edge plunged through the insulation onto the crown under it (strand_phase 0: a crown at the
    head's angle) in 0.1 um steps: the crown's force when its dent passes each of `dents`."""
    s = short_edge(fmu_instance, **params)
    push(s, GAP + np.arange(10e-6, T_INS - 20e-6, 10e-6))
    found, x, last = {}, GAP + T_INS - 20e-6, None
    targets = list(dents)
    while targets:
        x += 0.1e-6
        s.set("x", x)
        s.step(1e-3)
        dent = s.get("conductor_damage")
        if dent >= targets[0]:
            found[targets.pop(0)] = (dent, s.get("strand_force"), s.get("contact_pressure"))
        assert x < GAP + T_INS + 100e-6, "the crown never dented"
        last = dent
    return found, last


def test_a_bare_crown_dents_at_forces_the_exact_geometry_gives(fmu_instance):
    """A straight edge meets the crown of a round outer strand over ~2 sqrt(2 r_s d) (0.33 mm at 10 um),
    not the edge's length: the force at a 2, 10 and 30 um dent within 20 % of the flow pressure over the
    exact geometry's projected area, as the issue asks — measured within 0.5 %, so held to 1 % here, on
    the laid strand and on a straight one (the lay lengthens the crown's curvature along the edge by
    1 / cos^2: 3.4 % more force) — and around or below the cut's force per mm."""
    found, _ = press_crown(fmu_instance, (2e-6, 10e-6, 30e-6))
    for target, (dent, force, pressure) in found.items():
        reference = crown_force_reference(dent)
        print(f"dent {dent * 1e6:.2f} um: crown {force:.3f} N, exact geometry {reference:.3f} N")
        assert force == pytest.approx(reference, rel=0.01), target
        assert pressure == pytest.approx(H_AL, rel=1e-6)   # flowing: at the aluminium's flow pressure
    ten = found[10e-6][1]
    assert 1.5 < ten < 6.0   # a few newtons: below the cut's force over a few millimetres of edge
    straight, _ = press_crown(fmu_instance, (10e-6,), lay_angle=0.0)
    dent, force, _ = straight[10e-6]
    assert force == pytest.approx(crown_force_reference(dent, lay=0.0), rel=0.01)


def test_the_crown_reference_knows_its_limits():
    """The reference itself: a blunt tip (rho -> large) on a crown is two crossed cylinders, whose overlap's
    projected area at small dents is the ellipse pi sqrt(2 rho d) sqrt(2 rho_c d) (rho_c = r_s / cos^2 lay)."""
    rho, dent = 1e-3, 1e-6
    ellipse = math.pi * math.sqrt(2 * rho * dent) * math.sqrt(2 * (D_AL / 2) / math.cos(LAY) ** 2 * dent)
    assert crown_force_reference(dent, rho=rho, beta=math.radians(60), cells=40001) / H_AL == pytest.approx(ellipse, rel=0.01)


def test_the_dent_is_permanent_and_a_lighter_touch_adds_none(fmu_instance):
    s = short_edge(fmu_instance)
    push(s, GAP + np.arange(10e-6, T_INS + 8e-6, 2e-6))
    dented = s.get("conductor_damage")
    assert dented > 4e-6
    back = push(s, [GAP + T_INS - 30e-6, GAP + T_INS + 2e-6])
    assert all(r["conductor_damage"] == dented for r in back)


# ---- the strip ------------------------------------------------------------------------------------------

def cut_ring(fmu_instance, depth=T_INS + 15e-6, **params):
    s = fmu_instance("CablePlant", unevenness_amplitude=0.0, **params)
    for d in np.arange(2e-6, depth, 2e-6):
        s.set("x", GAP + d)
        s.step(1e-3)
    return s


def test_a_strip_fails_on_an_uncut_sector_and_comes_off_a_ring_cut_through(fmu_instance):
    # through at the plunge's chord only: the rest of the ring is a ligament of the full thickness
    s = cut_ring(fmu_instance)
    assert 0.0 < s.get("cut_through_fraction") < 0.3
    s.set("stripping", True)
    s.step(1e-3, 10)
    assert s.get("strip_state") == 3 and s.get("stripped_length") == 0.0
    assert s.get("strip_force_required") > 20 * s.get("strip_force")
    # the same cut turned one revolution: through all around, it comes off and strips 100 mm at 25 mm/s
    s = cut_ring(fmu_instance)
    s.set("rotation_speed", 2.0)
    s.step(1e-3, 600)
    s.set("rotation_speed", 0.0)
    assert s.get("cut_through_fraction") == 1.0 and s.get("residue_max") <= 50e-6
    s.set("stripping", True)
    s.step(1e-3)
    assert s.get("strip_state") == 1 and s.get("strip_force_required") <= s.get("strip_force")
    steps = 0
    while s.get("strip_state") == 1:
        s.step(1e-3)
        steps += 1
    assert s.get("strip_state") == 2
    assert steps * 1e-3 == pytest.approx(0.1 / 0.025, abs=2e-3)            # 4 s
    assert s.get("stripped_length") == pytest.approx(0.1, abs=0.025 * 1e-4)  # within a substep's pull


def test_the_pull_tears_a_ligament_up_to_its_strength(fmu_instance):
    """A ring held 60 um short of the crowns: the ligament sigma_t r (Rc + r/2) 2 pi (here from the ring's mean
    residue, computed here) is what the pull must reach; a pull 1 % stronger strips, 1 % weaker fails."""
    outcomes = {}
    for factor in (1.01, 0.99):
        s = cut_ring(fmu_instance, depth=T_INS - 60e-6, span=0.0)
        s.set("rotation_speed", 2.0)
        s.step(1e-3, 600)
        s.set("rotation_speed", 0.0)
        mean = s.get("residue_mean")
        ligament = 20e6 * mean * (R_C + mean / 2) * 2 * math.pi   # uniform ring: the mean is every bin's
        assert 30.0 < ligament < 120.0
        s2 = cut_ring(fmu_instance, depth=T_INS - 60e-6, span=0.0, strip_force=factor * ligament)
        s2.set("rotation_speed", 2.0)
        s2.step(1e-3, 600)
        s2.set("rotation_speed", 0.0)
        s2.set("stripping", True)
        s2.step(1e-3, 5)
        assert s2.get("strip_force_required") == pytest.approx(ligament, rel=0.01)
        outcomes[factor] = s2.get("strip_state")
    assert outcomes == {1.01: 1, 0.99: 3}


# ---- bending and the rest ------------------------------------------------------------------------------

@pytest.mark.parametrize("thickness, span", [(3.3e-3, 10e-3), (2.5e-3, 0.2)])
def test_bending_stiffness_eq9(fmu_instance, thickness, span):
    s = fmu_instance("CablePlant", insulation_thickness=thickness, span=span)
    ei = bending_stiffness(thickness)
    assert s.get("EI") == pytest.approx(ei, rel=1e-12)
    assert s.get("k_bend") == pytest.approx(3 * ei / span**3, rel=1e-12)
    # the order of magnitude of an ACSR 150/20 (fully bonded strands): ~180 N m^2
    assert 150.0 < s.get("EI") < 200.0


def test_bending_in_series(fmu_instance):
    x = GAP + 0.2e-3
    rigid = fmu_instance("CablePlant", x=x, span=0.0, cutting=False, unevenness_amplitude=0.0)
    bent = fmu_instance("CablePlant", x=x, span=0.05, cutting=False, unevenness_amplitude=0.0)
    f = bent.get("f")
    assert bent.get("bending_deflection") == pytest.approx(f / bent.get("k_bend"), rel=1e-12)
    assert bent.get("depth") == pytest.approx(0.2e-3 - f / bent.get("k_bend"), rel=1e-12)
    assert rigid.get("bending_deflection") == 0.0 and rigid.get("depth") == pytest.approx(0.2e-3, rel=1e-12)
    assert 0 < f < rigid.get("f")   # the bent cable is pressed less deep


def test_macro_step_independence():
    """The history is committed at every 0.1 ms substep: the same run at macro steps 1e-4 and 1e-2 s."""
    start = {"x": GAP + T_INS + 20e-6, "stiffness_scale": 100.0}
    out = ["f", "cut_depth", "conductor_damage", "residue_mean"]
    fine = simulate_fmu(fmu("CablePlant"), stop_time=0.3, output_interval=1e-4, start_values=start, output=out)
    coarse = simulate_fmu(fmu("CablePlant"), stop_time=0.3, output_interval=1e-2, start_values=start, output=out)
    assert len(fine) == 3001 and len(coarse) == 31
    for name in out:
        assert max_relative_error(coarse[name][1:], fine[name][::100][1:]) <= 1e-9, name


@pytest.mark.parametrize("name, value", [
    ("insulation_thickness", -1e-3), ("nu_insulation", 0.5), ("nu_aluminium", 0.0), ("span", -0.01),
    ("span", 0.5), ("unevenness_amplitude", 1.0), ("blade_wedge_angle", 3.2), ("blade_tip_radius", 0.0),
    ("insulation_fracture_energy", -1.0), ("steel_core_diameter", 20e-3), ("eccentricity", 3.3e-3),
    ("pitch", 1e-4), ("ring_bins", 30), ("outer_strand_count", 2),
])
def test_invalid_parameters_are_rejected(fmu_instance, name, value):
    failed, messages = fmu_instance("CablePlant", initialize=False).initialization_errors({name: value})
    assert failed
    # a message names the variable (as a word: not "x_max" within "x_max_reached") and its value
    assert any(re.search(rf"\b{name}\b", m) and f"{value:g}" in m for m in messages), messages
